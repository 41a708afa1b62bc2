// Google Benchmark of the CPU rasterizer: forward (project + bin + blend) and
// forward + backward at 1800x1200 and 640x480 with 200k and 1M Gaussians; and the
// training loss's SSIM (forward + backward) at the coarse-to-fine stages' sizes.
//
// Scene: a synthetic furnished room (floor, walls, ceiling, boxes and spheres) with
// Gaussians on the surfaces: flat along the normal, anisotropic log-normal tangent
// scales, mixed opacities, SH degree 3 -- the depth complexity and footprint spread of a
// trained indoor scene rather than uniform noise. The camera stands inside the room.
//
// Counters (per iteration):
//   fwd_ms, project_ms, bin_ms, blend_ms, bwd_ms   wall times (TBB, all cores)
//   blend_geval_per_s     Gaussian-pixel evaluations of the forward blend per second,
//                         counted like a dense 16x16 tile loop: (tile list entries
//                         processed before the tile terminated) * 256 / blend time
//   blend_rowevals_per_s  evaluations actually executed (rows outside a Gaussian's
//                         ellipse are skipped): 16 per evaluated tile row / blend time
//   peak_fraction         executed flops of the blend loop (kBlendFlopsPerEval per
//                         executed evaluation) / measured fp32 FMA peak of the machine
//   bwd_fwd_ratio         (forward + backward time) / forward time
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <random>
#include <thread>
#include <vector>

#include <benchmark/benchmark.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#if defined(__AVX512F__) || defined(__AVX2__)
#include <immintrin.h>
#endif

#include "smokegs/io/scene.h"
#include "smokegs/splat/medium.h"
#include "smokegs/splat/ply.h"
#include "smokegs/splat/rasterizer.h"
#include "smokegs/splat/ssim.h"
#include "smokegs/splat/train_model.h"

namespace {

using smokegs::splat::Camera;
using smokegs::splat::GaussianGrads;
using smokegs::splat::GaussianParams;
using smokegs::splat::RasterContext;
using smokegs::splat::RenderOptions;

// Flops of one executed evaluation in BlendRow (FMA = 2): dx 1, power 4, exp 22
// (clamp 1, round 3, reduction 4, polynomial 14), alpha 2, transmittance 2, weight 1,
// colour + depth accumulation 8, weight sum 1 = 41. Compares/selects not counted.
constexpr double kBlendFlopsPerEval = 41;

struct Scene {
  std::vector<float> means, log_scales, quats, logits, sh;
  GaussianParams Params() const {
    GaussianParams p;
    p.count = logits.size();
    p.means = means.data(), p.log_scales = log_scales.data(), p.quats = quats.data();
    p.opacity_logits = logits.data(), p.sh = sh.data(), p.sh_stride = 16;
    return p;
  }
};

// Quaternion (w, x, y, z) of the rotation whose columns are (t1, t2, n).
void QuatFromFrame(const float t1[3], const float t2[3], const float n[3], float q[4]) {
  const float m00 = t1[0], m11 = t2[1], m22 = n[2];
  const float m21 = t2[2], m12 = n[1], m02 = n[0], m20 = t1[2], m10 = t1[1], m01 = t2[0];
  const float tr = m00 + m11 + m22;
  if (tr > 0) {
    const float s = std::sqrt(tr + 1) * 2;
    q[0] = 0.25f * s, q[1] = (m21 - m12) / s, q[2] = (m02 - m20) / s, q[3] = (m10 - m01) / s;
  } else if (m00 > m11 && m00 > m22) {
    const float s = std::sqrt(1 + m00 - m11 - m22) * 2;
    q[0] = (m21 - m12) / s, q[1] = 0.25f * s, q[2] = (m01 + m10) / s, q[3] = (m02 + m20) / s;
  } else if (m11 > m22) {
    const float s = std::sqrt(1 + m11 - m00 - m22) * 2;
    q[0] = (m02 - m20) / s, q[1] = (m01 + m10) / s, q[2] = 0.25f * s, q[3] = (m12 + m21) / s;
  } else {
    const float s = std::sqrt(1 + m22 - m00 - m11) * 2;
    q[0] = (m10 - m01) / s, q[1] = (m02 + m20) / s, q[2] = (m12 + m21) / s, q[3] = 0.25f * s;
  }
}

Scene MakeRoomScene(size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> U(0, 1);
  std::normal_distribution<float> N(0, 1);
  // Room [-4, 4] x [-1.5, 1.5] x [-3, 5] (y down), surfaces weighted by area, plus objects.
  struct Box {
    float c[3], h[3];
  };
  const Box boxes[] = {{{-1.5f, 1.0f, 2.0f}, {0.6f, 0.5f, 0.6f}},
                       {{1.8f, 0.9f, 3.0f}, {0.8f, 0.6f, 0.4f}},
                       {{0.3f, 1.2f, 1.0f}, {0.3f, 0.3f, 0.3f}}};
  struct Sphere {
    float c[3], r;
  };
  const Sphere spheres[] = {{{0.0f, 0.1f, 2.5f}, 0.6f}, {{-2.5f, 0.6f, 3.8f}, 0.4f}, {{2.6f, -0.2f, 1.2f}, 0.35f}};
  Scene s;
  s.means.reserve(3 * n), s.log_scales.reserve(3 * n), s.quats.reserve(4 * n);
  s.logits.reserve(n), s.sh.reserve(48 * n);
  const float total_area = 2 * (8 * 8) + 2 * (3 * 8) + 2 * (3 * 8) + 12;  // approx
  const float base_scale = 0.55f * std::sqrt(total_area / n);
  for (size_t i = 0; i < n; ++i) {
    float p[3], nrm[3];
    const float pick = U(rng);
    if (pick < 0.55f) {  // room shell: floor, ceiling, walls
      const int face = std::min(int(U(rng) * 6), 5);
      const float a = U(rng), b = U(rng);
      switch (face) {
        case 0: p[0] = -4 + 8 * a, p[1] = 1.5f, p[2] = -3 + 8 * b, nrm[0] = 0, nrm[1] = -1, nrm[2] = 0; break;
        case 1: p[0] = -4 + 8 * a, p[1] = -1.5f, p[2] = -3 + 8 * b, nrm[0] = 0, nrm[1] = 1, nrm[2] = 0; break;
        case 2: p[0] = -4, p[1] = -1.5f + 3 * a, p[2] = -3 + 8 * b, nrm[0] = 1, nrm[1] = 0, nrm[2] = 0; break;
        case 3: p[0] = 4, p[1] = -1.5f + 3 * a, p[2] = -3 + 8 * b, nrm[0] = -1, nrm[1] = 0, nrm[2] = 0; break;
        case 4: p[0] = -4 + 8 * a, p[1] = -1.5f + 3 * b, p[2] = 5, nrm[0] = 0, nrm[1] = 0, nrm[2] = -1; break;
        default: p[0] = -4 + 8 * a, p[1] = -1.5f + 3 * b, p[2] = -3, nrm[0] = 0, nrm[1] = 0, nrm[2] = 1; break;
      }
    } else if (pick < 0.8f) {  // boxes
      const Box& bx = boxes[std::min(int(U(rng) * 3), 2)];
      const int axis = std::min(int(U(rng) * 3), 2);
      const float sign = U(rng) < 0.5f ? -1.f : 1.f;
      for (int k = 0; k < 3; ++k) {
        p[k] = bx.c[k] + bx.h[k] * (k == axis ? sign : 2 * U(rng) - 1);
        nrm[k] = k == axis ? sign : 0;
      }
    } else {  // spheres
      const Sphere& sp = spheres[std::min(int(U(rng) * 3), 2)];
      float d[3] = {N(rng), N(rng), N(rng)};
      const float l = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) + 1e-9f;
      for (int k = 0; k < 3; ++k) nrm[k] = d[k] / l, p[k] = sp.c[k] + sp.r * nrm[k];
    }
    // Surface noise along the normal (a reconstructed surface is not exactly planar).
    const float off = 0.01f * N(rng);
    for (int k = 0; k < 3; ++k) s.means.push_back(p[k] + off * nrm[k]);
    // Tangent frame with a random in-plane angle.
    float t1[3] = {0, 0, 0};
    const int ax = std::abs(nrm[0]) < 0.9f ? 0 : 1;
    float e[3] = {0, 0, 0};
    e[ax] = 1;
    t1[0] = e[1] * nrm[2] - e[2] * nrm[1], t1[1] = e[2] * nrm[0] - e[0] * nrm[2], t1[2] = e[0] * nrm[1] - e[1] * nrm[0];
    float l1 = std::sqrt(t1[0] * t1[0] + t1[1] * t1[1] + t1[2] * t1[2]);
    for (float& v : t1) v /= l1;
    float t2[3] = {nrm[1] * t1[2] - nrm[2] * t1[1], nrm[2] * t1[0] - nrm[0] * t1[2], nrm[0] * t1[1] - nrm[1] * t1[0]};
    const float ang = 6.2831853f * U(rng), ca = std::cos(ang), sa = std::sin(ang);
    float u1[3], u2[3];
    for (int k = 0; k < 3; ++k) u1[k] = ca * t1[k] + sa * t2[k], u2[k] = -sa * t1[k] + ca * t2[k];
    float q[4];
    QuatFromFrame(u1, u2, nrm, q);
    for (float v : q) s.quats.push_back(v);
    const float ls = std::log(base_scale) + 0.6f * N(rng);
    const float aniso = 0.5f * N(rng);
    s.log_scales.push_back(ls + aniso);
    s.log_scales.push_back(ls - aniso);
    s.log_scales.push_back(ls - 2.5f + 0.3f * N(rng));  // thin along the normal
    s.logits.push_back(1.0f + 1.8f * N(rng));
    const float base[3] = {0.3f + 0.5f * U(rng), 0.3f + 0.5f * U(rng), 0.3f + 0.5f * U(rng)};
    for (int k = 0; k < 16; ++k) {
      for (int c = 0; c < 3; ++c) s.sh.push_back(k == 0 ? (base[c] - 0.5f) / 0.2820948f : 0.05f * N(rng));
    }
  }
  return s;
}

Camera MakeCamera(int w, int h) {
  Camera c;
  c.width = w, c.height = h;
  c.fx = c.fy = 0.8f * w;
  c.cx = 0.5f * w, c.cy = 0.5f * h;
  // Camera at (0.3, -0.2, -2.6) looking down +z, slightly yawed: R = rot_y(0.15).
  const float a = 0.15f, ca = std::cos(a), sa = std::sin(a);
  const float R[9] = {ca, 0, -sa, 0, 1, 0, sa, 0, ca};
  std::copy(R, R + 9, c.R);
  const float C[3] = {0.3f, -0.2f, -2.6f};
  for (int i = 0; i < 3; ++i) c.t[i] = -(R[3 * i] * C[0] + R[3 * i + 1] * C[1] + R[3 * i + 2] * C[2]);
  return c;
}

const Scene& SceneOf(size_t n) {
  static Scene s200k = MakeRoomScene(200000, 1);
  static Scene s1m = MakeRoomScene(1000000, 2);
  return n == 200000 ? s200k : s1m;
}

// Measured fp32 FMA peak of all cores (flops/s), via independent FMA chains.
double MeasuredPeakFlops() {
  static double peak = [] {
#if defined(__AVX512F__)
    using V = __m512;
    constexpr int kLanes = 16;
#define SMOKEGS_FMA(a, b, c) _mm512_fmadd_ps(a, b, c)
#define SMOKEGS_SET1(x) _mm512_set1_ps(x)
#define SMOKEGS_ADD(a, b) _mm512_add_ps(a, b)
#define SMOKEGS_LANE0(a) _mm512_reduce_add_ps(a)
#elif defined(__AVX2__)
    using V = __m256;
    constexpr int kLanes = 8;
#define SMOKEGS_FMA(a, b, c) _mm256_fmadd_ps(a, b, c)
#define SMOKEGS_SET1(x) _mm256_set1_ps(x)
#define SMOKEGS_ADD(a, b) _mm256_add_ps(a, b)
#define SMOKEGS_LANE0(a) _mm256_cvtss_f32(a)
#endif
#if defined(__AVX512F__) || defined(__AVX2__)
    const int threads = tbb::this_task_arena::max_concurrency();
    const long iters = 20000000;
    std::vector<float> sink(threads);
    const auto t0 = std::chrono::steady_clock::now();
    tbb::parallel_for(0, threads, [&](int t) {
      V acc[12];
      for (int k = 0; k < 12; ++k) acc[k] = SMOKEGS_SET1(1.0f + k * 1e-3f);
      const V m = SMOKEGS_SET1(0.999999f), a = SMOKEGS_SET1(1e-7f);
      for (long i = 0; i < iters; ++i) {
        for (int k = 0; k < 12; ++k) acc[k] = SMOKEGS_FMA(acc[k], m, a);
      }
      V s = acc[0];
      for (int k = 1; k < 12; ++k) s = SMOKEGS_ADD(s, acc[k]);
      sink[t] = SMOKEGS_LANE0(s);
    });
    const double sec = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    benchmark::DoNotOptimize(sink.data());
    return double(threads) * iters * 12 * kLanes * 2 / sec;
#else
    return 0.0;
#endif
  }();
  return peak;
}

using Clock = std::chrono::steady_clock;
double Ms(Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double, std::milli>(b - a).count(); }
// CPU time of all threads of the process (ms): the work done, independent of how many
// other processes share the cores (TBB's idle spinning is included: pessimistic).
double ProcessCpuMs() {
  timespec ts;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

// Times Project, Bin, Blend (and Backward) of one view and sets BM_Render's counters.
void TimeRender(benchmark::State& state, const GaussianParams& params, const Camera& cam, const RenderOptions& opt,
                bool backward) {
  const int w = cam.width, h = cam.height;
  const bool depth = opt.depth;
  RasterContext ctx;
  GaussianGrads grads;
  std::vector<float> g_rgb(size_t(w) * h * 3), g_alpha(size_t(w) * h), g_depth(size_t(w) * h);
  {
    std::mt19937 rng(3);
    std::uniform_real_distribution<float> U(-1, 1);
    for (float& v : g_rgb) v = U(rng);
    for (float& v : g_alpha) v = 0.1f * U(rng);
    for (float& v : g_depth) v = 0.01f * U(rng);
  }
  const float* d_depth = depth ? g_depth.data() : nullptr;
  // Warm-up (allocations, page faults) outside the timed loop.
  smokegs::splat::Render(params, cam, opt, ctx);
  if (backward) smokegs::splat::Backward(params, cam, opt, ctx, {g_rgb.data(), g_alpha.data(), d_depth}, grads);
  double project = 0, bin = 0, blend = 0, bwd = 0, blend_cpu = 0, fwd_cpu = 0, bwd_cpu = 0;
  for (auto _ : state) {
    const double c0 = ProcessCpuMs();
    const auto t0 = Clock::now();
    smokegs::splat::Project(params, cam, opt, ctx);
    const auto t1 = Clock::now();
    smokegs::splat::Bin(ctx);
    const auto t2 = Clock::now();
    const double c2 = ProcessCpuMs();
    smokegs::splat::Blend(ctx);
    const auto t3 = Clock::now();
    const double c3 = ProcessCpuMs();
    if (backward) smokegs::splat::Backward(params, cam, opt, ctx, {g_rgb.data(), g_alpha.data(), d_depth}, grads);
    const auto t4 = Clock::now();
    const double c4 = ProcessCpuMs();
    blend_cpu += c3 - c2, fwd_cpu += c3 - c0, bwd_cpu += c4 - c3;
    project += Ms(t0, t1), bin += Ms(t1, t2), blend += Ms(t2, t3), bwd += Ms(t3, t4);
    benchmark::DoNotOptimize(ctx.rgb.data());
  }
  const double it = double(state.iterations());
  project /= it, bin /= it, blend /= it, bwd /= it;
  blend_cpu /= it, fwd_cpu /= it, bwd_cpu /= it;
  const double cores = std::thread::hardware_concurrency();
  const double fwd = project + bin + blend;
  state.counters["fwd_ms"] = fwd;
  state.counters["project_ms"] = project;
  state.counters["bin_ms"] = bin;
  state.counters["blend_ms"] = blend;
  state.counters["pairs"] = double(ctx.num_pairs);
  state.counters["visible"] = double(ctx.num_visible);
  state.counters["blend_geval_per_s"] = double(ctx.tile_evals) / (blend * 1e-3);
  state.counters["blend_rowevals_per_s"] = double(ctx.row_evals) / (blend * 1e-3);
  const double peak = MeasuredPeakFlops();
  state.counters["peak_gflops"] = peak * 1e-9;
  state.counters["peak_fraction"] = peak > 0 ? double(ctx.row_evals) * kBlendFlopsPerEval / (blend * 1e-3) / peak : 0.0;
  // Load-independent view: CPU time of the process spread over all cores, i.e. what the
  // wall time would be on otherwise idle cores (if the work scaled perfectly).
  state.counters["fwd_cpu_ms_per_core"] = fwd_cpu / cores;
  state.counters["blend_cpu_ms_per_core"] = blend_cpu / cores;
  state.counters["blend_geval_per_s_cpu"] = double(ctx.tile_evals) / (blend_cpu / cores * 1e-3);
  if (backward) {
    state.counters["bwd_cpu_ms_per_core"] = bwd_cpu / cores;
    state.counters["bwd_fwd_ratio_cpu"] = (fwd_cpu + bwd_cpu) / fwd_cpu;
    state.counters["bwd_ms"] = bwd;
    state.counters["bwd_fwd_ratio"] = (fwd + bwd) / fwd;
  }
}

void BM_Render(benchmark::State& state) {
  const int w = int(state.range(0)), h = int(state.range(1));
  const size_t n = size_t(state.range(2));
  const bool backward = state.range(3) != 0;
  const bool depth = state.range(4) != 0;  // 0: the source trainer's render (no depth map)
  const Scene& scene = SceneOf(n);
  const GaussianParams params = scene.Params();
  RenderOptions opt;
  opt.sh_degree = 3;
  opt.depth = depth;
  TimeRender(state, params, MakeCamera(w, h), opt, backward);
}

void Args(benchmark::internal::Benchmark* b) {
  for (int bwd : {0, 1}) {
    b->Args({1800, 1200, 200000, bwd, 1});
    b->Args({640, 480, 200000, bwd, 1});
    b->Args({1800, 1200, 1000000, bwd, 1});
    b->Args({640, 480, 1000000, bwd, 1});
    b->Args({1800, 1200, 200000, bwd, 0});
  }
  b->ArgNames({"w", "h", "n", "bwd", "depth"});
  b->Unit(benchmark::kMillisecond);
  b->UseRealTime();
  b->MinTime(1.0);
}

BENCHMARK(BM_Render)->Apply(Args);

// BM_Render on a trained model (the footprints and list lengths of a real scene, which the
// synthetic room does not have): SMOKEGS_BENCH_MODEL, a model folder or .ply, and
// SMOKEGS_BENCH_CAMERAS, a scene or camera set whose first test view is rendered. Not
// registered without them.
void BM_RenderTrainedModel(benchmark::State& state, const smokegs::splat::GaussianModel* model, const Camera* cam) {
  RenderOptions opt;
  opt.sh_degree = model->active_sh_degree;
  opt.depth = state.range(1) != 0;
  TimeRender(state, model->Params(), *cam, opt, state.range(0) != 0);
}
const bool kTrainedModelRegistered = [] {
  const char* model_path = std::getenv("SMOKEGS_BENCH_MODEL");
  const char* cameras_path = std::getenv("SMOKEGS_BENCH_CAMERAS");
  if (!model_path || !cameras_path) return false;
  static const smokegs::splat::GaussianModel model = smokegs::splat::ReadModel(model_path);
  static const Camera cam = Camera::FromView(smokegs::LoadCameraSet(cameras_path, "test").at(0));
  benchmark::RegisterBenchmark("BM_RenderTrainedModel", BM_RenderTrainedModel, &model, &cam)
      ->Args({0, 0})
      ->Args({1, 0})
      ->Args({1, 1})
      ->ArgNames({"bwd", "depth"})
      ->Unit(benchmark::kMillisecond)
      ->UseRealTime()
      ->MinTime(1.0);
  return true;
}();

// The trainer's per-step divergence check (GaussianModel::AllFinite, one pass over every
// parameter) at SH degree 3: compare with BM_Render's fwd_ms + bwd_ms at the same n.
void BM_ModelAllFinite(benchmark::State& state) {
  smokegs::splat::GaussianModel m;
  m.max_sh_degree = m.active_sh_degree = 3;
  m.Resize(size_t(state.range(0)));
  for (auto* v : {&m.means, &m.log_scales, &m.quats, &m.opacity_logits, &m.sh}) std::fill(v->begin(), v->end(), 0.5f);
  bool finite = true;
  for (auto _ : state) {
    finite = m.AllFinite();
    benchmark::DoNotOptimize(finite);
  }
  if (!finite) state.SkipWithError("model not finite");
  const double bytes =
      double(m.means.size() + m.log_scales.size() + m.quats.size() + m.opacity_logits.size() + m.sh.size()) *
      sizeof(float);
  state.SetBytesProcessed(int64_t(bytes) * state.iterations());
}
BENCHMARK(BM_ModelAllFinite)->Arg(200000)->Arg(1000000)->Unit(benchmark::kMillisecond)->UseRealTime();

// The training loss's SSIM (forward + analytic backward, as PhotometricLoss calls it) at
// the sizes of the realx3d preset's resolution stages: full, 1/2 and 1/4 of 1800x1200.
void BM_SsimForwardBackward(benchmark::State& state) {
  const int w = int(state.range(0)), h = int(state.range(1));
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(0.f, 1.f);
  std::vector<float> x(size_t(w) * h * 3), y(x.size()), grad(x.size());
  for (size_t i = 0; i < x.size(); ++i) {
    y[i] = u(rng);
    x[i] = 0.8f * y[i] + 0.2f * u(rng);  // a prediction close to its target, as in training
  }
  smokegs::splat::SsimWorkspace ws;
  smokegs::splat::Ssim(x.data(), y.data(), w, h, ws, grad.data(), -0.2f);  // first touch of the buffers
  for (auto _ : state) {
    benchmark::DoNotOptimize(smokegs::splat::Ssim(x.data(), y.data(), w, h, ws, grad.data(), -0.2f));
    benchmark::ClobberMemory();
  }
  state.counters["Mpx_per_s"] = benchmark::Counter(double(w) * h * 1e-6, benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_SsimForwardBackward)
    ->Args({1800, 1200})
    ->Args({900, 600})
    ->Args({450, 300})
    ->ArgNames({"w", "h"})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->MinTime(1.0);

// The medium branch's composite (forward + backward, as the trainer calls it per step):
// a 32^3 grid with a 4^3 drift, 48 depth samples per lattice ray, every 4th pixel, at the
// realx3d preset's resolution stages (airlight_field: --Medium.airlight_field_size, 0: off).
// Compare with BM_SsimForwardBackward at the same size.
void BM_MediumCompositeForwardBackward(benchmark::State& state) {
  const int w = int(state.range(0)), h = int(state.range(1));
  namespace sp = smokegs::splat;
  sp::Camera camera;
  camera.width = w;
  camera.height = h;
  camera.fx = camera.fy = 1.1f * w;
  camera.cx = 0.5f * w;
  camera.cy = 0.5f * h;
  camera.t[2] = 2.f;
  sp::MediumOptions o;
  o.airlight_field_size = int(state.range(2));  // 0: one airlight
  std::vector<float> points;
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(0.f, 1.f);
  for (int i = 0; i < 1000; ++i) points.insert(points.end(), {4 * u(rng) - 2, 3 * u(rng) - 1.5f, 2 * u(rng) + 0.5f});
  sp::MediumGrid grid = sp::InitialMedium({camera}, points, o);
  for (float& r : grid.raw) r = u(rng) - 0.5f;
  for (float& f : grid.airlight_field) f = 0.2f * (u(rng) - 0.5f);
  sp::MediumView view = sp::InitialMediumView(o);
  const size_t n = size_t(w) * h;
  std::vector<float> clean(n * 3), depth(n), composite(n * 3), transmission(n), d_composite(n * 3), d_t(n, 0.f),
      d_clean(n * 3), d_depth(n);
  for (size_t i = 0; i < n * 3; ++i) {
    clean[i] = u(rng);
    d_composite[i] = u(rng) - 0.5f;
  }
  for (float& z : depth) z = 2.5f + u(rng);
  sp::MediumWorkspace ws;
  sp::MediumGrads grads;
  const auto step = [&] {
    sp::MediumCompositeForward(clean.data(), depth.data(), camera, grid, view, o, ws, composite.data(),
                               transmission.data());
    sp::MediumCompositeBackward(clean.data(), depth.data(), camera, grid, view, o, ws, transmission.data(),
                                d_composite.data(), d_t.data(), d_clean.data(), d_depth.data(), grads);
  };
  step();  // the trainer keeps its workspace: time the steady state, not the first touch of its buffers
  for (auto _ : state) {
    step();
    benchmark::ClobberMemory();
  }
  state.counters["Mpx_per_s"] = benchmark::Counter(double(w) * h * 1e-6, benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_MediumCompositeForwardBackward)
    ->Args({1800, 1200, 0})
    ->Args({1800, 1200, 8})
    ->Args({900, 600, 0})
    ->Args({450, 300, 0})
    ->ArgNames({"w", "h", "airlight_field"})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->MinTime(1.0);

}  // namespace

BENCHMARK_MAIN();
