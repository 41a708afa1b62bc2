#!/usr/bin/env bash
# Quick A/B of medium-branch options on the bench scenes that scripts/bench_medium.sh
# prepared (their pseudo-clean frames are reused): trains the medium donor alone (1,000
# steps) with the given extra options on every scene and prints its clean test-view PSNR
# per scene, against the scene's default medium donor and best per-view donor from that
# bench, and the mean (± std over scenes):
#   RESULT label=<LABEL> scenes=<N> medium_psnr=<mean> vs_default_medium=<mean diff>
#
#   scripts/bench_medium_donor.sh LABEL [--Medium.x v --Smoke.y w ...]
# Environment: BENCH_ROOT (the bench_medium root, default build/bench_medium), STEPS
# (default 1000), BRANCH (default medium; medium_depth also reads the bench's depth priors),
# SMOKEGS_BIN.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
LABEL="$1"
shift
BIN="${SMOKEGS_BIN:-${BUILD_DIR:-$ROOT/build}/smokegs}"
OUT="${BENCH_ROOT:-$ROOT/build/bench_medium}"
mkdir -p "$OUT/variants"
names=()
for ws in "$OUT"/ws/*/; do
  name="$(basename "$ws")"
  [ -f "$OUT/results/$name.with_medium.json" ] || continue
  model="$OUT/variants/$LABEL/$name"
  mkdir -p "$OUT/variants/$LABEL"
  depth_args=()
  [ "${BRANCH:-medium}" = medium_depth ] && depth_args=(--Train.depth_prior_path "$ws/priors")
  if [ ! -f "$model/options.json" ]; then
    "$BIN" train --output_path "$model" --scene_path "$OUT/scenes/$name" --Train.branch "${BRANCH:-medium}" \
      "${depth_args[@]}" \
      --Train.pseudo_clean_path "$ws/dehaze/frames" --Train.iterations "${STEPS:-1000}" --Train.checkpoint_every 0 \
      --Train.eval_every 0 "$@" >"$model.log" 2>&1 || { tail -3 "$model.log" >&2; exit 1; }
  fi
  names+=("$name")
done
python3 - "$OUT" "$LABEL" "${names[@]}" <<'EOF'
import json, math, os, sys
out, label, names = sys.argv[1], sys.argv[2], sys.argv[3:]
donors = ["donor_ensemble_spatial", "donor_depth_prior", "donor_dual_depth", "donor_depth_ensemble"]
rows = []
for name in names:
    variant = json.load(open(os.path.join(out, "variants", label, name, "options.json")))["test_psnr"]
    bench = {m["name"]: m["PSNR"] for m in json.load(open(os.path.join(out, "results", f"{name}.with_medium.json")))["methods"]}
    rows.append((name, variant, bench["donor_medium"], max(bench[d] for d in donors)))
    print(f"{name}: {label} {variant:.2f} dB, default medium {bench['donor_medium']:.2f}, best per-view donor "
          f"{max(bench[d] for d in donors):.2f}")
def ms(v):
    mu = sum(v) / len(v)
    return mu, math.sqrt(sum((x - mu) ** 2 for x in v) / len(v))
m, s = ms([r[1] for r in rows])
d, ds = ms([r[1] - r[2] for r in rows])
b, bs = ms([r[1] - r[3] for r in rows])
print(f"{label}: {m:.2f} ± {s:.2f} dB; vs default medium {d:+.2f} ± {ds:.2f}; vs best per-view donor {b:+.2f} ± {bs:.2f}")
print(f"RESULT label={label} scenes={len(rows)} medium_psnr={m:.2f} vs_default_medium={d:.2f} vs_best_donor={b:.2f}")
EOF
