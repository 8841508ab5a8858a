"""Drop-in for PVN3D (ethnhe/PVN3D): pvn3d/lib/utils/meanshift_pytorch.py MeanShiftTorch."""
import numpy as np

from .ffb6d import MeanShiftTorch as _Base
from .ffb6d import best_fit_transform, cal_auc  # noqa: F401  (PVN3D's basic_utils has the same)


class MeanShiftTorch(_Base):
    """PVN3D's MeanShiftTorch: classic Gaussian MeanShift (every mode shifts against the original
    votes A), run by voter/meanshift (variant classic, bandwidth_m = bandwidth, max_iterations =
    max_iter + 1). fit(A) returns (ctr, labels) exactly as the reference defines them: i* = the
    first index with the most original votes A_j within bandwidth of A_i, ctr = the mode grown
    from A_{i*}, labels = ‖A_j − A_{i*}‖ < bandwidth. The labels are counted here over A in
    blocks of rows (one O(N²) distance pass, a fraction of the MeanShift's own cost).
    fit_batch_npts is not provided (the reference's own version refers to an undefined name)."""

    def __init__(self, bandwidth=0.05, max_iter=300):
        super().__init__(bandwidth, max_iter)
        self._variant = "classic"

    def _labels(self, a, center, count):
        a64 = a.astype(np.float64)
        h2 = float(self.bandwidth) ** 2
        best_count, best_index = -1, 0
        block = 1024
        for start in range(0, a64.shape[0], block):
            rows = a64[start:start + block]
            d2 = ((rows[:, None, :] - a64[None, :, :]) ** 2).sum(axis=2)
            counts = (d2 < h2).sum(axis=1)
            i = int(np.argmax(counts))
            if counts[i] > best_count:
                best_count, best_index = int(counts[i]), start + i
        d = np.sqrt(((a64 - a64[best_index]) ** 2).sum(axis=1))
        return d < float(self.bandwidth)

    def fit(self, A, ret_mid_res=False):
        if ret_mid_res:
            raise TypeError("PVN3D's MeanShiftTorch.fit takes no ret_mid_res")
        return super().fit(A)
