// Ray casting depth priors: one 1800x1200 view (2.16 M pixel-centre rays) against 500k
// random anisotropic ellipsoids (the size of a trained 3DGS model) or a 524k-triangle
// height field, and the BVH build. BM_Pinhole_* trace the same view through
// glue::EmbreeScene::IntersectPinhole with each ray packing (single rays, packets of
// 4/8/16, streams), to choose glue::kDefaultPacking.
//   smokegs_priors_bench [--benchmark_filter=...]
#include <cmath>
#include <random>

#include <benchmark/benchmark.h>

#include "smokegs/priors/depth_prior.h"
#include "third_party_glue/embree/embree_scene.h"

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

// A 512 x 512-quad height field (524k triangles) filling the view: a wavy floor 2-5 m
// in front of the camera, so every ray hits at grazing-to-frontal angles.
TriangleMesh HeightField(int n) {
  TriangleMesh mesh;
  for (int j = 0; j <= n; ++j) {
    for (int i = 0; i <= n; ++i) {
      const float x = -4.f + 8.f * float(i) / float(n), y = -3.f + 6.f * float(j) / float(n);
      const float z = 3.5f + 0.3f * std::sin(3.f * x) * std::cos(2.f * y) + 0.25f * y;
      mesh.vertices.emplace_back(x, y, z);
    }
  }
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < n; ++i) {
      const int a = j * (n + 1) + i, b = a + 1, c = a + n + 1, d = c + 1;
      mesh.triangles.emplace_back(a, b, d);
      mesh.triangles.emplace_back(a, d, c);
    }
  }
  return mesh;
}

View BenchView() {
  View v;
  v.name = "bench.png";
  v.camera = {1800, 1200, 1500.0, 1500.0, 900.0, 600.0};
  return v;
}

// One 1800x1200 frame per iteration; reports rays/s and the fraction of pixels hit.
void CastDepthFrames(benchmark::State& state, const DepthCaster& caster) {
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

void BM_CastDepth_1800x1200_500kEllipsoids(benchmark::State& state) {
  static const DepthCaster caster = DepthCaster::FromEllipsoids(RandomEllipsoids(500000, 1));
  CastDepthFrames(state, caster);
}
BENCHMARK(BM_CastDepth_1800x1200_500kEllipsoids)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(2.0);

void BM_CastDepth_1800x1200_524kTriangleMesh(benchmark::State& state) {
  static const DepthCaster caster = DepthCaster::FromMesh(HeightField(512));
  CastDepthFrames(state, caster);
}
BENCHMARK(BM_CastDepth_1800x1200_524kTriangleMesh)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(2.0);

// The same 1800x1200 view straight through the Embree adapter, per ray packing
// (argument: 0 single rays, 1/2/3 packets of 4/8/16, 4 streams of 8x8).
template <bool kMesh>
void BM_Pinhole_1800x1200(benchmark::State& state) {
  static const glue::EmbreeScene* scene = [] {
    auto* s = new glue::EmbreeScene;
    if (kMesh) {
      const TriangleMesh mesh = HeightField(512);
      s->AddTriangleMesh(mesh.vertices, mesh.triangles);
    } else {
      const Ellipsoids e = RandomEllipsoids(500000, 1);
      s->AddEllipsoids(e.centres, e.rotations, e.scales);
    }
    s->Commit();
    return s;
  }();
  const View view = BenchView();
  glue::PinholeRays rays;
  rays.fx = view.camera.fx;
  rays.fy = view.camera.fy;
  rays.cx = view.camera.cx;
  rays.cy = view.camera.cy;
  rays.width = view.camera.width;
  rays.height = view.camera.height;
  const auto packing = glue::RayPacking(state.range(0));
  std::vector<float> t(size_t(rays.width) * rays.height);
  for (auto _ : state) {
    scene->IntersectPinhole(rays, 0, rays.height, t, packing);
    benchmark::DoNotOptimize(t.data());
  }
  size_t hits = 0;
  for (float v : t) hits += std::isfinite(v);
  state.counters["rays/s"] = benchmark::Counter(double(state.iterations()) * t.size(), benchmark::Counter::kIsRate);
  state.counters["hit_fraction"] = double(hits) / double(t.size());
}
BENCHMARK(BM_Pinhole_1800x1200<false>)
    ->Name("BM_Pinhole_1800x1200_500kEllipsoids")
    ->DenseRange(0, 4)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->MinTime(1.0);
BENCHMARK(BM_Pinhole_1800x1200<true>)
    ->Name("BM_Pinhole_1800x1200_524kTriangleMesh")
    ->DenseRange(0, 4)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->MinTime(1.0);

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
