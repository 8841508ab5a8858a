#!/usr/bin/python3
"""Where a learned pipeline's fields go wrong, on a BOP split with ground truth (docs/training.md).

    PYTHONPATH=build/python /usr/bin/python3 scripts/diagnose_fields.py \
        --config configs/dftr-tiny.yaml --dataset data/synth-val [--max-frames 100] [--set key=value ...]

Per frame the pipeline runs once (posevote.Pipeline.run_frame); its per-point fields are compared
with the ground truth:
  - per object and field (the K keypoints, then the center): the mean error of the voted
    keypoint against the true one of the nearest instance of the object;
  - per object: the mean per-point offset error of the points the network labelled correctly;
  - the per-point offset error against the point's distance to the field point (binned), for
    the keypoints and the center separately.
For an object with symmetries (models_info.json) the true fields are those of the symmetric pose
nearest the prediction (the voted keypoints: per estimate; the per-point offsets: per instance),
as the scorer's keypoint error takes them. Offsets are point − field point, in metres.
"""
import argparse
import sys
from collections import defaultdict

import numpy as np

try:
    import posevote
except ImportError as e:  # pragma: no cover - usage message
    sys.exit(f"error: cannot import posevote ({e}); run with PYTHONPATH=build/python (a build with POSEVOTE_PYTHON)")


def nearest_symmetric(fields_obj, R, t, symmetries, predicted):
    """(F×3 posed fields, index of S) minimising the mean distance to `predicted` (F×3 or N×F×3)."""
    best, best_err = None, np.inf
    for S in symmetries:
        posed = (R @ (S[:3, :3] @ fields_obj.T + S[:3, 3:4]) + t.reshape(3, 1)).T
        err = np.mean(np.linalg.norm(predicted - posed, axis=-1))
        if err < best_err:
            best, best_err = posed, err
    return best


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", required=True)
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--split", default="test")
    ap.add_argument("--max-frames", type=int, default=0)
    ap.add_argument("--keypoints", type=int, default=8)
    ap.add_argument("--set", action="append", default=[], dest="overrides")
    args = ap.parse_args()

    ds = posevote.BopDataset(args.dataset, args.split)
    objects = posevote.ObjectSet.load(f"{args.dataset}/models", args.keypoints)
    pipe = posevote.Pipeline.from_yaml(args.config, args.overrides)
    symmetries = {}
    for obj_id in objects.ids():
        s = np.asarray(ds.symmetries(obj_id))
        symmetries[obj_id] = s if s.size else np.eye(4)[None]
    frames = [(s, i) for s in ds.scene_ids for i in ds.image_ids(s)]
    if args.max_frames > 0:
        frames = frames[: args.max_frames]

    voted_err = defaultdict(list)        # (obj, field) -> errors (m)
    point_err = defaultdict(list)        # obj -> per-point mean-over-fields error (m)
    by_distance = defaultdict(list)      # ("kp"|"ctr", bin) -> errors
    seg_right = seg_total = 0
    bins = np.array([0.0, 0.02, 0.04, 0.06, 0.08, 0.10, 0.15, 1e9])
    for scene_id, im_id in frames:
        fr = ds.load_frame(scene_id, im_id, masks_visib=True)
        K = np.asarray(fr["K"])
        gts = fr["ground_truth"]
        result = pipe.run_frame(fr["rgb"], fr["depth"], K, objects)  # load_frame gives metres
        f = result.fields
        pts = np.asarray(f["points"], dtype=np.float64)
        pix = np.asarray(f["pixel_index"])
        labels = np.asarray(f["labels"])
        offs = np.asarray(f["offsets"], dtype=np.float64)  # F×N×3
        width = fr["depth"].shape[1]
        rows, cols = pix // width, pix % width
        # The instance whose visible mask holds each point.
        inst = np.full(len(pts), -1)
        for g, mask in enumerate(fr["masks_visib"]):
            inst[np.asarray(mask)[rows, cols] > 0] = g
        for g, gt in enumerate(gts):
            obj = gt["obj_id"]
            if obj not in objects:
                continue
            model = objects[obj]
            fields_obj = np.asarray(model.field_points(True))
            R, t = np.asarray(gt["R"]), np.asarray(gt["t"]).reshape(3)
            sel = inst == g
            seg_total += int(sel.sum())
            right = sel & (labels == obj)
            seg_right += int(right.sum())
            if right.sum() == 0:
                continue
            p = pts[right]
            pred_fields = p[None, :, :] - offs[:, right, :]  # F×n×3: the point minus its offset
            posed = nearest_symmetric(fields_obj, R, t, symmetries[obj], pred_fields.transpose(1, 0, 2))
            true_off = p[None, :, :] - posed[:, None, :]
            err = np.linalg.norm(offs[:, right, :] - true_off, axis=-1)  # F×n
            point_err[obj].extend(err.mean(axis=0).tolist())
            dist = np.linalg.norm(true_off, axis=-1)
            nk = fields_obj.shape[0] - 1
            for kind, sl in (("kp", slice(0, nk)), ("ctr", slice(nk, nk + 1))):
                b = np.digitize(dist[sl].ravel(), bins) - 1
                for bi, e in zip(b, err[sl].ravel()):
                    by_distance[(kind, bi)].append(e)
        for pose in result.poses:
            if not pose.ok:
                continue
            cands = [gt for gt in gts if gt["obj_id"] == pose.obj_id]
            if not cands:
                continue
            gt = min(cands, key=lambda g: np.linalg.norm(np.asarray(g["t"]).reshape(3) - np.asarray(pose.t).reshape(3)))
            fields_obj = np.asarray(objects[pose.obj_id].field_points(True))
            voted = np.asarray(pose.keypoints.positions)
            if voted.shape != fields_obj.shape:
                continue
            posed = nearest_symmetric(fields_obj, np.asarray(gt["R"]), np.asarray(gt["t"]).reshape(3),
                                      symmetries[pose.obj_id], voted)
            for fi, e in enumerate(np.linalg.norm(voted - posed, axis=1)):
                voted_err[(pose.obj_id, fi)].append(e)

    print(f"{len(frames)} frames of {args.dataset}/{args.split}; config {args.config} {' '.join(args.overrides)}")
    print(f"points on objects labelled right: {100.0 * seg_right / max(1, seg_total):.1f} % of {seg_total}")
    nf = args.keypoints + 1
    print("\nvoted field error (mm) per object: keypoints 0.." + str(nf - 2) + ", then the center")
    print("obj  sym " + " ".join(f"{'kp' + str(k):>6}" for k in range(nf - 1)) + "    ctr  kp mean")
    for obj in objects.ids():
        row = [np.mean(voted_err[(obj, k)]) * 1e3 if voted_err[(obj, k)] else np.nan for k in range(nf)]
        sym = "yes" if symmetries[obj].shape[0] > 1 else "no"
        print(f"{obj:3d}  {sym:>3} " + " ".join(f"{v:6.1f}" for v in row[:-1]) + f" {row[-1]:6.1f}  {np.nanmean(row[:-1]):6.1f}")
    print("\nper-point offset error (mm, mean over fields) per object, points labelled right:")
    for obj in objects.ids():
        e = np.asarray(point_err[obj]) * 1e3
        if e.size:
            print(f"  obj {obj}: mean {e.mean():6.1f}  median {np.median(e):6.1f}  ({e.size} points)")
    print("\nper-point offset error (mm) against the point's distance to the field point:")
    print("  distance (cm)     keypoints (mean / median / n)       center (mean / median / n)")
    for bi in range(len(bins) - 1):
        hi = "inf" if bins[bi + 1] > 10 else f"{bins[bi + 1] * 100:.0f}"
        cells = []
        for kind in ("kp", "ctr"):
            e = np.asarray(by_distance[(kind, bi)]) * 1e3
            cells.append(f"{e.mean():7.1f} / {np.median(e):6.1f} / {e.size:6d}" if e.size else f"{'-':>7}   {'':>6}   {0:6d}")
        print(f"  {bins[bi] * 100:4.0f}-{hi:>3}       {cells[0]}       {cells[1]}")


if __name__ == "__main__":
    main()
