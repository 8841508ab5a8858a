#!/usr/bin/python3
"""Training runs side by side at equal steps and epochs, for one-change ablations (docs/training.md).

    /usr/bin/python3 scripts/compare_runs.py runs/A runs/B [runs/C ...] [--window 495] [--max-step N]

Reads each run's steps.csv (every step's loss terms) and metrics.csv (every validated epoch) as
`posevote train` writes them, and prints
  - per window of --window steps (default: one epoch of the first run), the mean seg, kp and ctr
    loss of every run over the steps that all the runs have reached (a step still being written is
    skipped);
  - per epoch that every run has validated, its per-epoch validation figures (ADD-S AUC,
    ADD(-S) < 0.1 d, keypoint error).
"""
import argparse
import csv
import pathlib
import sys


def read_steps(run):
    path = pathlib.Path(run) / "steps.csv"
    steps = {}
    try:
        with open(path, newline="") as f:
            for row in csv.DictReader(f):
                try:
                    steps[int(row["step"])] = (int(row["epoch"]), float(row["seg"]), float(row["kp"]), float(row["ctr"]))
                except (TypeError, ValueError, KeyError):
                    continue  # the line being written
    except OSError as e:
        sys.exit(f"error: {path}: {e.strerror}")
    if not steps:
        sys.exit(f"error: {path}: no complete step rows (expected the columns epoch, step, seg, kp, ctr)")
    return steps


def read_metrics(run):
    path = pathlib.Path(run) / "metrics.csv"
    out = {}
    if not path.exists():
        return out
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            try:
                out[int(row["epoch"])] = (float(row["add_s_auc"]), float(row["add_or_adds_01d_pct"]),
                                          float(row["keypoint_error_mm"]))
            except (TypeError, ValueError, KeyError):
                continue
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--window", type=int, default=0, help="steps per row (default: the first run's steps per epoch)")
    ap.add_argument("--max-step", type=int, default=0)
    args = ap.parse_args()
    if len(args.runs) < 2:
        sys.exit("error: give at least two run folders")
    steps = [read_steps(r) for r in args.runs]
    common = set(steps[0])
    for s in steps[1:]:
        common &= set(s)
    if args.max_step > 0:
        common = {k for k in common if k <= args.max_step}
    if not common:
        sys.exit("error: the runs have no step in common")
    window = args.window
    if window <= 0:
        first_epoch = [k for k, v in steps[0].items() if v[0] == 1]
        window = max(first_epoch) if first_epoch else 500
    names = [pathlib.Path(r).name for r in args.runs]
    print("mean loss per window of steps: seg / kp / ctr, for " + ", ".join(names))
    last = max(common)
    for lo in range(1, last + 1, window):
        ks = [k for k in range(lo, lo + window) if k in common]
        if not ks:
            continue
        cells = []
        for s in steps:
            seg = sum(s[k][1] for k in ks) / len(ks)
            kp = sum(s[k][2] for k in ks) / len(ks)
            ctr = sum(s[k][3] for k in ks) / len(ks)
            cells.append(f"{seg:.3f} / {kp:.4f} / {ctr:.4f}")
        print(f"  steps {ks[0]:>6}-{ks[-1]:<6} " + "   ".join(cells))
    metrics = [read_metrics(r) for r in args.runs]
    epochs = sorted(set.intersection(*(set(m) for m in metrics))) if all(metrics) else []
    if epochs:
        print("per-epoch validation: ADD-S AUC / ADD(-S) < 0.1 d % / keypoint error mm, for " + ", ".join(names))
        for e in epochs:
            cells = [f"{m[e][0]:6.2f} / {m[e][1]:5.1f} / {m[e][2]:6.1f}" for m in metrics]
            print(f"  epoch {e:>3}  " + "   ".join(cells))


if __name__ == "__main__":
    main()
