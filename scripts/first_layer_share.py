#!/usr/bin/python3
"""How much of the point branch's first layer each input carries, per checkpoint (docs/training.md).

    /usr/bin/python3 scripts/first_layer_share.py --dataset data/synth-val \
        models/dftr-synth-tiny.pt runs/RUN/checkpoints/epoch_0016.pt ...

The point branch of backbone/randla starts with fc0, a 1×1 convolution of the 9 cloud rows
(xyz in metres, rgb 0–255 times the backbone's `color_scale`, the unit normal) followed by
BatchNorm. BatchNorm divides each output channel by its spread, so what an input contributes to a
channel is |w| × the input's own spread. This script measures the spread of xyz and rgb on the
frames of a split (every valid pixel of the first --max-frames frames, back-projected with the
frame's K) and takes 1/√3 for each normal component (a unit vector's per-component spread when its
directions are spread evenly), then prints, per checkpoint and fc0 channel, the share of each
input group: sqrt(sum over the group's rows of (w·σ)²), normalised over the three groups.

It does the same for the first local spatial encoding (dilated_res_blocks.0.lfa.mlp1), whose 10
inputs per neighbour are [‖Δ‖, Δ, x_i, x_j] with Δ = x_i − x_j: since x_j = x_i − Δ, its output is
w_d·‖Δ‖ + (w_Δ − w_j)·Δ + (w_i + w_j)·x_i, the local shape (‖Δ‖, Δ) against the absolute position
x_i. The spreads of Δ and ‖Δ‖ come from the 16 nearest neighbours among --points pixels drawn at
random from each frame's valid depth (the pyramid's level 0).
"""
import argparse
import math
import sys

import numpy as np
import torch
import yaml

try:
    import posevote
except ImportError as e:  # pragma: no cover - usage message
    sys.exit(f"error: cannot import posevote ({e}); run with PYTHONPATH=build/python (a build with POSEVOTE_PYTHON)")


def input_spreads(dataset, split, max_frames, points, neighbours=16):
    ds = posevote.BopDataset(dataset, split)
    rng = np.random.default_rng(0)
    xyz, rgb, delta, dist = [], [], [], []
    frames = [(s, i) for s in ds.scene_ids for i in ds.image_ids(s)][:max_frames]
    if not frames:
        sys.exit(f"error: {dataset}/{split}: no frames")
    for scene_id, im_id in frames:
        fr = ds.load_frame(scene_id, im_id)
        depth = np.asarray(fr["depth"], dtype=np.float64)  # metres
        K = np.asarray(fr["K"])
        rows, cols = np.nonzero(depth > 0)
        z = depth[rows, cols]
        xyz.append(np.stack([(cols - K[0, 2]) * z / K[0, 0], (rows - K[1, 2]) * z / K[1, 1], z], axis=1))
        rgb.append(np.asarray(fr["rgb"], dtype=np.float64)[rows, cols])
        p = xyz[-1][rng.choice(len(z), size=min(points, len(z)), replace=False)]
        d2 = ((p[:, None, :] - p[None, :, :]) ** 2).sum(-1)
        nearest = np.argpartition(d2, neighbours, axis=1)[:, :neighbours]
        rel = p[:, None, :] - p[nearest]  # n×k×3
        delta.append(rel.reshape(-1, 3))
        dist.append(np.linalg.norm(rel, axis=-1).ravel())
    return (np.concatenate(xyz).std(axis=0), np.concatenate(rgb).std(axis=0), np.concatenate(delta).std(axis=0),
            np.concatenate(dist).std(), len(frames))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("checkpoints", nargs="+")
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--split", default="test")
    ap.add_argument("--max-frames", type=int, default=20)
    ap.add_argument("--points", type=int, default=2048)
    args = ap.parse_args()

    xyz_sd, rgb_sd, delta_sd, dist_sd, n = input_spreads(args.dataset, args.split, args.max_frames, args.points)
    print(f"spreads over {n} frames of {args.dataset}/{args.split}: xyz {np.round(xyz_sd, 3).tolist()} m, "
          f"rgb {np.round(rgb_sd, 1).tolist()} (0-255), normals 1/sqrt(3) = {1 / math.sqrt(3):.3f}, "
          f"16-NN delta {np.round(delta_sd, 4).tolist()} m, |delta| {dist_sd:.4f} m")
    for path in args.checkpoints:
        try:
            ckpt = torch.load(path, map_location="cpu")
        except (OSError, RuntimeError) as e:
            sys.exit(f"error: {path}: cannot read a checkpoint ({e})")
        if not isinstance(ckpt, dict) or "tensors" not in ckpt or "config" not in ckpt:
            sys.exit(f"error: {path}: not a posevote checkpoint (expected the keys format, config, tensors)")
        tensors, config = ckpt["tensors"], yaml.safe_load(ckpt["config"])
        backbone = config.get("point_backbone", {})
        if backbone.get("type") != "backbone/randla" or "point_backbone.fc0.conv.weight" not in tensors:
            sys.exit(f"error: {path}: point_backbone is {backbone.get('type')}, expected backbone/randla with fc0")
        scale = float(backbone.get("params", {}).get("color_scale", 1.0))
        w = tensors["point_backbone.fc0.conv.weight"].reshape(-1, 9)
        sigma = np.concatenate([xyz_sd, rgb_sd * scale, np.full(3, 1 / math.sqrt(3))])
        contrib = np.abs(w.double().numpy()) * sigma[None, :]
        print(f"{path} (color_scale {scale:g}): fc0 share per channel, xyz / rgb / normal")
        for c, row in enumerate(contrib):
            groups = np.array([np.linalg.norm(row[0:3]), np.linalg.norm(row[3:6]), np.linalg.norm(row[6:9])])
            share = groups / groups.sum()
            print(f"  channel {c}: {share[0]:6.1%} / {share[1]:6.1%} / {share[2]:6.1%}   "
                  f"(rgb / normal = {groups[1] / groups[2]:.3g}x)")
        w = tensors["point_backbone.dilated_res_blocks.0.lfa.mlp1.conv.weight"].double().numpy()
        w = w.reshape(w.shape[0], 10)
        print(f"  local spatial encoding (block 0): share of the local shape (|delta|, delta) against x_i")
        for c, row in enumerate(w):
            local = np.linalg.norm(np.concatenate([[row[0] * dist_sd], (row[1:4] - row[7:10]) * delta_sd]))
            absolute = np.linalg.norm((row[4:7] + row[7:10]) * xyz_sd)
            print(f"  channel {c}: local {local / (local + absolute):6.1%}, absolute {absolute / (local + absolute):6.1%}")


if __name__ == "__main__":
    main()
