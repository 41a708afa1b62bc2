#!/usr/bin/env bash
# Trains the source model of a reference commit and of this tree side by side on the same
# scene (the clean frames of the synthetic `realx3d` preset, 1800x1200, by default) and
# prints both times and test PSNRs, ending with one machine-readable line:
#   RESULT speedup=<ref_s / head_s> psnr_delta=<head - ref dB> ref_s=<s> head_s=<s>
# The reference is built once per commit in a git worktree under the bench folder (about
# 10 min on 2 cores); the scene is synthesized once and reused. Run it on a quiet machine:
# both trainings use every core.
#
# Usage: scripts/bench_train.sh [--ref REV] [--steps N] [--preset P] [--scene DIR]
#                               [-- extra smokegs train options for HEAD only]
# Env:   BENCH_DIR (default: <repo>/build-bench/train), JOBS (build jobs, default nproc),
#        SMOKEGS (this tree's binary; default: a Release build in <repo>/build-bench/head)
set -euo pipefail

src_dir="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
ref="d5212ed"
steps=2000
preset="realx3d"
scene=""
head_extra=()
while [[ $# -gt 0 ]]; do
  case "$1" in
    --ref) ref="$2"; shift 2 ;;
    --steps) steps="$2"; shift 2 ;;
    --preset) preset="$2"; shift 2 ;;
    --scene) scene="$2"; shift 2 ;;
    --) shift; head_extra=("$@"); break ;;
    -h|--help) sed -n '2,13p' "$0"; exit 0 ;;
    *) echo "bench_train.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
done

bench_dir="${BENCH_DIR:-${src_dir}/build-bench/train}"
jobs="${JOBS:-$(nproc)}"
mkdir -p "${bench_dir}"

# This tree (built as Release beside the sources, or $SMOKEGS).
source "${src_dir}/scripts/bench_common.sh"
head_bin="$(this_tree_smokegs "${src_dir}")"

# The reference commit, in a worktree of its own (kept: later runs reuse the build).
ref_sha="$(git -C "${src_dir}" rev-parse --verify "${ref}^{commit}")"
ref_tree="${bench_dir}/ref-${ref_sha:0:12}"
if [[ ! -x "${ref_tree}/build/smokegs" ]]; then
  echo "bench_train: building ${ref} (${ref_sha:0:12}) in ${ref_tree} ..." >&2
  rm -rf "${ref_tree}"
  git -C "${src_dir}" worktree prune
  git -C "${src_dir}" worktree add --detach "${ref_tree}" "${ref_sha}" >/dev/null
  cmake -S "${ref_tree}" -B "${ref_tree}/build" -DCMAKE_BUILD_TYPE=Release >/dev/null
  cmake --build "${ref_tree}/build" --target smokegs -j "${jobs}" >/dev/null
fi
ref_bin="${ref_tree}/build/smokegs"

if [[ -z "${scene}" ]]; then
  scene="${bench_dir}/scenes/${preset}"
  if [[ ! -f "${scene}/scene.json" ]]; then
    echo "bench_train: synthesizing the ${preset} scene ..." >&2
    "${head_bin}" synthesize_scene --output_path "${bench_dir}/scenes" --preset "${preset}" \
      --Synth.scene_name "${preset}" >"${bench_dir}/synthesize.log" 2>&1
  fi
fi

# train LABEL BINARY [extra options]: prints "<seconds> <test psnr> <gaussians>".
train() {
  local label="$1" bin="$2"
  shift 2
  local out="${bench_dir}/runs/${label}"
  rm -rf "${out}"
  mkdir -p "$(dirname "${out}")"
  local start end
  start=$(date +%s.%N)
  "${bin}" train --scene_path "${scene}" --Train.clean_targets 1 --Train.iterations "${steps}" \
    --Train.eval_every 0 --Train.checkpoint_every 0 --output_path "${out}" "$@" >"${out}.log" 2>&1
  end=$(date +%s.%N)
  python3 - "${out}/options.json" "${start}" "${end}" <<'EOF'
import json, sys
summary = json.load(open(sys.argv[1]))
print(f"{float(sys.argv[3]) - float(sys.argv[2]):.1f} {summary.get('test_psnr', float('nan')):.3f} "
      f"{summary.get('num_gaussians', 0)}")
EOF
}

echo "scene ${scene}, ${steps} steps, $(nproc) cores, load average $(cut -d' ' -f1-3 /proc/loadavg)"
read -r ref_s ref_psnr ref_g < <(train ref "${ref_bin}")
echo "ref  ${ref} : ${ref_s} s, test PSNR ${ref_psnr} dB, ${ref_g} Gaussians"
read -r head_s head_psnr head_g < <(train head "${head_bin}" "${head_extra[@]}")
echo "head $(git -C "${src_dir}" rev-parse --short HEAD)$(git -C "${src_dir}" diff --quiet || echo +dirty)" \
  "${head_extra[*]}: ${head_s} s, test PSNR ${head_psnr} dB, ${head_g} Gaussians"
python3 -c "import sys; r, h, pr, ph = map(float, sys.argv[1:]); \
print(f'RESULT speedup={r / h:.2f} psnr_delta={ph - pr:+.2f} ref_s={r:.0f} head_s={h:.0f}')" \
  "${ref_s}" "${head_s}" "${ref_psnr}" "${head_psnr}"
