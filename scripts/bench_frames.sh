#!/usr/bin/env bash
# Poses from the frames alone against the given poses, on one synthetic scene: the smoky
# train frames go through `smokegs pipeline --image_path TRAIN` (no cameras: dehaze ->
# COLMAP SfM -> refine -> the method) and through the same pipeline with the scene's own
# train cameras (`--image_path TRAIN --input_path SCENE/sparse/0`); both restore the train
# frames, evaluated against the scene's clean val/ frames (same names). Prints both
# restorations' PSNR/SSIM, the smoky frames' PSNR, each margin over the smoky frames and
#   RESULT scene=<preset>/<seed> registered=<n>/<N> given_margin_db=<x> frames_margin_db=<y> delta_db=<y-x>
#
# Usage: scripts/bench_frames.sh [preset=default] [seed=0] [-- extra pipeline options]
# Env:   BENCH_DIR (default <repo>/build-bench/frames), SMOKEGS (binary; default a Release
#        build of this tree), BENCH_ITERS / BENCH_DONOR_ITERS (default 1500 / 300, the demo's)
set -euo pipefail
src_dir="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
preset="default"
seed=0
if [[ $# -gt 0 && "$1" != "--" ]]; then preset="$1"; shift; fi
if [[ $# -gt 0 && "$1" != "--" ]]; then seed="$1"; shift; fi
[[ "${1:-}" == "--" ]] && shift
extra=("$@")
bench_dir="${BENCH_DIR:-${src_dir}/build-bench/frames}"
iters="${BENCH_ITERS:-1500}"
donor_iters="${BENCH_DONOR_ITERS:-300}"
source "${src_dir}/scripts/bench_common.sh"
bin="$(this_tree_smokegs "${src_dir}")"

scene="${bench_dir}/scenes/${preset}-${seed}/SmokeRoom"
if [[ ! -f "${scene}/scene.json" ]]; then
  "${bin}" synthesize_scene --output_path "$(dirname "${scene}")" --preset "${preset}" --seed "${seed}" \
    >"${bench_dir}/synthesize-${preset}-${seed}.log" 2>&1
fi
common=(--reference_path "${scene}/val" --Pipeline.iterations "${iters}" --Pipeline.donor_iterations "${donor_iters}"
  --Pipeline.quiet 1 "${extra[@]}")
run() {  # name, pipeline input options...
  local name="$1"; shift
  local ws="${bench_dir}/ws-${preset}-${seed}-${name}"
  local start=$(date +%s)
  "${bin}" pipeline "$@" --workspace_path "${ws}" "${common[@]}" >"${ws}.log" 2>&1 || {
    echo "bench_frames: the ${name} pipeline failed, see ${ws}.log" >&2; tail -n 5 "${ws}.log" >&2; exit 1; }
  echo "${name}: $(( $(date +%s) - start )) s" >&2
}
echo "scene ${scene}, $(nproc) cores, load average $(cut -d' ' -f1-3 /proc/loadavg)"
run given --image_path "${scene}/train" --input_path "${scene}/sparse/0"
run frames --image_path "${scene}/train"
"${bin}" evaluate --pred_path "${scene}/train" --ref_path "${scene}/val" \
  --output_path "${bench_dir}/eval-${preset}-${seed}-smoky" >/dev/null 2>&1

python3 - "${bench_dir}" "${preset}" "${seed}" <<'PY'
import json, pathlib, sys
d, preset, seed = pathlib.Path(sys.argv[1]), sys.argv[2], sys.argv[3]
def final(name):
    s = json.loads((d / f"ws-{preset}-{seed}-{name}" / "eval" / "summary.json").read_text())
    return next(m for m in s["methods"] if m["name"] == "final")
smoky = json.loads((d / f"eval-{preset}-{seed}-smoky" / "results.json").read_text())
smoky_psnr = smoky.get("PSNR", smoky.get("psnr"))
sfm = json.loads((d / f"ws-{preset}-{seed}-frames" / "sfm" / "colmap" / "sfm_summary.json").read_text())
g, f = final("given"), final("frames")
print(f"{'':<22} {'PSNR':>7} {'SSIM':>7} {'views':>6}")
print(f"{'smoky train frames':<22} {smoky_psnr:7.2f} {'':>7} {smoky.get('num_views', ''):>6}")
print(f"{'final, given poses':<22} {g['PSNR']:7.2f} {g['SSIM']:7.4f} {g['num_views']:>6}")
print(f"{'final, SfM poses':<22} {f['PSNR']:7.2f} {f['SSIM']:7.4f} {f['num_views']:>6}")
print(f"SfM registered {sfm['images_registered']} of {sfm['images_total']}, unregistered: {sfm.get('unregistered', [])}")
gm, fm = g["PSNR"] - smoky_psnr, f["PSNR"] - smoky_psnr
print(f"RESULT scene={preset}/{seed} registered={sfm['images_registered']}/{sfm['images_total']} "
      f"given_margin_db={gm:.2f} frames_margin_db={fm:.2f} delta_db={fm - gm:.2f}")
PY
