#!/usr/bin/python3
"""The thread-policy table of docs/benchmarks.md ("Thread policy"), in one run.

Runs build/bin/network_benchmark's forwards once per candidate policy, each in its own process
(libgomp reads OMP_WAIT_POLICY only when it is loaded, so a policy is an environment set before
the program starts), on the machine as it is ("quiet") and beside a CPU-bound process that this
script starts itself ("loaded"). A policy is

  torch   POSEVOTE_TORCH_THREADS: torch's intra-op threads (nn::ConfigureTorchRuntime)
  blas    POSEVOTE_THREADS: OpenBLAS threads
  wait    OMP_WAIT_POLICY: passive, active, or unset (libgomp's default: spin, then sleep)
  timeout OPENBLAS_THREAD_TIMEOUT: 4-30 (idle OpenBLAS workers spin 2^N cycles), or unset
          (OpenBLAS's default, 28); "unset" for either runs the benchmark with
          POSEVOTE_KEEP_LIBRARY_DEFAULTS=1, so that posevote's executables do not add their defaults

Every forward is timed --repetitions times (after the benchmark's own warm-up forward) in each of
--rounds sweeps over the policies (the sweeps interleave the policies, so a load that drifts
during the run falls on all of them alike); the table holds the best and the median wall time per
forward in ms over all rounds. --policies names the candidates explicitly instead of the product
of --torch, --blas and --wait. The raw results, the load average
before and after, and `posevote doctor`'s report go to --out (JSON).

  /usr/bin/python3 scripts/thread_policy.py --out benchmarks/results/thread_policy.json
  /usr/bin/python3 scripts/thread_policy.py --forwards tiny,ffb6d_tiny,ffb6d_full --repetitions 3
  /usr/bin/python3 scripts/thread_policy.py --policies 1/2/unset/unset,2/2/passive/20 --rounds 3

Exit status: 0 done, 1 a benchmark run failed, 2 bad arguments.
"""
import argparse
import datetime
import itertools
import json
import os
import statistics
import subprocess
import sys
import tempfile

DEFAULT = {"torch": "all", "blas": "all", "wait": "passive", "timeout": "20"}  # util::DefaultThreadPolicy (util/thread_policy.h)
# The default before issue 23's change (torch on one thread, the libraries' own idle waits).
BEFORE = {"torch": "1", "blas": "all", "wait": "unset", "timeout": "unset"}


def valid_timeout(v):
    return v == "unset" or (v.isdigit() and 4 <= int(v) <= 30)


def parse_args():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--benchmark", default="build/bin/network_benchmark")
    p.add_argument("--posevote", default="build/bin/posevote", help="for the doctor report")
    p.add_argument("--forwards", default="tiny,ffb6d_tiny,pvn3d_tiny",
                   help="BM_Forward captures (network_benchmark --benchmark_list_tests), comma-separated")
    p.add_argument("--torch", default="1,2", help="torch intra-op thread counts")
    p.add_argument("--blas", default="1,2", help="OpenBLAS thread counts")
    p.add_argument("--wait", default="unset,passive,active", help="OMP_WAIT_POLICY values (unset = not set)")
    p.add_argument("--timeout", default="unset,20", help="OPENBLAS_THREAD_TIMEOUT values (unset = not set)")
    p.add_argument("--loads", default="quiet,loaded", help="quiet, loaded (one competing CPU-bound process) or both")
    p.add_argument("--policies", default="",
                   help="explicit candidates TORCH/BLAS/WAIT[/TIMEOUT], comma-separated (e.g. 2/2/passive/20,1/2/unset); "
                        "replaces the product of --torch, --blas, --wait and --timeout")
    p.add_argument("--repetitions", type=int, default=3)
    p.add_argument("--rounds", type=int, default=1, help="sweeps over all policies, interleaved")
    p.add_argument("--out", default="", help="JSON file for the raw results")
    a = p.parse_args()
    for name in ("forwards", "torch", "blas", "wait", "timeout", "loads", "policies"):
        setattr(a, name, [v for v in getattr(a, name).split(",") if v])
    bad = [v for v in a.loads if v not in ("quiet", "loaded")]
    if a.policies:
        parsed = []
        for v in a.policies:
            parts = v.split("/")
            if len(parts) == 3:
                parts.append("unset")
            if len(parts) != 4 or not all(x.isdigit() and int(x) > 0 for x in parts[:2]) or \
                    parts[2] not in ("unset", "passive", "active") or not valid_timeout(parts[3]):
                bad.append(v)
            else:
                parsed.append({"torch": parts[0], "blas": parts[1], "wait": parts[2], "timeout": parts[3]})
        a.policies = parsed
    else:
        bad += [v for v in a.wait if v not in ("unset", "passive", "active")]
        bad += [v for v in a.timeout if not valid_timeout(v)]
        a.policies = [{"torch": t, "blas": b, "wait": w, "timeout": o}
                      for t, b, w, o in itertools.product(a.torch, a.blas, a.wait, a.timeout)]
    if bad or a.repetitions < 1 or a.rounds < 1 or not os.access(a.benchmark, os.X_OK):
        p.error("bad --loads/--wait/--policies value %s (a policy is TORCH/BLAS/WAIT, e.g. 2/1/active), "
                "--repetitions or --rounds < 1, or %s is not an executable (build it: "
                "ninja -C build network_benchmark)" % (bad, a.benchmark))
    return a


def run_policy(args, policy):
    env = dict(os.environ)
    for name in ("OMP_WAIT_POLICY", "OPENBLAS_THREAD_TIMEOUT", "POSEVOTE_LOAD_TIME_DEFAULTS",
                 "POSEVOTE_KEEP_LIBRARY_DEFAULTS"):
        env.pop(name, None)
    env["POSEVOTE_TORCH_THREADS"] = policy["torch"]
    env["POSEVOTE_THREADS"] = policy["blas"]
    if policy["wait"] != "unset":
        env["OMP_WAIT_POLICY"] = policy["wait"].upper()
    if policy["timeout"] != "unset":
        env["OPENBLAS_THREAD_TIMEOUT"] = policy["timeout"]
    if "unset" in (policy["wait"], policy["timeout"]):
        env["POSEVOTE_KEEP_LIBRARY_DEFAULTS"] = "1"
    flt = "^BM_Forward/(%s)/" % "|".join(args.forwards)
    with tempfile.NamedTemporaryFile(suffix=".json") as out:
        cmd = [args.benchmark, "--benchmark_filter=" + flt, "--benchmark_repetitions=%d" % args.repetitions,
               "--benchmark_out=" + out.name, "--benchmark_out_format=json"]
        r = subprocess.run(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        if r.returncode != 0:
            sys.exit("thread_policy: %s failed (status %d) for %s:\n%s" % (" ".join(cmd), r.returncode, policy, r.stderr))
        data = json.load(open(out.name))
    times = {}
    for b in data["benchmarks"]:
        if b.get("run_type") != "iteration":
            continue
        name = b["run_name"].split("/")[1]  # BM_Forward/<capture>/min_time:2.000
        times.setdefault(name, []).append(b["real_time"])  # ms (the benchmarks' unit)
    return times


def summary(runs):
    return {"best_ms": min(runs), "median_ms": statistics.median(runs), "runs_ms": runs}


def main():
    args = parse_args()
    policies = args.policies
    cores = str(os.cpu_count())
    today = dict(DEFAULT, torch=cores, blas=cores)
    before = dict(BEFORE, blas=cores)
    for p in (before, today):
        if p not in policies:
            policies.insert(0, p)
    doctor = subprocess.run([args.posevote, "doctor"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True).stdout \
        if os.access(args.posevote, os.X_OK) else ""
    report = {"date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
              "loadavg_before": os.getloadavg(), "doctor": doctor, "repetitions": args.repetitions,
              "rounds": args.rounds, "niceness": os.nice(0), "results": []}
    for load in args.loads:
        competitor = None
        if load == "loaded":  # one core kept busy for the whole pass
            competitor = subprocess.Popen([sys.executable, "-c", "while True: pass"])
        try:
            runs = [{} for _ in policies]
            for round_index in range(args.rounds):
                for i, policy in enumerate(policies):
                    print("%s round %d/%d torch %s blas %s wait %s timeout %s ..." % (
                          load, round_index + 1, args.rounds, policy["torch"], policy["blas"], policy["wait"],
                          policy["timeout"]), file=sys.stderr, flush=True)
                    times = run_policy(args, policy)
                    for name, t in times.items():
                        runs[i].setdefault(name, []).extend(t)
                    print("  " + ", ".join("%s %s ms" % (name, "/".join("%.1f" % v for v in t))
                                           for name, t in sorted(times.items())), file=sys.stderr, flush=True)
            for policy, times in zip(policies, runs):
                report["results"].append({"load": load, "policy": policy,
                                          "forwards": {name: summary(t) for name, t in times.items()}})
        finally:
            if competitor is not None:
                competitor.kill()
                competitor.wait()
    report["loadavg_after"] = os.getloadavg()

    # The table: one row per policy, best / median ms per forward and load.
    cols = [(load, f) for load in args.loads for f in args.forwards]
    print("| torch | blas | wait | timeout | " + " | ".join("%s %s" % (f, load) for load, f in cols) + " |")
    print("|---|---|---|---|" + "---|" * len(cols))
    for policy in policies:
        cells = []
        for load, f in cols:
            row = next(r for r in report["results"] if r["load"] == load and r["policy"] == policy)
            t = row["forwards"].get(f)
            cells.append("%.1f / %.1f" % (t["best_ms"], t["median_ms"]) if t else "-")
        mark = " (default)" if policy == today else (" (before)" if policy == before else "")
        print("| %s | %s | %s | %s%s | %s |" % (policy["torch"], policy["blas"], policy["wait"], policy["timeout"], mark,
                                              " | ".join(cells)))
    print("(best / median of %d forwards (%d rounds of %d), ms; load average %.2f before, %.2f after; niceness %d)" %
          (args.repetitions * args.rounds, args.rounds, args.repetitions, report["loadavg_before"][0],
           report["loadavg_after"][0], report["niceness"]))
    if args.out:
        tmp = args.out + ".tmp"
        with open(tmp, "w") as f:
            json.dump(report, f, indent=1)
        os.replace(tmp, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
