#!/usr/bin/env bash
# The 3D smoke medium (issue 17, --Train.branch medium) on scenes nobody tuned to: for each
# of N `bench` scenes (seeds 0..N-1; BENCH_DEFAULT=1 adds the realistic `default` preset),
#   A. the pipeline with the default donors + medium      -> final_with_medium, donor_medium
#   B. the same workspace with the default donors only    -> final (only pool/final/eval rerun)
#   C. (BENCH_SOURCE=1) --Pipeline.source medium, default donors + medium, in a second
#      workspace that reuses A's dehaze and vanilla stages -> final_medium_source, source_medium
# and the fitted medium against the generator's truth: the medium donor's transmission on
# the training cameras vs the scene's transmission/train maps (correlation), its airlight
# vs the true one. Prints the per-scene and mean (± std over scenes) table and
#   RESULT scenes=<N> medium_minus_best_donor=<dB> final_with_minus_without=<dB>
#          gain_db=<best final - vanilla> oracle_gap_closed=<...> transmission_corr=<mean>
#
#   scripts/bench_medium.sh [N]      (default 4)
# Environment: BENCH_ROOT (default build/bench_medium; finished stages are reused),
# BENCH_ITERS / BENCH_DONOR_ITERS (default: the method's 5000 / 1000), BENCH_ARGS (extra
# pipeline options for every run), SMOKEGS_BIN (this binary instead of building build/smokegs).
# color_oracle reads the clean references: a diagnostic, never a result.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
N="${1:-4}"
if [ -n "${SMOKEGS_BIN:-}" ]; then
  BIN="$SMOKEGS_BIN"
else
  "$ROOT/scripts/build.sh" >/dev/null
  BIN="${BUILD_DIR:-$ROOT/build}/smokegs"
fi
OUT="${BENCH_ROOT:-$ROOT/build/bench_medium}"
ITERS="${BENCH_ITERS:-5000}"
DONOR_ITERS="${BENCH_DONOR_ITERS:-1000}"
# The method's four per-view donors (the pipeline's default until 2026-12-24), on the DCP frames.
DEFAULT_DONORS="ensemble_spatial,depth_prior,dual_depth,depth_ensemble"
mkdir -p "$OUT/scenes" "$OUT/results"

scenes=()
if [ "${BENCH_DEFAULT:-0}" = 1 ]; then scenes+=("default:default:0"); fi
for ((seed = 0; seed < N; ++seed)); do scenes+=("bench_s$seed:bench:$seed"); done

run_pipeline() {  # workspace scene extra-args...
  local ws="$1" scene="$2"
  shift 2
  # shellcheck disable=SC2086
  "$BIN" pipeline --scene_path "$scene" --workspace_path "$ws" --Pipeline.baselines vanilla \
    --Pipeline.iterations "$ITERS" --Pipeline.donor_iterations "$DONOR_ITERS" --Pipeline.pseudo_clean dcp \
    --Pipeline.quiet 1 "$@" \
    ${BENCH_ARGS:-} >"$ws.log" 2>&1 || { echo "pipeline failed, see $ws.log" >&2; tail -5 "$ws.log" >&2; return 1; }
}

for entry in "${scenes[@]}"; do
  IFS=: read -r name preset seed <<<"$entry"
  scene="$OUT/scenes/$name"
  if [ ! -f "$scene/scene.json" ]; then
    echo "== synthesize_scene --preset $preset --seed $seed"
    "$BIN" synthesize_scene --output_path "$OUT/scenes" --preset "$preset" --seed "$seed" --Synth.scene_name "$name" |
      grep -E "smoky vs clean" || true
  fi
  ws="$OUT/ws/$name"
  mkdir -p "$OUT/ws"
  start=$(date +%s)
  echo "== $name: A (default donors + medium)"
  run_pipeline "$ws" "$scene" --Pipeline.donors "$DEFAULT_DONORS,medium"
  cp "$ws/eval/summary.json" "$OUT/results/$name.with_medium.json"
  echo "== $name: B (default donors)"
  run_pipeline "$ws" "$scene" --Pipeline.donors "$DEFAULT_DONORS"
  cp "$ws/eval/summary.json" "$OUT/results/$name.default.json"
  # The medium on the training cameras vs the generator's transmission.
  "$BIN" render --model_path "$ws/donors/medium/model" --input_path "$scene" --Render.split train \
    --output_path "$OUT/results/$name.medium_train" >/dev/null 2>&1
  "$BIN" medium_info --model_path "$ws/donors/medium/model" --MediumInfo.render_path "$OUT/results/$name.medium_train" \
    --MediumInfo.reference_path "$scene/transmission/train" >"$OUT/results/$name.medium_info.txt"
  if [ "${BENCH_SOURCE:-0}" = 1 ]; then
    wsc="$OUT/ws_source/$name"
    mkdir -p "$wsc"
    for stage in dehaze dehaze_ensemble baselines; do
      [ -d "$wsc/$stage" ] || cp -r "$ws/$stage" "$wsc/$stage"
    done
    echo "== $name: C (--Pipeline.source medium, default donors + medium)"
    run_pipeline "$wsc" "$scene" --Pipeline.source medium --Pipeline.donors "$DEFAULT_DONORS,medium"
    cp "$wsc/eval/summary.json" "$OUT/results/$name.medium_source.json"
  fi
  echo "== $name: $(($(date +%s) - start)) s"
done

python3 - "$OUT" "${scenes[@]}" <<'EOF'
import json, math, os, re, sys
out, entries = sys.argv[1], sys.argv[2:]

def psnr_of(path):
    if not os.path.exists(path):
        return {}
    return {m["name"]: m["PSNR"] for m in json.load(open(path))["methods"]}

def mean_std(values):
    values = [v for v in values if v is not None and not math.isnan(v)]
    if not values:
        return float("nan"), float("nan")
    mu = sum(values) / len(values)
    return mu, math.sqrt(sum((v - mu) ** 2 for v in values) / len(values))

donors = ["donor_ensemble_spatial", "donor_depth_prior", "donor_dual_depth", "donor_depth_ensemble"]
cols = ["smoky", "vanilla", "oracle", "color_oracle", "source", "best_donor", "donor_medium", "donor_pool", "final",
        "final_with_medium", "source_medium", "final_medium_source", "T_corr", "T_mae", "A_fit", "A_true"]
rows = []
for entry in entries:
    name = entry.split(":")[0]
    a = psnr_of(os.path.join(out, "results", f"{name}.with_medium.json"))
    b = psnr_of(os.path.join(out, "results", f"{name}.default.json"))
    c = psnr_of(os.path.join(out, "results", f"{name}.medium_source.json"))
    if not a or not b:
        print(f"{name}: missing results (pipeline failed?)", file=sys.stderr)
        continue
    scene = json.load(open(os.path.join(out, "scenes", name, "scene.json")))
    smoke = scene["smoke"]
    true_air = [(x + y) / 2 for x, y in zip(smoke["airlight_a"], smoke["airlight_b"])]
    info = open(os.path.join(out, "results", f"{name}.medium_info.txt")).read()
    corr = re.search(r"correlation ([-0-9.]+), mean \|T - T_ref\| ([0-9.]+)", info)
    air = re.search(r"Airlight:\s+([0-9.]+) ([0-9.]+) ([0-9.]+)", info)
    r = {
        "smoky": scene.get("image_statistics", {}).get("smoky_vs_clean_psnr", float("nan")),
        "vanilla": b.get("vanilla"), "oracle": b.get("oracle"), "color_oracle": b.get("color_oracle"),
        "source": b.get("source"), "best_donor": max(b.get(d, -1e9) for d in donors),
        "donor_medium": a.get("donor_medium"), "donor_pool": b.get("donor_pool"), "final": b.get("final"),
        "final_with_medium": a.get("final"),
        "source_medium": c.get("source", float("nan")), "final_medium_source": c.get("final", float("nan")),
        "T_corr": float(corr.group(1)) if corr else float("nan"),
        "T_mae": float(corr.group(2)) if corr else float("nan"),
        "A_fit": " ".join(air.groups()) if air else "?", "A_true": " ".join(f"{x:.2f}" for x in true_air),
    }
    rows.append((name, r))
if not rows:
    sys.exit("bench_medium: no scene finished")

def cell(v):
    return v if isinstance(v, str) else ("–" if v is None or math.isnan(v) else f"{v:.2f}")

print("| scene | " + " | ".join(cols) + " |")
print("|---|" + "---:|" * len(cols))
for name, r in rows:
    print(f"| {name} | " + " | ".join(cell(r[c]) for c in cols) + " |")
means = []
for c in cols:
    if isinstance(rows[0][1][c], str):
        means.append("")
        continue
    mu, sd = mean_std([r[c] for _, r in rows])
    means.append(f"{mu:.2f} ± {sd:.2f}" if not math.isnan(mu) else "–")
print("| **mean ± std** | " + " | ".join(means) + " |")
print("color_oracle reads the clean references: a diagnostic of how much of the error is global colour, not a result.")

def best_final(r):
    return max(v for v in (r["final"], r["final_with_medium"], r["final_medium_source"]) if v is not None and not math.isnan(v))

d_mu, d_sd = mean_std([r["donor_medium"] - r["best_donor"] for _, r in rows])
f_mu, f_sd = mean_std([r["final_with_medium"] - r["final"] for _, r in rows])
g_mu, _ = mean_std([best_final(r) - r["vanilla"] for _, r in rows])
gap = [(best_final(r) - r["vanilla"]) / (r["oracle"] - r["vanilla"]) for _, r in rows
       if r["oracle"] is not None and r["oracle"] > r["vanilla"]]
c_mu, _ = mean_std(gap)
t_mu, _ = mean_std([r["T_corr"] for _, r in rows])
print(f"medium donor - best other donor: {d_mu:+.2f} ± {d_sd:.2f} dB; final with - without the medium donor: "
      f"{f_mu:+.2f} ± {f_sd:.2f} dB")
print(f"RESULT scenes={len(rows)} medium_minus_best_donor={d_mu:.2f} final_with_minus_without={f_mu:.2f} "
      f"gain_db={g_mu:.2f} oracle_gap_closed={c_mu:.3f} transmission_corr={t_mu:.3f}")
EOF
