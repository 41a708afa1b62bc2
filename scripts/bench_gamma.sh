#!/usr/bin/env bash
# The gamma question by data: PSNR of the dark-channel-prior pseudo-clean frames against
# the clean frames, for each --Dehaze.gamma, on scenes nobody tuned to: N `bench` seeds,
# the realistic and the classic default scenes, and (when ../shared/ has it) the 30 real
# SOTS-indoor photographs with synthetic haze. The source model's test PSNR follows its
# pseudo-clean frames' within ~0.3 dB, so this ranks gammas in seconds per scene instead
# of a pipeline run each. Prints one row per scene, the mean per gamma and
#   RESULT best_fixed_gamma=<g> mean_psnr=<dB> paper_gamma_psnr=<dB at 0.5> oracle_gamma_psnr=<mean of each scene's best>
#
#   scripts/bench_gamma.sh [N]     (default 4 bench seeds)
# Environment: GAMMA_ROOT (default build/bench_gamma; scenes are reused), GAMMAS
# (default "0.5 0.6 0.7 0.8 0.9 1 radiance lines": a number is the paper's DCP on the
# encoded values at that gamma, `radiance` the DCP on decoded values with gamma 1, both with
# an airlight per frame; `lines` the defaults: radiance with the haze-line airlight where the
# scene has a COLMAP model),
# SMOKEGS_BIN (a given binary instead of building).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
N="${1:-4}"
if [ -n "${SMOKEGS_BIN:-}" ]; then
  BIN="$SMOKEGS_BIN"
else
  "$ROOT/scripts/build.sh" >/dev/null
  BIN="${BUILD_DIR:-$ROOT/build}/smokegs"
fi
OUT="${GAMMA_ROOT:-$ROOT/build/bench_gamma}"
GAMMAS="${GAMMAS:-0.5 0.6 0.7 0.8 0.9 1 radiance lines}"
mkdir -p "$OUT/scenes"

synthesize() {  # name, synthesize_scene options...
  local name=$1; shift
  if [ ! -f "$OUT/scenes/$name/scene.json" ]; then
    "$BIN" synthesize_scene --output_path "$OUT/scenes" --Synth.scene_name "$name" "$@" >/dev/null
  fi
}
datasets=()  # "name hazy_dir clean_dir"
for ((seed = 0; seed < N; ++seed)); do
  synthesize "bench_s$seed" --preset bench --seed "$seed"
  datasets+=("bench_s$seed $OUT/scenes/bench_s$seed/train $OUT/scenes/bench_s$seed/val")
done
synthesize realistic --preset default --seed 0
synthesize classic --preset default --seed 0 --Synth.look classic
datasets+=("realistic $OUT/scenes/realistic/train $OUT/scenes/realistic/val")
datasets+=("classic $OUT/scenes/classic/train $OUT/scenes/classic/val")
SOTS="$ROOT/../shared/datasets/sots_indoor"
if [ -d "$SOTS/hazy" ]; then
  datasets+=("sots_indoor $SOTS/hazy $SOTS/gt")
else
  echo "(../shared/datasets/sots_indoor absent: the real-photograph set is left out)"
fi

rows="$OUT/rows.tsv"
: >"$rows"
for entry in "${datasets[@]}"; do
  read -r name hazy clean <<<"$entry"
  for g in $GAMMAS; do
    d="$OUT/dcp/$name/g$g"
    if [ ! -f "$d.eval/eval_test.json" ]; then
      rm -rf "$d" "$d.eval"
      mkdir -p "$(dirname "$d")"
      # A number: the method's DCP on the encoded values at that gamma; "radiance": on decoded
      # values (both with the method's airlight per frame); "lines": the defaults.
      case "$g" in
        radiance) dcp=(--Dehaze.linearize 2.2 --Dehaze.gamma 1 --Dehaze.airlight_scope frame) ;;
        lines) dcp=() ;;
        *) dcp=(--Dehaze.linearize 1 --Dehaze.gamma "$g" --Dehaze.airlight_scope frame) ;;
      esac
      if ! "$BIN" dehaze --image_path "$hazy" --output_path "$d" "${dcp[@]}" >"$d.log" 2>&1 ||
         ! "$BIN" evaluate --pred_path "$d" --ref_path "$clean" --output_path "$d.eval" >>"$d.log" 2>&1; then
        echo "bench_gamma: $name at gamma $g failed:" >&2
        tail -5 "$d.log" >&2
        exit 1
      fi
    fi
    printf '%s\t%s\t%s\n' "$name" "$g" "$d.eval/eval_test.json" >>"$rows"
  done
done

python3 - "$rows" "$GAMMAS" <<'EOF'
import json, sys
rows, gammas = sys.argv[1], sys.argv[2].split()
psnr = {}
for line in open(rows):
    name, g, path = line.rstrip("\n").split("\t")
    psnr.setdefault(name, {})[g] = json.load(open(path))["PSNR"]
print("| scene | " + " | ".join(g if g in ("radiance", "lines") else f"γ {g}" for g in gammas) + " | best |")
print("|---|" + "---:|" * (len(gammas) + 1))
for name, p in psnr.items():
    best = max(gammas, key=lambda g: p[g])
    print(f"| {name} | " + " | ".join(f"{p[g]:.2f}" for g in gammas) + f" | {best} |")
mean = {g: sum(p[g] for p in psnr.values()) / len(psnr) for g in gammas}
print("| **mean** | " + " | ".join(f"{mean[g]:.2f}" for g in gammas) + " | |")
best = max(gammas, key=lambda g: mean[g])
oracle = sum(max(p.values()) for p in psnr.values()) / len(psnr)
paper = mean.get("0.5", float("nan"))
print(f"RESULT best_fixed_gamma={best} mean_psnr={mean[best]:.2f} paper_gamma_psnr={paper:.2f} "
      f"oracle_gamma_psnr={oracle:.2f} scenes={len(psnr)}")
EOF
