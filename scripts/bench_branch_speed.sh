#!/usr/bin/env bash
# Seconds per training step of the medium branch (issue 17) against the plain trainer and
# a per-view smoke donor on the same scene and the same number of steps, at full size
# (--Train.resolution_schedule full, no densification: every step renders the same number
# of Gaussians in each run), in alternating order, median of REPEATS runs each:
#   RESULT medium_over_source=<ratio> medium_over_ensemble_spatial=<ratio>
#          medium_per_gaussian_over_source=<ratio>   (--Medium.per_gaussian 1)
#
#   scripts/bench_branch_speed.sh [PRESET] [STEPS]   (default: realx3d 1800x1200, 150 steps)
# Environment: BENCH_ROOT (default build/bench_branch_speed), REPEATS (default 3), SCENE (an
# existing synthetic scene folder instead of synthesizing PRESET),
# SMOKEGS_BIN (this binary instead of building build/smokegs).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
PRESET="${1:-realx3d}"
STEPS="${2:-150}"
if [ -n "${SMOKEGS_BIN:-}" ]; then
  BIN="$SMOKEGS_BIN"
else
  "$ROOT/scripts/build.sh" >/dev/null
  BIN="${BUILD_DIR:-$ROOT/build}/smokegs"
fi
OUT="${BENCH_ROOT:-$ROOT/build/bench_branch_speed}"
scene="${SCENE:-$OUT/scenes/speed_$PRESET}"
if [ ! -f "$scene/scene.json" ]; then
  "$BIN" synthesize_scene --output_path "$OUT/scenes" --preset "$PRESET" --Synth.scene_name "speed_$PRESET" >/dev/null
fi
[ -f "$OUT/dehaze_$PRESET/airlight.json" ] ||
  "$BIN" dehaze --image_path "$scene" --output_path "$OUT/dehaze_$PRESET" >/dev/null 2>&1
common=(--scene_path "$scene" --Train.iterations "$STEPS" --Train.checkpoint_every 0 --Train.eval_every 0
  --Train.resolution_schedule full --Train.densify 0 --Train.log_every "$STEPS")
declare -A times
for ((r = 0; r < ${REPEATS:-3}; ++r)); do
  for branch in source ensemble_spatial medium medium_per_gaussian; do
    model="$OUT/run_$branch"
    rm -rf "$model"
    if [ "$branch" = source ]; then
      extra=(--Train.target_path "$OUT/dehaze_$PRESET")
    elif [ "$branch" = medium_per_gaussian ]; then
      extra=(--Train.branch medium --Medium.per_gaussian 1 --Train.pseudo_clean_path "$OUT/dehaze_$PRESET"
        --Smoke.warmup 0)
    else
      extra=(--Train.branch "$branch" --Train.pseudo_clean_path "$OUT/dehaze_$PRESET" --Smoke.warmup 0)
    fi
    "$BIN" train --output_path "$model" "${common[@]}" "${extra[@]}" >/dev/null 2>&1
    s=$(python3 -c "import json,sys; l=[json.loads(x) for x in open(sys.argv[1])]; print(l[-1]['elapsed_s'] / l[-1]['step'])" \
      "$model/train_log.jsonl")
    times[$branch]="${times[$branch]:-} $s"
    echo "run $r $branch: $s s/step"
  done
done
python3 - "${times[source]}" "${times[ensemble_spatial]}" "${times[medium]}" "${times[medium_per_gaussian]}" <<'EOF'
import statistics, sys
source, spatial, medium, per_gaussian = (statistics.median(float(x) for x in a.split()) for a in sys.argv[1:])
print(f"median s/step: source {source:.4f}, ensemble_spatial {spatial:.4f}, medium {medium:.4f}, "
      f"medium --Medium.per_gaussian 1 {per_gaussian:.4f}")
print(f"RESULT medium_over_source={medium / source:.3f} medium_over_ensemble_spatial={medium / spatial:.3f} "
      f"medium_per_gaussian_over_source={per_gaussian / source:.3f}")
EOF
