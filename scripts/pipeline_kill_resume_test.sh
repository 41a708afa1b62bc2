#!/usr/bin/env bash
# Crash-safety of `smokegs pipeline`: SIGKILL it while a trainer is running (the child
# dies with it), re-run the same command until it finishes, and require the restored
# views and the evaluation to be byte-identical to an uninterrupted run's.
# Usage: scripts/pipeline_kill_resume_test.sh SMOKEGS_BINARY [KILLS=3] [WORKDIR]
set -euo pipefail
BIN="$1"
KILLS="${2:-3}"
WORK="${3:-$(mktemp -d)}"
mkdir -p "$WORK"
SCENE="$WORK/scene/SmokeRoom"
[ -d "$SCENE" ] || "$BIN" synthesize_scene --output_path "$WORK/scene" --preset tiny --seed 5 >/dev/null 2>&1
ARGS=(--scene_path "$SCENE" --Pipeline.iterations 300 --Pipeline.donor_iterations 150 --Pipeline.deveil_iterations 150
      --Pipeline.donors ensemble_spatial,depth_prior --Pipeline.baselines vanilla
      --Pipeline.checkpoint_every 20 --Pipeline.quiet 1 --Train.eval_every 0)
rm -rf "$WORK/reference" "$WORK/killed"
"$BIN" pipeline --workspace_path "$WORK/reference" "${ARGS[@]}" >/dev/null 2>&1
kills=0
# Kill points: inside the source trainer, inside a donor, inside a baseline.
for target in source/model donors/depth_prior/model baselines/vanilla/model; do
  [ "$kills" -ge "$KILLS" ] && break
  "$BIN" pipeline --workspace_path "$WORK/killed" "${ARGS[@]}" >/dev/null 2>&1 &
  pid=$!
  for _ in $(seq 1 600); do  # up to 60 s for the trainer's first checkpoint
    [ -f "$WORK/killed/$target/checkpoint.bin" ] && break
    kill -0 "$pid" 2>/dev/null || break
    sleep 0.1
  done
  if kill -9 "$pid" 2>/dev/null; then kills=$((kills + 1)); fi
  wait "$pid" 2>/dev/null || true
  sleep 0.2  # the trainer child gets SIGKILL from PR_SET_PDEATHSIG
done
"$BIN" pipeline --workspace_path "$WORK/killed" "${ARGS[@]}" >/dev/null 2>&1
status=0
for f in "$WORK"/reference/final/*.JPG "$WORK"/reference/eval/summary.json \
         "$WORK"/reference/source/model/point_cloud.ply "$WORK"/reference/baselines/vanilla/model/point_cloud.ply; do
  rel="${f#"$WORK"/reference/}"
  cmp -s "$f" "$WORK/killed/$rel" || { echo "pipeline_kill_resume_test: $rel differs"; status=1; }
done
[ "$status" = 0 ] && echo "pipeline_kill_resume_test: $kills SIGKILLs mid-training, resumed pipeline byte-identical to the uninterrupted run"
exit "$status"
