#!/usr/bin/env bash
# The README's main-job command: installs what is missing, builds, generates the embedded
# default scene (synthetic smoky room, RealX3D layout: 24 smoky train views + 4 clean test
# views, 640x480) and runs the whole method on it with `smokegs pipeline`, with the
# vanilla 3DGS baseline (trained on the smoky frames) and the oracle (trained on the clean
# frames), then prints the table. Re-running resumes / skips finished stages.
# Environment: WORKSPACE (default build/demo), DEMO_PRESET (default), DEMO_ITERS (source
# and baselines; default 1500, fewer than the method's 5,000 so the demo stays within
# 20 minutes on 2 cores), DEMO_DONOR_ITERS (default 300, the recipe's 1,000 cut down),
# DEMO_GAMMA (default: none, i.e. the pipeline's defaults: the dark channel prior in
# radiance, --Dehaze.linearize 2.2 --Dehaze.gamma 1, with the haze-line airlight,
# --Dehaze.airlight_scope auto; the paper's recipe is `--Dehaze.linearize 1
# --Dehaze.gamma 0.5 --Dehaze.airlight_scope frame`, see README "The two commands").
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$ROOT/scripts/install_deps.sh"
"$ROOT/scripts/build.sh"
BIN="${BUILD_DIR:-$ROOT/build}/smokegs"
WS="${WORKSPACE:-$ROOT/build/demo}"
PRESET="${DEMO_PRESET:-default}"
ITERS="${DEMO_ITERS:-1500}"
DONOR_ITERS="${DEMO_DONOR_ITERS:-300}"
GAMMA_ARGS=()
[ -n "${DEMO_GAMMA:-}" ] && GAMMA_ARGS=(--Dehaze.gamma "$DEMO_GAMMA")
mkdir -p "$WS"
SCENE="$WS/scene/SmokeRoom"
# A scene from an older version (before the realistic look) is regenerated: the pipeline's
# defaults are measured on the realistic one (its stages see new inputs and rerun).
if [ ! -d "$SCENE" ] || ! grep -q '"look": "realistic"' "$SCENE/scene.json" 2>/dev/null; then
  echo "== synthesize_scene --preset $PRESET -> $SCENE"
  "$BIN" synthesize_scene --output_path "$WS/scene" --preset "$PRESET" --seed 0
fi
"$BIN" model_info --input_path "$SCENE/sparse/0"
echo "== pipeline ($ITERS source/baseline iterations, $DONOR_ITERS per donor; the method uses 5000 / 1000)"
"$BIN" pipeline --scene_path "$SCENE" --workspace_path "$WS/pipeline" \
  --Pipeline.baselines vanilla --Pipeline.iterations "$ITERS" --Pipeline.donor_iterations "$DONOR_ITERS" \
  "${GAMMA_ARGS[@]}" --Pipeline.quiet "${DEMO_QUIET:-0}"
echo "demo finished: restored views in $WS/pipeline/final, report $WS/pipeline/report/report.html"
