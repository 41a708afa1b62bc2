#!/usr/bin/env bash
# The README's main-job command: installs what is missing, builds, generates the embedded
# default scene (synthetic smoky room, RealX3D layout) and runs the stages that exist,
# chained here until `smokegs pipeline` lands:
#   dehaze (pseudo-clean) -> train the source model on them -> render the test views ->
#   evaluate; plus the vanilla 3DGS baseline (trained on the smoky frames) and the oracle
#   (trained on the clean frames) for comparison. Prints the table at the end.
# Environment: WORKSPACE (default build/demo), DEMO_PRESET (default), DEMO_ITERS (1000:
# fewer than the method's 5,000 so the demo stays within ~20 minutes on 2 cores).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$ROOT/scripts/install_deps.sh"
"$ROOT/scripts/build.sh"
BIN="${BUILD_DIR:-$ROOT/build}/smokegs"
WS="${WORKSPACE:-$ROOT/build/demo}"
PRESET="${DEMO_PRESET:-default}"
ITERS="${DEMO_ITERS:-1000}"
mkdir -p "$WS"
SCENE="$WS/scene/SmokeRoom"
if [ ! -d "$SCENE" ]; then
  echo "== synthesize_scene --preset $PRESET -> $SCENE"
  "$BIN" synthesize_scene --output_path "$WS/scene" --preset "$PRESET" --seed 0
fi
"$BIN" model_info --input_path "$SCENE/sparse/0"

echo "== dehaze: pseudo-clean targets"
rm -rf "$WS/dehazed"
"$BIN" dehaze --image_path "$SCENE/train" --output_path "$WS/dehazed"

train_and_eval() {  # name, train args...
  local name="$1"; shift
  echo "== train $name ($ITERS iterations)"
  rm -rf "$WS/models/$name" "$WS/renders/$name" "$WS/eval/$name"
  "$BIN" train --output_path "$WS/models/$name" --Train.iterations "$ITERS" "$@"
  "$BIN" render --model_path "$WS/models/$name" --input_path "$SCENE" --output_path "$WS/renders/$name"
  "$BIN" evaluate --pred_path "$WS/renders/$name/rgb" --scene_path "$SCENE" \
    --output_path "$WS/eval/$name" --Eval.scene_name "$name" >/dev/null
}
train_and_eval ours_source --image_path "$WS/dehazed" --input_path "$SCENE/sparse/0"
train_and_eval vanilla_3dgs --scene_path "$SCENE"
train_and_eval oracle_clean --scene_path "$SCENE" --Train.clean_targets 1

echo
echo "== test-view results on $SCENE ($ITERS iterations each)"
printf "%-14s %8s %8s\n" model PSNR SSIM
for name in ours_source vanilla_3dgs oracle_clean; do
  json="$WS/eval/$name/results.json"
  psnr=$(grep -o '"PSNR": *[-0-9.e]*' "$json" | grep -o '[-0-9.e]*$')
  ssim=$(grep -o '"SSIM": *[-0-9.e]*' "$json" | grep -o '[-0-9.e]*$')
  printf "%-14s %8.2f %8.4f\n" "$name" "$psnr" "$ssim"
done
echo "demo finished: workspace $WS"
