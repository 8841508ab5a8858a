"""Drop-ins for FFB6D (ethnhe/FFB6D): ffb6d/utils/meanshift_pytorch.py MeanShiftTorch and
ffb6d/utils/basic_utils.py best_fit_transform, cal_auc (also Basic_Utils.cal_auc)."""
import numpy as np

from .. import _posevote
from ._common import as_numpy, is_tensor, like_input

try:
    import torch
except ImportError:  # pragma: no cover
    torch = None


def _nearest_labels(votes, center, count):
    """The `count` votes nearest `center`, as a boolean mask (ties to the lower index)."""
    labels = np.zeros(votes.shape[0], dtype=bool)
    if count > 0:
        d = np.linalg.norm(votes.astype(np.float64) - center[None, :], axis=1)
        labels[np.argsort(d, kind="stable")[:count]] = True
    return labels


class MeanShiftTorch:
    """FFB6D's MeanShiftTorch: blurring Gaussian MeanShift, run by voter/meanshift (variant
    blurring, bandwidth_m = bandwidth, max_iterations = max_iter + 1: the reference's `it >
    max_iter` test runs max_iter + 1 updates; stop at a largest move < bandwidth·1e-3).

    fit(A) returns (ctr, labels) as the reference: ctr (3,) the mode of the biggest cluster,
    labels (N,) bool. The centre is posevote's exact evaluation of the reference's definition.
    labels: the reference marks the converged modes C_j within `bandwidth` of the winner, which
    the voter does not return; here labels are the n votes nearest the centre with n the
    winner's exact neighbour count (the voter's inlier count). This is the reference's set
    whenever the winning cluster's votes lie nearer its mode than every other vote (separated
    clusters, the usual case); the count is always the reference's.
    fit(A, ret_mid_res=True) and fit_multi_clus need every converged mode and are not provided
    (NotImplementedError).
    """

    def __init__(self, bandwidth=0.05, max_iter=300):
        self.bandwidth = bandwidth
        self.stop_thresh = bandwidth * 1e-3
        self.max_iter = max_iter
        self._variant = "blurring"

    def _vote(self, A):
        a = as_numpy(A, "A")
        if a.ndim != 2 or a.shape[1] != 3:
            raise ValueError(f"A: expected an (N, 3) tensor, got shape {tuple(a.shape)}")
        zeros = np.zeros((1,) + a.shape, dtype=a.dtype)
        kp = _posevote.vote("voter/meanshift", a, zeros, None, variant=self._variant,
                            bandwidth_m=float(self.bandwidth), max_iterations=int(self.max_iter) + 1)
        return a, kp

    def fit(self, A, ret_mid_res=False):
        if ret_mid_res:
            raise NotImplementedError("posevote.compat MeanShiftTorch.fit(ret_mid_res=True): the converged modes "
                                      "of every vote are not returned by voter/meanshift")
        a, kp = self._vote(A)
        center = kp.positions[0]
        labels = self._labels(a, center, int(kp.inlier_counts[0]))
        ctr = like_input(center, A) if is_tensor(A) else center
        if is_tensor(A):
            labels = torch.from_numpy(labels).to(A.device)
        return ctr, labels

    def _labels(self, a, center, count):
        return _nearest_labels(a, center, count)

    def fit_multi_clus(self, A):
        raise NotImplementedError("posevote.compat MeanShiftTorch.fit_multi_clus: not provided (it needs every "
                                  "converged mode; see docs/python.md)")


def best_fit_transform(A, B):
    """FFB6D's best_fit_transform(A, B): the 3×4 [R | t] (float64 numpy) of the least-squares rigid
    fit B ≈ R·A + t with the reflection fix, by solver/kabsch (Kabsch/Umeyama without scale).
    A: (N, 3) model points, B: (N, 3) camera points; numpy or tensors. Differences: only 3-D
    points (the reference takes any m), and fewer than 3 non-collinear points raise
    posevote.DegenerateError where the reference returns an arbitrary rotation."""
    a = as_numpy(A, "A", np.float64)
    b = as_numpy(B, "B", np.float64)
    if a.shape != b.shape:
        raise ValueError(f"A, B: expected the same shape, got {a.shape} and {b.shape}")
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"A: expected an (N, 3) array (posevote solves 3-D fits), got shape {a.shape}")
    R, t = _posevote.solve("solver/kabsch", a, b)
    T = np.zeros((3, 4))
    T[:, :3] = R
    T[:, 3] = t
    return T


def cal_auc(add_dis, max_dis=0.1):
    """FFB6D/PVN3D's cal_auc(add_dis, max_dis=0.1) (Basic_Utils.cal_auc, VOCap): the YCB-Video AUC in
    percent. With max_dis = 0.1 it is posevote.ycb_video_auc. The reference's VOCap integrates to
    0.1 and scales by 10 whatever max_dis is; for another max_dis the same closed form is
    evaluated here with those constants, so the value is the reference's. Accuracies are
    float64 here (the reference's float32 differs by ~1e-7 relative); NaN distances count as
    misses (the reference's sum would be NaN)."""
    d = as_numpy(add_dis, "add_dis", np.float64).reshape(-1)
    if max_dis == 0.1:
        return float(_posevote.ycb_video_auc(d, 0.1))
    n = d.shape[0]
    if n == 0:
        return 0.0
    finite = np.sort(d[np.isfinite(d) & (d <= max_dis)])
    m = finite.shape[0]
    if m == 0:
        return 0.0
    # VOCap on [0, d_1..d_m, 0.1] with accuracies k/n: Σ_k (d_k − d_{k−1})·k/n + (0.1 − d_m)·m/n.
    return float(100.0 * 10.0 * (0.1 * m - finite[:-1].sum()) / n)
