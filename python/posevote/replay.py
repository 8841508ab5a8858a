"""Files for predictor/replay: a PyTorch model's outputs, one .npz per frame, that
`posevote eval --config configs/replay.yaml --dataset ROOT` votes and scores with any voter
(docs/python.md, "Replay").

    from posevote import replay
    end_points = model(inputs)            # FFB6D / PVN3D / DFTr forward pass over a batch
    replay.save_outputs(ROOT, scene_ids, im_ids, points=inputs["cld_rgb_nrm"][:, :3, :],
                        pred_rgbd_segs=end_points["pred_rgbd_segs"],
                        pred_kp_ofs=end_points["pred_kp_ofs"], pred_ctr_ofs=end_points["pred_ctr_ofs"])

Torch tensors (any device) and numpy arrays are accepted; float arrays keep their dtype
(float32 or float64).
"""
import os
import pathlib
import tempfile

import numpy as np

from .compat._common import as_numpy


def frame_path(root, scene_id, im_id, *, split="test", dir=None):  # noqa: A002 (predictor/replay's param)
    """Where predictor/replay reads frame (scene_id, im_id): ROOT/SPLIT/SCENE/replay/IMAGE.npz,
    or DIR/SCENE/IMAGE.npz with dir (predictor.params.dir), 6-digit ids."""
    image = f"{int(im_id):06d}.npz"
    if dir is not None:
        return pathlib.Path(dir) / f"{int(scene_id):06d}" / image
    return pathlib.Path(root) / split / f"{int(scene_id):06d}" / "replay" / image


def _points(points, n):
    p = as_numpy(points, "points")
    if p.ndim == 2 and p.shape == (n, 3):
        return p
    if p.ndim == 2 and p.shape[1] == n and p.shape[0] >= 3:  # channels first (cld_rgb_nrm: xyz first)
        return p[:3].T
    raise ValueError(f"points: expected ({n}, 3) or channels-first (C >= 3, {n}) (xyz the first three), "
                     f"got {tuple(p.shape)}")


def _label_scores(seg, n):
    s = as_numpy(seg, "seg")
    if s.ndim == 2 and s.shape[1] == n:  # (C, N): FFB6D / PVN3D pred_rgbd_segs[b]
        return s.T
    if s.ndim == 2 and s.shape[0] == n:  # (N, C)
        return s
    raise ValueError(f"seg: expected (C, {n}) or ({n}, C) label scores, got {tuple(s.shape)}")


def _confidences(confidences, fields, n):
    c = as_numpy(confidences, "confidences")
    if c.ndim == 3 and c.shape[2] == 1:  # DFTr's (F, N, 1) scores
        c = c[:, :, 0]
    if c.shape != (fields, n):
        raise ValueError(f"confidences: expected ({fields}, {n}) or ({fields}, {n}, 1) (one row per keypoint"
                         f"{', the center last' if fields else ''}), got {tuple(c.shape)}")
    if not np.all((c >= 0) & (c <= 1)):
        raise ValueError("confidences: expected values in [0, 1] (sigmoid scores)")
    return c


def write_frame(path, *, points, kp_ofs, scene_id, im_id, seg=None, labels=None, ctr_ofs=None,
                confidences=None, class_ids=None, compressed=False):
    """Writes one frame's fields as predictor/replay reads them; returns the path.

    points (N, 3) camera frame, metres, or channels-first (C >= 3, N); kp_ofs (K, N, 3) keypoint
    offsets = point − keypoint (pred_kp_ofs[b]); seg (C, N) or (N, C) label scores / logits
    (pred_rgbd_segs[b]), or labels (N,) integer classes; ctr_ofs (N, 3) or (1, N, 3)
    (pred_ctr_ofs[b]); confidences (F, N) or (F, N, 1) in [0, 1], F = K + 1 with ctr_ofs (the
    center last), else K; class_ids (C,) the BOP object id of each class (0 = background;
    default: class c is object c). The file is written to a temporary name in its folder and
    renamed, so a reader never sees half of it."""
    kp = as_numpy(kp_ofs, "kp_ofs")
    if kp.ndim != 3 or kp.shape[2] != 3 or kp.shape[0] < 1:
        raise ValueError(f"kp_ofs: expected (K, N, 3) keypoint offsets, got {tuple(kp.shape)}")
    n = kp.shape[1]
    arrays = {"points": _points(points, n), "kp_offsets": kp,
              "scene_id": np.int64(scene_id), "im_id": np.int64(im_id)}
    if (seg is None) == (labels is None):
        raise ValueError("give exactly one of seg (label scores) and labels")
    if seg is not None:
        arrays["label_scores"] = _label_scores(seg, n)
    else:
        lab = as_numpy(labels, "labels", floating=False)
        if lab.shape != (n,) or lab.dtype.kind not in "iub":
            raise ValueError(f"labels: expected ({n},) integers, got {lab.dtype} {tuple(lab.shape)}")
        arrays["labels"] = lab.astype(np.int64)
    if ctr_ofs is not None:
        ctr = as_numpy(ctr_ofs, "ctr_ofs")
        if ctr.ndim == 3 and ctr.shape[0] == 1:
            ctr = ctr[0]
        if ctr.shape != (n, 3):
            raise ValueError(f"ctr_ofs: expected ({n}, 3) or (1, {n}, 3) center offsets, got {tuple(ctr.shape)}")
        arrays["ctr_offsets"] = ctr
    if confidences is not None:
        arrays["confidences"] = _confidences(confidences, kp.shape[0] + (ctr_ofs is not None), n)
    if class_ids is not None:
        ids = np.asarray(class_ids)
        if ids.ndim != 1 or ids.dtype.kind not in "iu" or (ids < 0).any():
            raise ValueError("class_ids: expected (C,) non-negative integer object ids")
        if "label_scores" in arrays and ids.shape[0] != arrays["label_scores"].shape[1]:
            raise ValueError(f"class_ids: {ids.shape[0]} ids for {arrays['label_scores'].shape[1]} classes")
        arrays["class_ids"] = ids.astype(np.int64)
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            (np.savez_compressed if compressed else np.savez)(f, **{k: np.asarray(v, order="C") for k, v in arrays.items()})
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def save_outputs(root, scene_ids, im_ids, *, points, pred_kp_ofs, pred_rgbd_segs=None, labels=None,
                 pred_ctr_ofs=None, pred_kp_ofs_score=None, pred_ctr_ofs_score=None, class_ids=None,
                 split="test", dir=None, compressed=False):  # noqa: A002
    """One batch of a reference network's outputs → one replay file per frame (frame_path);
    returns the paths.

    scene_ids, im_ids (B,) the frames; points (B, N, 3) or channels-first (B, C >= 3, N) (e.g.
    cld_rgb_nrm); the network's tensors by the references' names: pred_kp_ofs (B, K, N, 3),
    pred_rgbd_segs (B, C, N) (or (B, N, C)) or labels (B, N), pred_ctr_ofs (B, 1, N, 3), DFTr's
    pred_kp_ofs_score (B, K, N, 1) and pred_ctr_ofs_score (B, 1, N, 1) (the confidences; both,
    or only the keypoints' without pred_ctr_ofs)."""
    scene_ids = np.asarray(as_numpy(scene_ids, "scene_ids", floating=False)).reshape(-1)
    im_ids = np.asarray(as_numpy(im_ids, "im_ids", floating=False)).reshape(-1)
    if scene_ids.shape != im_ids.shape:
        raise ValueError(f"scene_ids and im_ids: expected one of each per frame, got {scene_ids.shape[0]} and "
                         f"{im_ids.shape[0]}")
    batch = scene_ids.shape[0]
    kp = as_numpy(pred_kp_ofs, "pred_kp_ofs")
    if kp.ndim != 4 or kp.shape[0] != batch:
        raise ValueError(f"pred_kp_ofs: expected ({batch}, K, N, 3), got {tuple(kp.shape)}")
    confidences = None
    if pred_kp_ofs_score is not None:
        parts = [as_numpy(pred_kp_ofs_score, "pred_kp_ofs_score")]
        if pred_ctr_ofs is not None:
            if pred_ctr_ofs_score is None:
                raise ValueError("pred_ctr_ofs_score: expected with pred_kp_ofs_score and pred_ctr_ofs (one row per field)")
            parts.append(as_numpy(pred_ctr_ofs_score, "pred_ctr_ofs_score"))
        parts = [p if p.ndim == 4 else p[..., None] for p in parts]  # (B, F, N) → (B, F, N, 1)
        confidences = np.concatenate(parts, axis=1)

    def item(x, b):
        return None if x is None else x[b]

    return [write_frame(frame_path(root, scene_ids[b], im_ids[b], split=split, dir=dir),
                        points=item(points, b), kp_ofs=kp[b], scene_id=scene_ids[b], im_id=im_ids[b],
                        seg=item(pred_rgbd_segs, b), labels=item(labels, b), ctr_ofs=item(pred_ctr_ofs, b),
                        confidences=item(confidences, b), class_ids=class_ids, compressed=compressed)
            for b in range(batch)]
