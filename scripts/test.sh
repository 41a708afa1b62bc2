#!/usr/bin/env bash
# The README's test command: installs what is missing (Debian packages only),
# configures, builds and runs the whole suite with ctest.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$ROOT/scripts/install_deps.sh"
"$ROOT/scripts/format.sh" --check  # .clang-format; fast, so first
"$ROOT/scripts/build.sh"
cd "${BUILD_DIR:-$ROOT/build}"
ctest --output-on-failure -j "${JOBS:-$(nproc)}" "$@"
# Short fuzzing smoke pass over every reader (libFuzzer, ASan + UBSan); 0 skips it.
FUZZ_SECONDS="${SMOKEGS_FUZZ_SECONDS:-20}"
if [ "$FUZZ_SECONDS" != "0" ]; then
  "$ROOT/scripts/fuzz.sh" "$FUZZ_SECONDS"
fi
