// Ray casting depth priors: one 1800x1200 view (2.16 M pixel-centre rays) against 500k
// random anisotropic ellipsoids (the size of a trained 3DGS model), and the BVH build.
//   smokegs_priors_bench [--benchmark_filter=...]
#include <random>

#include <benchmark/benchmark.h>

#include "smokegs/priors/depth_prior.h"

namespace smokegs::priors {
namespace {

// Ellipsoids in a 10 x 6 x 10 m box in front of the camera, sigmas ~ the mean spacing.
Ellipsoids RandomEllipsoids(size_t n, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> u(0.f, 1.f);
  std::normal_distribution<float> g(0.f, 1.f);
  const float spacing = std::cbrt(10.f * 6.f * 10.f / float(n));
  Ellipsoids e;
  for (size_t i = 0; i < n; ++i) {
    e.centres.emplace_back(-5.f + 10.f * u(rng), -3.f + 6.f * u(rng), 2.f + 10.f * u(rng));
    e.rotations.push_back(Eigen::Quaternionf(g(rng), g(rng), g(rng), g(rng)).normalized());
    e.scales.emplace_back(spacing * (0.2f + 0.8f * u(rng)), spacing * (0.2f + 0.8f * u(rng)),
                          spacing * (0.05f + 0.2f * u(rng)));
    e.source.push_back(i);
  }
  return e;
}

View BenchView() {
  View v;
  v.name = "bench.png";
  v.camera = {1800, 1200, 1500.0, 1500.0, 900.0, 600.0};
  return v;
}

void BM_CastDepth_1800x1200_500kEllipsoids(benchmark::State& state) {
  static const DepthCaster caster = DepthCaster::FromEllipsoids(RandomEllipsoids(500000, 1));
  const View view = BenchView();
  size_t hits = 0;
  for (auto _ : state) {
    const FloatImage depth = caster.CastDepth(view);
    hits = 0;
    for (float d : depth.data) hits += d > 0.f;
    benchmark::DoNotOptimize(hits);
  }
  state.counters["rays/s"] = benchmark::Counter(double(state.iterations()) * 1800 * 1200, benchmark::Counter::kIsRate);
  state.counters["hit_fraction"] = double(hits) / (1800.0 * 1200.0);
}
BENCHMARK(BM_CastDepth_1800x1200_500kEllipsoids)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(2.0);

void BM_BuildBvh_500kEllipsoids(benchmark::State& state) {
  const Ellipsoids e = RandomEllipsoids(500000, 1);
  for (auto _ : state) {
    DepthCaster caster = DepthCaster::FromEllipsoids(e);
    benchmark::DoNotOptimize(caster.num_primitives());
  }
}
BENCHMARK(BM_BuildBvh_500kEllipsoids)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(1.0);

}  // namespace
}  // namespace smokegs::priors

BENCHMARK_MAIN();
