#!/usr/bin/env bash
# The whole pipeline on one synthetic scene at its defaults (5,000 source steps, the
# 1,000-step deveil medium, no baselines): synthesizes the scene once (reused), runs
# `smokegs pipeline` in a fresh workspace, prints every stage's seconds and peak RSS, and
# ends with one machine-readable line:
#   RESULT pipeline_s=<s> final_psnr=<dB> final_ssim=<x>
# Run it on a quiet machine (the stages use every core); the load average is printed.
#
# Usage: scripts/bench_pipeline.sh [preset=realx3d] [-- extra smokegs pipeline options]
# Env:   BENCH_DIR (default: <repo>/build-bench/pipeline), SMOKEGS (default: a Release
#        build of this tree in <repo>/build-bench/head), JOBS (build jobs)
set -euo pipefail

src_dir="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
preset="realx3d"
if [[ $# -gt 0 && "$1" != "--" ]]; then preset="$1"; shift; fi
[[ "${1:-}" == "--" ]] && shift
extra=("$@")
bench_dir="${BENCH_DIR:-${src_dir}/build-bench/pipeline}"
mkdir -p "${bench_dir}"

source "${src_dir}/scripts/bench_common.sh"
bin="$(this_tree_smokegs "${src_dir}")"

scene="${bench_dir}/scenes/${preset}"
if [[ ! -f "${scene}/scene.json" ]]; then
  echo "bench_pipeline: synthesizing the ${preset} scene ..." >&2
  "${bin}" synthesize_scene --output_path "${bench_dir}/scenes" --preset "${preset}" \
    --Synth.scene_name "${preset}" >"${bench_dir}/synthesize.log" 2>&1
fi

ws="${bench_dir}/ws-${preset}"
rm -rf "${ws}"
echo "scene ${scene}, $(nproc) cores, load average $(cut -d' ' -f1-3 /proc/loadavg)"
start=$(date +%s.%N)
"${bin}" pipeline --scene_path "${scene}" --workspace_path "${ws}" --Pipeline.quiet 1 "${extra[@]}" \
  >"${bench_dir}/pipeline-${preset}.log" 2>&1 || {
  echo "bench_pipeline: the pipeline failed, see ${bench_dir}/pipeline-${preset}.log" >&2
  tail -n 20 "${bench_dir}/pipeline-${preset}.log" >&2
  exit 1
}
end=$(date +%s.%N)

python3 - "${ws}" "${start}" "${end}" <<'EOF'
import json, pathlib, sys
ws, start, end = pathlib.Path(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3])
stages = []
for manifest in ws.glob("**/manifest.json"):
    m = json.loads(manifest.read_text())
    stages.append((m.get("started", ""), m["stage"], m.get("seconds", 0.0), m.get("peak_rss_bytes", 0)))
print(f"{'stage':<28} {'seconds':>9} {'peak RSS MiB':>13}")
for _, name, seconds, rss in sorted(stages):
    print(f"{name:<28} {seconds:9.1f} {rss / 2**20:13.0f}")
summary = json.loads((ws / "eval" / "summary.json").read_text())
final = next(m for m in summary["methods"] if m["name"] == "final")
print(f"{'sum of stages':<28} {sum(s[2] for s in stages):9.1f}")
print(f"RESULT pipeline_s={end - start:.0f} final_psnr={final['PSNR']:.2f} final_ssim={final['SSIM']:.4f}")
EOF
