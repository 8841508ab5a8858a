#!/usr/bin/env python3
"""Python binding benchmarks (docs/python.md, "Benchmarks"), all in one run:

1. Per-call overhead of the binding: posevote.vote('voter/wvwv', ...) at M = 2 000 (9 fields,
   5° angular noise, 10 % outlier directions, confidences) against the C++ voting benchmark on
   the same votes: this script writes them to an .npz that voting_benchmark's BM_VoterFile reads
   (POSEVOTE_VOTES_NPZ), top-80 and all votes (benchmarks/voting_benchmark.cc, run as a
   subprocess, alternating with the Python timings over two rounds, the best of each side kept,
   so both are measured at the same machine load), in wall time and in CPU time (the process's
   time on a core: what a loaded machine disturbs least). BM_Voter's own synthetic votes of the
   same sizes are listed beside them. Then the same ratio inside this process, call by call.
2. posevote.compat's MeanShift (FFB6D blurring) and WVWV (DFTr linear_decode_point) against
   straightforward torch / numpy implementations of the same definitions, in this process.

Usage: PYTHONPATH=build/python /usr/bin/python3 benchmarks/python_binding_benchmark.py [BUILD_DIR]
"""
import json
import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
import torch

import posevote
from posevote.compat import dftr, ffb6d


def votes(m, fields=9, seed=7):
    rng = np.random.default_rng(seed)
    kps = rng.uniform(-0.05, 0.05, size=(fields, 3)) + [0, 0, 0.8]
    pts = rng.uniform(-0.1, 0.1, size=(m, 3)) + [0, 0, 0.8]
    off = pts[None] - kps[:, None]
    norm = np.linalg.norm(off, axis=2, keepdims=True)
    d = off / norm
    d = d + rng.normal(scale=math.radians(5.0), size=d.shape)  # ≈ 5° angular noise
    d /= np.linalg.norm(d, axis=2, keepdims=True)
    out = rng.random(size=(fields, m)) < 0.1
    rnd = rng.normal(size=d.shape)
    d[out] = (rnd / np.linalg.norm(rnd, axis=2, keepdims=True))[out]
    conf = np.where(out, rng.uniform(0.0, 0.3, size=out.shape), rng.uniform(0.5, 1.0, size=out.shape))
    return pts.astype(np.float32), (d * norm).astype(np.float32), conf.astype(np.float32)


def best_times(fn, min_time=0.5, repetitions=3):
    """(wall, CPU) mean seconds per call over ≥ min_time of wall time, each the best of
    `repetitions` (CPU: this process's time on a core, which a loaded machine disturbs less)."""
    fn()
    best_wall, best_cpu = float("inf"), float("inf")
    for _ in range(repetitions):
        n, start, start_cpu = 0, time.perf_counter(), time.process_time()
        while True:
            fn()
            n += 1
            elapsed = time.perf_counter() - start
            if elapsed >= min_time:
                break
        best_wall = min(best_wall, elapsed / n)
        best_cpu = min(best_cpu, (time.process_time() - start_cpu) / n)
    return best_wall, best_cpu


def best_time(fn, min_time=0.5, repetitions=3):
    """Mean wall seconds per call over ≥ min_time, best of `repetitions`."""
    return best_times(fn, min_time, repetitions)[0]


def cpp_voting(build_dir, votes_npz):
    """Seconds per call of voting_benchmark's wvwv rows, the best of 10 repetitions of ≥ 0.05 s (as
    the Python side is timed): {("file" | "synthetic", "top80" | "all", "wall" | "cpu"): s}."""
    exe = os.path.join(build_dir, "bin", "voting_benchmark")
    out = subprocess.run([exe, "--benchmark_filter=(BM_VoterFile/wvwv_(top80|all)$)|"
                          "(BM_Voter/wvwv_(top80|all)/M:2000/simd:(-1|2)$)",
                          "--benchmark_min_time=0.05", "--benchmark_repetitions=10", "--benchmark_format=json"],
                         check=True, capture_output=True, text=True,
                         env={**os.environ, "POSEVOTE_VOTES_NPZ": votes_npz}).stdout
    result = {}
    for b in json.loads(out)["benchmarks"]:
        if b.get("run_type") == "iteration":
            scale = {"ns": 1e-9, "us": 1e-6, "ms": 1e-3}[b["time_unit"]]
            source = "file" if b["name"].startswith("BM_VoterFile/") else "synthetic"
            for clock, field in (("wall", "real_time"), ("cpu", "cpu_time")):
                key = (source, "top80" if "top80" in b["name"] else "all", clock)
                result[key] = min(result.get(key, float("inf")), b[field] * scale)
    return result


def meanshift_torch(a, h=0.05, max_iter=300):
    """Blurring Gaussian MeanShift, straight from its definition, vectorised in torch."""
    c = a.clone()
    for it in range(max_iter + 1):
        w = torch.exp(-0.5 * (torch.cdist(c, c) / h) ** 2)
        new = (w @ c) / w.sum(1, keepdim=True)
        move = (new - c).norm(dim=1).max()
        c = new
        if move < h * 1e-3:
            break
    inside = (torch.cdist(c, c) < h).sum(1)
    return c[int(torch.argmax(inside))]


def wvwv_numpy(p, v, c, k=80):
    """Weighted vector-wise voting, straight from its definition, vectorised in numpy."""
    out = np.empty((v.shape[0], 3))
    top = np.argsort(-c, axis=1)[:, :k]
    for f in range(v.shape[0]):
        vv = v[f, top[f]].astype(np.float64)
        vv /= np.linalg.norm(vv, axis=1, keepdims=True)
        w = c[f, top[f]].astype(np.float64)
        P = np.eye(3)[None] - vv[:, :, None] * vv[:, None, :]
        A = (w[:, None, None] * P).sum(0)
        b = (w[:, None, None] * P @ p[top[f]].astype(np.float64)[:, :, None]).sum(0)[:, 0]
        out[f] = np.linalg.lstsq(A, b, rcond=None)[0]
    return out


def main():
    build_dir = sys.argv[1] if len(sys.argv) > 1 else "build"
    print("uptime:", subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip())
    torch.set_num_threads(os.cpu_count() or 1)
    pts, off, conf = votes(2000)
    cpp, py = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        votes_npz = os.path.join(tmp, "votes.npz")
        np.savez(votes_npz, points=pts, offsets=off, confidences=conf)
        for _ in range(2):  # alternate the two sides; keep the best of each
            for key, t in cpp_voting(build_dir, votes_npz).items():
                cpp[key] = min(cpp.get(key, float("inf")), t)
            for name, params in (("top80", {}), ("all", {"top_k": 0})):
                times = best_times(lambda: posevote.vote("voter/wvwv", pts, off, conf, **params), 0.05, 10)
                for clock, t in zip(("wall", "cpu"), times):
                    py[(name, clock)] = min(py.get((name, clock), float("inf")), t)
    print(f"{'what':44s} {'clock':>5s} {'python':>10s} {'C++ same votes':>15s} {'ratio':>6s} {'C++ BM_Voter':>13s}")
    for name in ("top80", "all"):
        for clock in ("wall", "cpu"):
            p, c = py[(name, clock)], cpp[("file", name, clock)]
            print(f"{'posevote.vote(voter/wvwv, ' + name + ') M=2000':44s} {clock:>5s} {p * 1e6:8.1f}µs "
                  f"{c * 1e6:13.1f}µs {p / c:6.2f} {cpp[('synthetic', name, clock)] * 1e6:11.1f}µs")
    # The same ratio inside this process, call by call: posevote.vote's wall time against the C++
    # voter's own time on the same VoteInput (Pipeline.estimate's "vote" stage: util::Stopwatch
    # around Voter::Vote), the minimum of 4 000 alternating calls each, which a loaded machine
    # disturbs far less than means over time.
    objects = posevote.ObjectSet.synthetic(1)
    print(f"{'in process, min of 4000 calls':44s} {'wall':>5s} {'python':>10s} {'C++ voter':>15s} {'ratio':>6s}")
    for name, top_k in (("top80", 80), ("all", 0)):
        params = {} if top_k == 80 else {"top_k": 0}
        pipe = posevote.Pipeline.from_string(
            "posevote: 1\npredictor: {type: predictor/oracle}\n"
            f"voter: {{type: voter/wvwv, params: {{top_k: {top_k}}}}}\nsolver: {{type: solver/kabsch}}\n")
        t_py, t_cpp = float("inf"), float("inf")
        for _ in range(4000):
            start = time.perf_counter()
            posevote.vote("voter/wvwv", pts, off, conf, **params)
            t_py = min(t_py, time.perf_counter() - start)
            t_cpp = min(t_cpp, pipe.estimate(pts, off, conf, 1, objects).timings["vote"] * 1e-3)
        print(f"{'posevote.vote(voter/wvwv, ' + name + ') M=2000':44s} {'':5s} {t_py * 1e6:8.1f}µs "
              f"{t_cpp * 1e6:13.1f}µs {t_py / t_cpp:6.2f}")

    print()
    a = votes(2000, fields=1)
    centers = torch.from_numpy(a[0] - a[1][0])
    ms = ffb6d.MeanShiftTorch(bandwidth=0.05)
    t_compat = best_time(lambda: ms.fit(centers), min_time=1.0)
    t_torch = best_time(lambda: meanshift_torch(centers), min_time=1.0)
    print(f"MeanShift blurring M=2000, 1 field: compat {t_compat * 1e3:.1f} ms, torch (cdist, "
          f"{torch.get_num_threads()} threads) {t_torch * 1e3:.1f} ms, speed-up {t_torch / t_compat:.1f}x")
    p, v, c = votes(2000)
    dec = dftr.vector2Kps()
    t_compat = best_time(lambda: dec.linear_decode_point(p, v, c[:, :, None], K=80))
    t_numpy = best_time(lambda: wvwv_numpy(p, v, c, 80))
    print(f"WVWV top-80 M=2000, 9 fields: compat {t_compat * 1e6:.1f} µs, numpy {t_numpy * 1e6:.1f} µs, "
          f"speed-up {t_numpy / t_compat:.1f}x")
    print("uptime:", subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip())


if __name__ == "__main__":
    main()
