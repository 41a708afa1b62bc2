#!/usr/bin/env bash
# Configures and builds SmokeGS (Release, -O3 -march=native) into build/.
# Usage: scripts/build.sh [extra cmake args...]   (BUILD_DIR, JOBS override defaults)
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BUILD_DIR="${BUILD_DIR:-$ROOT/build}"
JOBS="${JOBS:-$(nproc)}"
cmake -S "$ROOT" -B "$BUILD_DIR" -DCMAKE_BUILD_TYPE=Release "$@" >/dev/null
cmake --build "$BUILD_DIR" -j "$JOBS"
