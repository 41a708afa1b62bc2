#!/usr/bin/env bash
# Builds and runs the dehaze benchmark (tests/bench/dehaze_bench.cc) and prints the time
# per 1800x1200 frame with the method's defaults on one core, against the 150 ms target,
# and our guided filter against cv::ximgproc::guidedFilter (both single-threaded).
#
#   scripts/bench_dehaze.sh [build_dir]      (default: build-bench next to the sources)
set -euo pipefail

src="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${1:-$src/build-bench}"
jobs="${JOBS:-2}"

cmake -S "$src" -B "$build" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$build" --target smokegs_dehaze_bench -j"$jobs" >/dev/null

json="$(mktemp)"
trap 'rm -f "$json"' EXIT
# One core: pin the process (the pipeline itself is single-threaded per image).
runner=()
if command -v taskset >/dev/null; then runner=(taskset -c 0); fi
"${runner[@]}" "$build/tests/smokegs_dehaze_bench" --benchmark_repetitions=5 \
  --benchmark_report_aggregates_only=true --benchmark_format=json >"$json"

python3 - "$json" <<'EOF'
import json, sys
doc = json.load(open(sys.argv[1]))
med, cpu = {}, {}
for b in doc["benchmarks"]:
    if b.get("aggregate_name") == "median":
        name = b["run_name"].split("/")[0]
        scale = {"ms": 1.0, "us": 1e-3, "ns": 1e-6, "s": 1e3}[b["time_unit"]]
        med[name] = b["real_time"] * scale
        cpu[name] = b["cpu_time"] * scale
ctx = doc["context"]
load = ctx.get("load_avg", [])
print(f"host: {ctx.get('num_cpus')} CPUs @ {ctx.get('mhz_per_cpu')} MHz, pinned to one core, "
      f"load average {load}")
print("  (wall time is the figure; CPU time shown too: on a busy machine they differ)")
for name, ms in med.items():
    print(f"  {name:<32s} {ms:8.2f} ms wall, {cpu[name]:8.2f} ms CPU (median of 5)")
total = med["BM_DehazeDefaults1800x1200"]
reused = med["BM_DehazeIntoReused1800x1200"]
for label, ms in (("fresh buffers (Dehaze)", total), ("reused buffers (DehazeInto, the CLI)", reused)):
    print(f"dehaze, 1800x1200, defaults, one core, {label}: {ms:.1f} ms per frame wall "
          f"(target <= 150 ms: {'met' if ms <= 150 else 'NOT met'}; 150/ms = {150 / ms:.2f})")
own, cv = med["BM_GuidedFilterOwn_r61"], med["BM_GuidedFilterXimgproc_r61"]
print(f"guided filter r=61: own {own:.1f} ms, ximgproc {cv:.1f} ms -> ximgproc/own = {cv / own:.2f}x")
EOF
