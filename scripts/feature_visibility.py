#!/usr/bin/python3
"""How often the part of an object that fixes its orientation is in view (docs/training.md).

    PYTHONPATH=build/python /usr/bin/python3 scripts/feature_visibility.py --dataset data/synth-val \
        [--split test] [--min-vertices 3]

For the built-in `posevote synth` objects whose shape and texture are symmetric but for one part:
  - 6 striped_can: the coloured band (vertex colour 20, 20, 200 in obj_000006.ply); with it out of
    view the can looks the same turned about its axis;
  - 3 handle_box: the handle (vertices beyond the box's +x face, x > 30 mm in the model frame).
A model vertex of the part is in view when, posed with the ground truth and projected with the
frame's K, it lands on a pixel of the instance's visible mask whose depth is within --tolerance-mm
of the vertex's. An instance shows the part when at least --min-vertices of its vertices are in
view. Prints, per object, how many instances show it, over the split's ground truth, and for the
striped can the share of turns about its axis that stay within 0.1 d in ADD (the mean displacement
of the model's vertices, θ in 0.5° steps, against 0.1 × models_info.json's diameter): how often a
guess is right when the band is out of view.
"""
import argparse
import json
import sys

import numpy as np

try:
    import posevote
except ImportError as e:  # pragma: no cover - usage message
    sys.exit(f"error: cannot import posevote ({e}); run with PYTHONPATH=build/python (a build with POSEVOTE_PYTHON)")


def read_ascii_ply(path):
    """(N×3 vertices in the file's units, N×3 colours) of an ASCII PLY with x y z … red green blue."""
    with open(path) as f:
        if f.readline().strip() != "ply":
            sys.exit(f"error: {path}: not a PLY file")
        names, count, element = [], None, None
        for line in f:
            words = line.split()
            if words[:1] == ["format"] and words[1] != "ascii":
                sys.exit(f"error: {path}: {words[1]} PLY; this script reads the ASCII PLYs posevote synth writes")
            elif words[:1] == ["element"]:
                element = words[1]
                if element == "vertex":
                    count = int(words[2])
            elif words[:1] == ["property"] and element == "vertex":
                names.append(words[-1])
            elif words == ["end_header"]:
                break
        if count is None:
            sys.exit(f"error: {path}: no vertex element in the header")
        rows = [f.readline().split() for _ in range(count)]
    for needed in ("x", "y", "z", "red", "green", "blue"):
        if needed not in names:
            sys.exit(f"error: {path}: vertex property {needed} missing")
    a = np.asarray(rows, dtype=np.float64)
    col = {n: i for i, n in enumerate(names)}
    return a[:, [col["x"], col["y"], col["z"]]], a[:, [col["red"], col["green"], col["blue"]]]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--split", default="test")
    ap.add_argument("--min-vertices", type=int, default=3)
    ap.add_argument("--tolerance-mm", type=float, default=4.0)
    args = ap.parse_args()

    parts = {}
    for obj, name in ((6, "band"), (3, "handle")):
        path = f"{args.dataset}/models/obj_{obj:06d}.ply"
        try:
            v, c = read_ascii_ply(path)
        except OSError as e:
            sys.exit(f"error: {path}: {e.strerror}")
        sel = np.all(c == [20, 20, 200], axis=1) if obj == 6 else v[:, 0] > 30.0 + 1e-3
        if not sel.any():
            sys.exit(f"error: {path}: no vertex of the {name} (is this a posevote synth dataset?)")
        parts[obj] = (name, v[sel] / 1000.0)  # metres
        if obj == 6:
            can_vertices = v

    info_path = f"{args.dataset}/models/models_info.json"
    try:
        with open(info_path) as f:
            diameter = float(json.load(f)["6"]["diameter"])
    except (OSError, KeyError, ValueError) as e:
        sys.exit(f"error: {info_path}: no diameter for object 6 ({e})")
    turns = np.radians(np.arange(0.0, 360.0, 0.5))
    within = 0
    for t in turns:
        R = np.array([[np.cos(t), -np.sin(t), 0.0], [np.sin(t), np.cos(t), 0.0], [0.0, 0.0, 1.0]])
        within += np.linalg.norm(can_vertices @ R.T - can_vertices, axis=1).mean() < 0.1 * diameter

    ds = posevote.BopDataset(args.dataset, args.split)
    shown = {obj: [] for obj in parts}
    for scene_id in ds.scene_ids:
        for im_id in ds.image_ids(scene_id):
            fr = ds.load_frame(scene_id, im_id, masks_visib=True)
            K = np.asarray(fr["K"])
            depth = np.asarray(fr["depth"], dtype=np.float64)
            h, w = depth.shape
            for g, gt in enumerate(fr["ground_truth"]):
                obj = gt["obj_id"]
                if obj not in parts:
                    continue
                X = (np.asarray(gt["R"]) @ parts[obj][1].T).T + np.asarray(gt["t"]).reshape(1, 3)
                u = np.round(K[0, 0] * X[:, 0] / X[:, 2] + K[0, 2]).astype(int)
                r = np.round(K[1, 1] * X[:, 1] / X[:, 2] + K[1, 2]).astype(int)
                inside = (X[:, 2] > 0) & (u >= 0) & (u < w) & (r >= 0) & (r < h)
                mask = np.asarray(fr["masks_visib"][g]) > 0
                seen = np.zeros(len(X), dtype=bool)
                seen[inside] = mask[r[inside], u[inside]] & (
                    np.abs(depth[r[inside], u[inside]] - X[inside, 2]) * 1000.0 <= args.tolerance_mm)
                shown[obj].append(int(seen.sum()))
    print(f"{args.dataset}/{args.split}: instances whose part is in view (>= {args.min_vertices} of its vertices)")
    for obj, counts in shown.items():
        counts = np.asarray(counts)
        if counts.size == 0:
            print(f"  obj {obj} ({parts[obj][0]}): no instances")
            continue
        k = int((counts >= args.min_vertices).sum())
        print(f"  obj {obj} ({parts[obj][0]}, {len(parts[obj][1])} vertices): {k} of {counts.size} instances "
              f"({100.0 * k / counts.size:.1f} %), median {int(np.median(counts))} vertices in view")
    print(f"  obj 6: a turn about its axis is within 0.1 d (ADD) for {100.0 * within / len(turns):.1f} % of the angles "
          f"(diameter {diameter:.1f} mm)")


if __name__ == "__main__":
    main()
