#!/usr/bin/env bash
# Builds the libFuzzer targets (clang, Release + ASan + UBSan, in build-fuzz/) and runs each for
# RUNS executions on its seed corpus (fuzz/corpus/<target>/, read-only: new inputs go to
# build-fuzz/corpus/<target>/), one target at a time, at low CPU priority (FUZZ_NICE).
# Usage: scripts/fuzz.sh [RUNS] [TARGET...]     (RUNS defaults to 1000000; all targets by default)
# Environment: FUZZ_NICE (CPU niceness of the builds and runs, default 19), FUZZ_MAX_SECONDS (stop a
# target after this many seconds even before RUNS executions; default 0 = no limit), FUZZ_TIMEOUT
# (seconds one input may take, wall clock, default 10).
# Prints one line per target: executions, crashes (a crash stops that target; the input is in
# build-fuzz/crashes/<target>/), wall time. Exit status 1 when any target crashed.
set -uo pipefail
cd "$(dirname "$0")/.."
runs=${1:-1000000}
shift || true
build_dir=build-fuzz
nice_level=${FUZZ_NICE:-19}
max_seconds=${FUZZ_MAX_SECONDS:-0}
# libFuzzer's -timeout is wall-clock: on a loaded machine a niced fuzzer can be starved past it.
unit_timeout=${FUZZ_TIMEOUT:-10}
if [ ! -f "$build_dir/CMakeCache.txt" ]; then
  cmake -S . -B "$build_dir" -G Ninja -DCMAKE_BUILD_TYPE=Release -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ \
    -DPOSEVOTE_FUZZ=ON -DPOSEVOTE_BUILD_TESTS=OFF -DPOSEVOTE_BUILD_BENCHMARKS=OFF -DPOSEVOTE_WITH_TORCH=OFF || exit 2
fi
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
  targets=(yaml config bop_camera bop_scene_camera bop_scene_gt bop_scene_gt_info bop_models_info bop_targets
           ply results keypoints_json keypoints_text plugin_search_path torch_file npz)
fi
# Only the targets asked for (config and plugin_search_path also build the plugins).
nice -n "$nice_level" cmake --build "$build_dir" --parallel "$(nproc)" --target "${targets[@]/#/fuzz_}" || exit 2
# The plugins the config target loads are the fuzz build's own (build-fuzz/lib/posevote/plugins).
export POSEVOTE_PLUGIN_PATH=
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=1}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
status=0
printf '%-20s %12s %8s %8s\n' target executions crashes seconds
for target in "${targets[@]}"; do
  corpus=$build_dir/corpus/$target
  crashes=$build_dir/crashes/$target
  mkdir -p "$corpus" "$crashes"
  log=$build_dir/fuzz_$target.log
  start=$(date +%s)
  # torch.save files: the seeds are up to 28 KB (a training checkpoint), so longer inputs.
  max_len=4096
  if [ "$target" = torch_file ]; then max_len=65536; fi
  nice -n "$nice_level" "$build_dir/bin/fuzz_$target" -runs="$runs" -max_total_time="$max_seconds" -max_len="$max_len" \
    -timeout="$unit_timeout" -rss_limit_mb=4096 \
    -artifact_prefix="$crashes/" -print_final_stats=1 "$corpus" "fuzz/corpus/$target" >"$log" 2>&1
  rc=$?
  seconds=$(( $(date +%s) - start ))
  executions=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
  found=$(find "$crashes" -type f | wc -l)
  printf '%-20s %12s %8s %8s\n' "$target" "${executions:-?}" "$found" "$seconds"
  if [ $rc -ne 0 ] || [ "$found" -ne 0 ]; then status=1; fi
done
exit $status
