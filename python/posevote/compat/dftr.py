"""Drop-in for DFTr (junzastar/DFTr_Voting): models/utils_my/iteration_decode_kps.py vector2Kps."""
import numpy as np

from .. import _posevote
from ._common import as_numpy


class vector2Kps:  # noqa: N801  (the reference's name)
    """DFTr's vector2Kps. linear_decode_point is weighted vector-wise voting, run by voter/wvwv."""

    def linear_decode_point(self, points_cur_obj, Pred_kp_vec, Pred_kp_vec_score, K=30):  # noqa: N803
        """points_cur_obj (M, 3), Pred_kp_vec (n_kps, M, 3), Pred_kp_vec_score (n_kps, M, 1) →
        (n_kps, 3) float64 numpy: per keypoint the top-K votes by score and the least-squares
        point x of Σ c (I − v vᵀ) x = Σ c (I − v vᵀ) p (np.linalg.lstsq's minimum-norm solution).
        voter/wvwv uses unit directions v = o/‖o‖; the reference uses the vectors as given, so the
        two agree for unit vectors (what DFTr's network is trained to predict) and a non-unit
        vector is normalised here. Top-K ties go to the lower point index (torch.topk leaves ties
        unspecified). Zero vectors and NaN votes are skipped rather than propagated."""
        p = as_numpy(points_cur_obj, "points_cur_obj")
        v = as_numpy(Pred_kp_vec, "Pred_kp_vec")
        c = as_numpy(Pred_kp_vec_score, "Pred_kp_vec_score")
        if v.ndim != 3 or v.shape[2] != 3 or v.shape[1] != p.shape[0]:
            raise ValueError(f"Pred_kp_vec: expected (n_kps, {p.shape[0]}, 3), got {tuple(v.shape)}")
        if c.ndim == 3:
            c = c[:, :, 0]
        top_k = int(K)
        if top_k < 1:
            raise ValueError(f"K: expected at least 1, got {K}")
        kp = _posevote.vote("voter/wvwv", p, v, c, top_k=min(top_k, p.shape[0]), offsets_have_magnitude=False)
        return np.asarray(kp.positions, dtype=np.float64)
