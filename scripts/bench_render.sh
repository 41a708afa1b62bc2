#!/usr/bin/env bash
# Builds and runs the rasterizer benchmark (tests/bench/splat_bench.cc), prints a table
# and ends with one machine-readable line:
#   RESULT fwd_geval_per_s=<float> bwd_fwd_ratio=<float>
# (blend-stage forward throughput and (forward+backward)/forward wall time, 1800x1200 /
# 200k Gaussians). Wall-clock numbers are what was measured; the "cpu" columns divide the
# process CPU time by the core count, i.e. an estimate for otherwise idle cores when the
# machine is shared (they include TBB's idle spinning, so they are pessimistic).
#
# Usage: scripts/bench_render.sh [build_dir]   (default: build-bench beside the sources)
# Env:   BENCH_FILTER (Google Benchmark regex), BENCH_MIN_TIME (seconds, default 1)
set -euo pipefail

src_dir="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build_dir="${1:-${src_dir}/build-bench}"
jobs="${JOBS:-2}"

cmake -S "${src_dir}" -B "${build_dir}" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "${build_dir}" --target smokegs_splat_bench -j "${jobs}" >/dev/null

bench="$(find "${build_dir}" -name smokegs_splat_bench -type f -perm -u+x | head -n 1)"
if [[ -z "${bench}" ]]; then
  echo "bench_render.sh: smokegs_splat_bench was not built (is Google Benchmark installed?)" >&2
  exit 1
fi

# Vectorisation check of the hot loops: count 512/256-bit FMAs in the blend object.
obj="$(find "${build_dir}" -path '*splat*' -name 'blend.cc.o' | head -n 1)"
if [[ -n "${obj}" ]] && command -v objdump >/dev/null; then
  zmm_fma=$(objdump -d --no-show-raw-insn "${obj}" | grep -cE 'vfn?m(add|sub)[0-9]+ps.*zmm' || true)
  ymm_fma=$(objdump -d --no-show-raw-insn "${obj}" | grep -cE 'vfn?m(add|sub)[0-9]+ps.*ymm' || true)
  scalar_fma=$(objdump -d --no-show-raw-insn "${obj}" | grep -cE 'vfn?m(add|sub)[0-9]+ss' || true)
  echo "blend.cc.o: packed FMAs zmm=${zmm_fma} ymm=${ymm_fma}, scalar FMAs=${scalar_fma}"
fi

json="$(mktemp /tmp/splat_bench.XXXXXX.json)"
trap 'rm -f "${json}"' EXIT
"${bench}" --benchmark_filter="${BENCH_FILTER:-BM_Render}" \
  --benchmark_min_time="${BENCH_MIN_TIME:-1}" \
  --benchmark_format=json --benchmark_out="${json}" --benchmark_out_format=json >/dev/null

python3 - "${json}" <<'EOF'
import json, sys
data = json.load(open(sys.argv[1]))
rows = [b for b in data["benchmarks"] if b.get("run_type", "iteration") == "iteration"]
print(f"CPU: {data['context'].get('num_cpus')} cores, load avg {data['context'].get('load_avg')}")
hdr = ("case", "fwd ms", "proj", "bin", "blend", "bwd ms", "(f+b)/f", "blend Geval/s",
       "exec Geval/s", "peak frac", "cpu: fwd ms", "cpu: blend Geval/s", "cpu: (f+b)/f")
fmt = "{:<24} {:>8} {:>6} {:>6} {:>7} {:>8} {:>7} {:>13} {:>12} {:>9} {:>11} {:>18} {:>12}"
print(fmt.format(*hdr))
result = None
def g(b, k, scale=1.0, f="{:.1f}"):
    return f.format(b[k] * scale) if k in b else "-"
for b in rows:
    name = b["name"].split("/")
    kv = dict(p.split(":") for p in name[1:] if ":" in p)
    case = (f"{kv['w']}x{kv['h']} {int(kv['n'])//1000}k {'f+b' if kv['bwd']=='1' else 'fwd'}"
            f"{'' if kv.get('depth', '1') == '1' else ' no-depth'}")
    print(fmt.format(case, g(b, "fwd_ms"), g(b, "project_ms"), g(b, "bin_ms"), g(b, "blend_ms"),
                     g(b, "bwd_ms"), g(b, "bwd_fwd_ratio", f="{:.2f}"),
                     g(b, "blend_geval_per_s", 1e-9, "{:.3f}"),
                     g(b, "blend_rowevals_per_s", 1e-9, "{:.3f}"),
                     g(b, "peak_fraction", f="{:.3f}"), g(b, "fwd_cpu_ms_per_core"),
                     g(b, "blend_geval_per_s_cpu", 1e-9, "{:.3f}"),
                     g(b, "bwd_fwd_ratio_cpu", f="{:.2f}")))
    if kv["w"] == "1800" and kv["n"] == "200000" and kv["bwd"] == "1" and kv.get("depth", "1") == "1":
        result = b
fwd = next((b for b in rows if "w:1800/h:1200/n:200000/bwd:0" in b["name"]), result)
peak = rows[0].get("peak_gflops", 0) if rows else 0
print(f"measured fp32 FMA peak (all cores): {peak:.1f} GFLOP/s; peak frac = executed blend "
      f"flops (41 per evaluation) / that peak")
print("blend Geval/s counts (tile-list entries processed) x 256 like a dense tile loop; "
      "exec Geval/s counts the evaluations actually run (rows outside a Gaussian skipped)")
if result is None or fwd is None:
    print("RESULT fwd_geval_per_s=nan bwd_fwd_ratio=nan")
else:
    print(f"RESULT fwd_geval_per_s={fwd['blend_geval_per_s']:.6g} "
          f"bwd_fwd_ratio={result['bwd_fwd_ratio']:.4g}")
EOF
