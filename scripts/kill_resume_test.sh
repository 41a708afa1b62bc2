#!/usr/bin/env bash
# Crash-safety check of `smokegs train`: SIGKILL the run at random moments, resume with
# --resume 1 until it finishes, and require the final model to be byte-identical to an
# uninterrupted run with the same seed and thread count.
# Usage: scripts/kill_resume_test.sh SMOKEGS_BINARY [KILLS=20] [WORKDIR]
set -euo pipefail
BIN="$1"
KILLS="${2:-20}"
WORK="${3:-$(mktemp -d)}"
ITERS=400
mkdir -p "$WORK"
SCENE="$WORK/scene/SmokeRoom"
[ -d "$SCENE" ] || "$BIN" synthesize_scene --output_path "$WORK/scene" --preset tiny --seed 3 >/dev/null 2>&1
TRAIN_ARGS=(--scene_path "$SCENE" --Train.iterations "$ITERS" --Train.checkpoint_every 7
            --Train.densify_from 50 --Train.densify_every 50 --Train.opacity_reset_every 200
            --Train.eval_every 0 --Train.log_every 10
            --Train.coarse_min_side 16)  # the 96x64 frames go through the 1/4 and 1/2 stages
rm -rf "$WORK/reference" "$WORK/killed"
"$BIN" train --output_path "$WORK/reference" "${TRAIN_ARGS[@]}" >/dev/null 2>&1
# Duration of one uninterrupted run bounds the random kill delays.
start=$(date +%s%N)
"$BIN" train --output_path "$WORK/timing" "${TRAIN_ARGS[@]}" >/dev/null 2>&1
duration_ms=$(( ($(date +%s%N) - start) / 1000000 ))
rm -rf "$WORK/timing"
RANDOM=12345
kills=0
while [ "$kills" -lt "$KILLS" ]; do
  "$BIN" train --output_path "$WORK/killed" --resume 1 "${TRAIN_ARGS[@]}" >/dev/null 2>&1 &
  pid=$!
  delay_ms=$(( RANDOM % (duration_ms + 1) ))
  sleep "$(printf '0.%03d' $((delay_ms % 1000)))"; sleep $((delay_ms / 1000))
  if kill -9 "$pid" 2>/dev/null; then kills=$((kills + 1)); fi
  wait "$pid" 2>/dev/null || true
  # A run that finished before the kill leaves a complete model; start over from scratch
  # so every kill interrupts real work.
  if [ -f "$WORK/killed/point_cloud.ply" ] && [ "$kills" -lt "$KILLS" ]; then
    cmp -s "$WORK/killed/point_cloud.ply" "$WORK/reference/point_cloud.ply" || {
      echo "kill_resume_test: a resumed run finished with a different model"; exit 1; }
    rm -rf "$WORK/killed"
  fi
done
"$BIN" train --output_path "$WORK/killed" --resume 1 "${TRAIN_ARGS[@]}" >/dev/null 2>&1
if cmp -s "$WORK/killed/point_cloud.ply" "$WORK/reference/point_cloud.ply"; then
  echo "kill_resume_test: $kills SIGKILLs, every resumed model bit-identical to the uninterrupted run"
else
  echo "kill_resume_test: FAILED: final model differs after $kills kills"; exit 1
fi
