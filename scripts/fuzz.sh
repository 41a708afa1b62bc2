#!/usr/bin/env bash
# Builds the libFuzzer targets of every reader of outside data (clang, ASan + UBSan) and
# runs each for SECONDS (default 20). Seeds: tests/fuzz/corpus/<target>/ plus the real
# models in ../shared/datasets when present. A crash (or an allocation over 256 MB from
# one input) stops the run with a non-zero exit; the input lands in build-fuzz/crashes/
# and must become a regression test (tests/fuzz/regressions/).
# Usage: scripts/fuzz.sh [SECONDS] [TARGET_FILTER]
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
SECS="${1:-20}"
FILTER="${2:-}"
BUILD="${FUZZ_BUILD_DIR:-$ROOT/build-fuzz}"
command -v clang++ >/dev/null || { echo "fuzz.sh: clang++ is needed (apt-get install clang)"; exit 2; }
cmake -S "$ROOT" -B "$BUILD" -DSMOKEGS_FUZZ=ON -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_C_COMPILER=clang >/dev/null
cmake --build "$BUILD" -j "$(nproc)" >/dev/null
SHARED="$ROOT/../shared/datasets"
seed() {  # seed <target> <file>...
  local dir="$BUILD/corpus/$1"; shift
  mkdir -p "$dir"
  for f in "$@"; do [ -f "$f" ] && cp -n "$f" "$dir/$(basename "$(dirname "$f")")_$(basename "$f")" || true; done
}
for t in "$ROOT"/tests/fuzz/corpus/*/; do
  name="$(basename "$t")"; mkdir -p "$BUILD/corpus/$name"; cp -n "$t"* "$BUILD/corpus/$name/" 2>/dev/null || true
done
# Real models as extra seeds (small ones only: libFuzzer caps input length anyway).
for m in "$SHARED"/workshop_colmap/sparse/0 "$SHARED"/fox_colmap/sparse/0; do
  seed cameras_binary_fuzz "$m/cameras.bin"
done
seed images_binary_fuzz "$SHARED/workshop_colmap/sparse/0/images.bin"
# checkpoint_fuzz writes fresh seeds (checkpoints of its own tiny runs) into its corpus at
# start-up, so the corpus follows the current checkpoint format.
export SMOKEGS_CHECKPOINT_FUZZ_SEEDS="$BUILD/corpus/checkpoint_fuzz"
mkdir -p "$BUILD/crashes"
status=0
printf "%-24s %10s %10s %8s %8s %8s %s\n" target execs execs/s cov ft corpus result
for exe in "$BUILD"/tests/fuzz/*_fuzz; do
  name="$(basename "$exe")"
  [ -n "$FILTER" ] && [[ "$name" != *"$FILTER"* ]] && continue
  log="$BUILD/$name.log"
  if "$exe" "$BUILD/corpus/$name" -max_total_time="$SECS" -max_len=65536 -rss_limit_mb=2048 \
       -malloc_limit_mb=256 -print_final_stats=1 -artifact_prefix="$BUILD/crashes/$name-" \
       >"$log" 2>&1; then
    result=ok
  else
    result="CRASH (see $log)"; status=1
  fi
  execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo 0)
  rate=$(grep -o 'stat::average_exec_per_sec: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo 0)
  cov=$(grep -o 'cov: [0-9]*' "$log" | tail -n1 | grep -o '[0-9]*' || echo 0)
  ft=$(grep -o 'ft: [0-9]*' "$log" | tail -n1 | grep -o '[0-9]*' || echo 0)
  corp=$(grep -o 'corp: [0-9]*' "$log" | tail -n1 | grep -o '[0-9]*' || echo 0)
  printf "%-24s %10s %10s %8s %8s %8s %s\n" "$name" "$execs" "$rate" "$cov" "$ft" "$corp" "$result"
done
exit $status
