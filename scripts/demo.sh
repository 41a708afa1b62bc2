#!/usr/bin/env bash
# The README's main-job command. Installs what is missing, builds, and runs the main job
# on the embedded default scene. Until the pipeline lands it runs the stages that exist.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$ROOT/scripts/install_deps.sh"
"$ROOT/scripts/build.sh"
BIN="${BUILD_DIR:-$ROOT/build}/smokegs"
WS="${WORKSPACE:-$ROOT/build/demo}"
mkdir -p "$WS"
echo "== smokegs commands"
"$BIN" help
if "$BIN" help | grep -q synthesize_scene; then
  echo "== synthesising the default scene into $WS/scene"
  "$BIN" synthesize_scene --output_path "$WS/scene" --preset default --seed 0
  SCENE_DIR="$(find "$WS/scene" -mindepth 1 -maxdepth 1 -type d | head -n1)"
  MODEL="$SCENE_DIR/sparse/0"
else
  echo "== no scene generator yet: using a COLMAP model from ../shared if present"
  MODEL="$ROOT/../shared/datasets/templeRing/sparse/0"
fi
if [ -d "$MODEL" ]; then
  echo "== model_info $MODEL"
  "$BIN" model_info --input_path "$MODEL"
  echo "== model_converter -> TXT in $WS/model_txt"
  "$BIN" model_converter --input_path "$MODEL" --output_path "$WS/model_txt" --output_type TXT
  head -n 4 "$WS/model_txt/cameras.txt"
fi
if [ -n "${SCENE_DIR:-}" ] && "$BIN" help | grep -q '^  dehaze'; then
  echo "== dehaze $SCENE_DIR/train -> $WS/dehazed"
  "$BIN" dehaze --image_path "$SCENE_DIR/train" --output_path "$WS/dehazed"
fi
echo "demo finished: outputs in $WS"
