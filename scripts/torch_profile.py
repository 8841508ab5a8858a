#!/usr/bin/python3
"""Sums a torch profiler trace of network_benchmark's forwards per operator and per stage.

network_benchmark writes the trace when POSEVOTE_TORCH_PROFILE is set (a path prefix):

  POSEVOTE_TORCH_PROFILE=/tmp/prof_ build/bin/network_benchmark --benchmark_filter='BM_Forward/ffb6d_full/'
  /usr/bin/python3 scripts/torch_profile.py /tmp/prof_ffb6d.json --top 25

Every event is a complete ("X") event on one thread; nn::Network::Forward puts each part of the
forward inside a range named "<stage>.<role>" (begin.rgb, ds3.point, up0.fusion, final_fusion,
head). An operator's self time is its duration less that of the operators directly inside it
(aten::conv2d → aten::convolution → … → aten::mkldnn_convolution: the time lands on the innermost
one that does the work). Printed: the total per stage range, the operators by self time over the
whole trace, and for each stage range its top operators. Times are summed over all the forwards
profiled and divided by --forwards (default: the number of "head" ranges, one per forward).

Exit status: 0 done, 1 the trace cannot be read, 2 bad arguments.
"""
import argparse
import collections
import json
import sys


def read_events(path):
    with open(path) as f:
        data = json.load(f)
    events = data.get("traceEvents", []) if isinstance(data, dict) else data
    return [e for e in events if e.get("ph") == "X" and "dur" in e]


def self_times(events):
    """(name, range, self_us, total_us) per event: range is the innermost enclosing stage range."""
    by_thread = collections.defaultdict(list)
    for e in events:
        by_thread[e.get("tid", 0)].append(e)
    out = []
    for evs in by_thread.values():
        evs.sort(key=lambda e: (float(e["ts"]), -float(e["dur"])))
        stack = []  # [event, end, child_us, range]
        def close(item):
            ev, _, child, rng = item
            dur = float(ev["dur"])
            out.append((ev["name"], rng, dur - child, dur))
        for e in evs:
            start, dur = float(e["ts"]), float(e["dur"])
            while stack and stack[-1][1] <= start:
                close(stack.pop())
            if stack:
                stack[-1][2] += dur
            rng = stack[-1][3] if stack else None
            if is_range(e["name"]):
                rng = e["name"]
            stack.append([e, start + dur, 0.0, rng])
        while stack:
            close(stack.pop())
    return out


def is_range(name):
    return name in ("final_fusion", "head") or "." in name and not name.startswith("aten::")


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("trace", help="the Chrome trace network_benchmark wrote")
    parser.add_argument("--top", type=int, default=20, help="operators listed overall (default 20)")
    parser.add_argument("--per-stage", type=int, default=5, help="operators listed per stage range (default 5)")
    parser.add_argument("--forwards", type=int, default=0, help="forwards in the trace (default: count of 'head')")
    args = parser.parse_args()
    try:
        events = read_events(args.trace)
    except (OSError, ValueError) as e:
        print(f"error: {args.trace}: {e}", file=sys.stderr)
        return 1
    rows = self_times(events)
    forwards = args.forwards or sum(1 for name, *_ in rows if name == "head") or 1
    ranges = collections.defaultdict(float)
    ops = collections.defaultdict(lambda: [0.0, 0])
    per_range = collections.defaultdict(lambda: collections.defaultdict(float))
    for name, rng, self_us, total_us in rows:
        if is_range(name):
            ranges[name] += total_us
            continue
        ops[name][0] += self_us
        ops[name][1] += 1
        per_range[rng or "-"][name] += self_us
    ms = lambda us: us / 1e3 / forwards
    whole = sum(v for k, v in ranges.items())
    print(f"{args.trace}: {forwards} forward(s), {len(rows)} events; ms per forward")
    print("\nstage ranges (total, inclusive):")
    for name, us in ranges.items():
        print(f"  {name:<16} {ms(us):10.1f}")
    print(f"  {'sum':<16} {ms(whole):10.1f}")
    print(f"\noperators by self time (top {args.top}):")
    for name, (us, count) in sorted(ops.items(), key=lambda kv: -kv[1][0])[: args.top]:
        print(f"  {ms(us):10.1f}  {count // forwards:6d} calls  {name}")
    print(f"\nper stage range, top {args.per_stage} operators by self time:")
    for rng in ranges:
        top = sorted(per_range[rng].items(), key=lambda kv: -kv[1])[: args.per_stage]
        print(f"  {rng}: " + ", ".join(f"{name} {ms(us):.1f}" for name, us in top))
    return 0


if __name__ == "__main__":
    sys.exit(main())
