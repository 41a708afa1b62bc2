#!/usr/bin/env bash
# Restoration quality on scenes nobody tuned to: synthesizes N `bench` scenes (seeds
# 0..N-1; smoke colour, density, heterogeneity, plumes, lighting and layout vary with the
# seed), runs `smokegs batch` (the pipeline on each, vanilla baseline and clean-frame
# oracle included) and prints the per-scene and mean (± std over scenes) table of final,
# source, donor pool, vanilla, oracle and the color_oracle diagnostic, then
#   RESULT scenes=<N> gain_db=<mean final-vanilla> oracle_gap_closed=<mean (final-vanilla)/(oracle-vanilla)>
#          dense_gain_db=<mean final-vanilla over scenes with smoky-vs-clean <= 12 dB>
#
#   scripts/bench_quality.sh [N]      (default 4)
# Environment: BENCH_ROOT (default build/bench_quality; finished scenes and stages are
# reused, so a re-run resumes), BENCH_ITERS / BENCH_DONOR_ITERS (default: the method's
# 5000 / 1000), BENCH_JOBS (scenes at once, default 1), BENCH_ARGS (extra pipeline
# options, e.g. "--Dehaze.gamma 1"; use a fresh BENCH_ROOT per configuration),
# SMOKEGS_BIN (run this binary instead of building build/smokegs), BENCH_REALISTIC=1 (add the
# realistic default scene, `synthesize_scene --preset default --seed 0`, 640x480, as
# "realistic": issue 16's set is it and >= 4 bench seeds).
# color_oracle reads the clean references: a diagnostic of how much error is global
# colour, never a result.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
N="${1:-4}"
if [ -n "${SMOKEGS_BIN:-}" ]; then
  BIN="$SMOKEGS_BIN"  # a given binary (e.g. a copy that a rebuild cannot replace mid-run)
else
  "$ROOT/scripts/build.sh" >/dev/null
  BIN="${BUILD_DIR:-$ROOT/build}/smokegs"
fi
OUT="${BENCH_ROOT:-$ROOT/build/bench_quality}"
ITERS="${BENCH_ITERS:-5000}"
DONOR_ITERS="${BENCH_DONOR_ITERS:-1000}"
mkdir -p "$OUT/scenes"
for ((seed = 0; seed < N; ++seed)); do
  name="bench_s$seed"
  if [ ! -f "$OUT/scenes/$name/scene.json" ]; then
    echo "== synthesize_scene --preset bench --seed $seed"
    "$BIN" synthesize_scene --output_path "$OUT/scenes" --preset bench --seed "$seed" --Synth.scene_name "$name" |
      grep -E "smoky vs clean" || true
  fi
done
if [ "${BENCH_REALISTIC:-0}" = 1 ] && [ ! -f "$OUT/scenes/realistic/scene.json" ]; then
  echo "== synthesize_scene --preset default --seed 0"
  "$BIN" synthesize_scene --output_path "$OUT/scenes" --preset default --seed 0 --Synth.scene_name realistic |
    grep -E "smoky vs clean" || true
fi
# shellcheck disable=SC2086
"$BIN" batch --scenes_root "$OUT/scenes" --workspace_root "$OUT/ws" --jobs "${BENCH_JOBS:-1}" \
  --Pipeline.baselines vanilla --Pipeline.iterations "$ITERS" --Pipeline.donor_iterations "$DONOR_ITERS" \
  --Pipeline.quiet 1 ${BENCH_ARGS:-}

python3 - "$OUT" "$N" "${BENCH_REALISTIC:-0}" <<'EOF'
import json, math, os, sys
out, n, realistic = sys.argv[1], int(sys.argv[2]), sys.argv[3] == "1"
methods = ["final", "source", "donor_pool", "vanilla", "oracle", "color_oracle"]
rows = []
for name in [f"bench_s{seed}" for seed in range(n)] + (["realistic"] if realistic else []):
    summary = os.path.join(out, "ws", name, "eval", "summary.json")
    if not os.path.exists(summary):
        print(f"{name}: no eval/summary.json (pipeline failed?)", file=sys.stderr)
        continue
    psnr = {m["name"]: m["PSNR"] for m in json.load(open(summary))["methods"]}
    scene = json.load(open(os.path.join(out, "scenes", name, "scene.json")))
    smoky = scene.get("image_statistics", {}).get("smoky_vs_clean_psnr", float("nan"))
    rows.append((name, smoky, psnr))
if not rows:
    sys.exit("bench_quality: no scene finished")

def mean_std(values):
    values = [v for v in values if v is not None and not math.isnan(v)]
    if not values:
        return float("nan"), float("nan")
    mu = sum(values) / len(values)
    return mu, math.sqrt(sum((v - mu) ** 2 for v in values) / len(values))

label = {"color_oracle": "color_oracle (diagnostic)"}
print("| scene | smoky vs clean | " + " | ".join(label.get(m, m) for m in methods) + " | final - vanilla | oracle gap closed |")
print("|---|---:|" + "---:|" * (len(methods) + 2))
gains, closed, dense = [], [], []
for name, smoky, p in rows:
    gain = p["final"] - p["vanilla"]
    gap = (p["oracle"] - p["vanilla"]) if "oracle" in p else float("nan")
    frac = gain / gap if gap and not math.isnan(gap) and gap > 0 else float("nan")
    gains.append(gain)
    closed.append(frac)
    if smoky <= 12.0:
        dense.append(gain)
    cells = " | ".join(f"{p[m]:.2f}" if m in p else "–" for m in methods)
    print(f"| {name} | {smoky:.2f} | {cells} | {gain:+.2f} | {frac:.0%} |")
cells = []
for m in methods:
    mu, sd = mean_std([p.get(m) for _, _, p in rows])
    cells.append(f"{mu:.2f} ± {sd:.2f}")
g_mu, g_sd = mean_std(gains)
c_mu, c_sd = mean_std(closed)
s_mu, _ = mean_std([s for _, s, _ in rows])
print(f"| **mean ± std** | {s_mu:.2f} | " + " | ".join(cells) + f" | {g_mu:+.2f} ± {g_sd:.2f} | {c_mu:.0%} ± {c_sd:.0%} |")
d_mu, _ = mean_std(dense)
print("color_oracle reads the clean references: a diagnostic of how much of the error is global colour, not a result.")
print(f"RESULT scenes={len(rows)} gain_db={g_mu:.2f} oracle_gap_closed={c_mu:.3f} "
      f"dense_gain_db={d_mu:.2f} dense_scenes={len(dense)}")
EOF
