// Dehaze speed on one 1800x1200 frame (the method's defaults), single-threaded, plus the
// pieces and the guided-filter choice: our fused box-filter version vs OpenCV contrib's
// cv::ximgproc::guidedFilter with OpenCV limited to one thread.
//   scripts/bench_dehaze.sh builds and runs this and prints the figures.
#include <benchmark/benchmark.h>
#include <opencv2/core.hpp>

#include <random>

#include "smokegs/dehaze/dark_channel.h"
#include "smokegs/dehaze/filters.h"

namespace smokegs::dehaze {
namespace {

constexpr int kWidth = 1800, kHeight = 1200;

// A hazy-looking frame: smooth colour gradients, block texture, and haze growing upward.
const RgbImage& Frame() {
  static const RgbImage frame = [] {
    RgbImage image(kWidth, kHeight);
    std::mt19937 rng(3);
    std::uniform_real_distribution<float> u(0.f, 1.f);
    const int bw = kWidth / 8 + 1, bh = kHeight / 8 + 1;
    std::vector<float> tex(size_t(bw) * bh * 3);
    for (float& v : tex) v = u(rng);
    const float A[3] = {0.85f, 0.88f, 0.9f};
    for (int y = 0; y < kHeight; ++y) {
      const float t = 0.1f + 0.8f * float(y) / kHeight;
      for (int x = 0; x < kWidth; ++x) {
        float* p = image.pixel(x, y);
        const float* b = &tex[(size_t(y / 8) * bw + x / 8) * 3];
        for (int c = 0; c < 3; ++c) p[c] = b[c] * t + A[c] * (1.f - t);
      }
    }
    return image;
  }();
  return frame;
}

void SetSingleThread() { cv::setNumThreads(1); }

void BM_DehazeDefaults1800x1200(benchmark::State& state) {
  SetSingleThread();
  const RgbImage& frame = Frame();
  const DehazeOptions options;
  for (auto _ : state) {
    DehazeResult r = Dehaze(frame, options);
    benchmark::DoNotOptimize(r.J.data.data());
  }
  state.SetItemsProcessed(state.iterations() * int64_t(frame.num_pixels()));
}
BENCHMARK(BM_DehazeDefaults1800x1200)->Unit(benchmark::kMillisecond)->UseRealTime();

// The CLI's steady state: result and workspace buffers reused from frame to frame, so
// this excludes the first-touch page faults of ~60 MB of fresh buffers per frame that
// BM_DehazeDefaults1800x1200 pays.
void BM_DehazeIntoReused1800x1200(benchmark::State& state) {
  SetSingleThread();
  const RgbImage& frame = Frame();
  const DehazeOptions options;
  DehazeResult result;
  DehazeWorkspace workspace;
  DehazeInto(frame, options, &result, &workspace);
  for (auto _ : state) {
    DehazeInto(frame, options, &result, &workspace);
    benchmark::DoNotOptimize(result.J.data.data());
  }
  state.SetItemsProcessed(state.iterations() * int64_t(frame.num_pixels()));
}
BENCHMARK(BM_DehazeIntoReused1800x1200)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_DarkChannel15(benchmark::State& state) {
  const RgbImage& frame = Frame();
  for (auto _ : state) {
    FloatImage d = DarkChannel(frame, 15);
    benchmark::DoNotOptimize(d.data.data());
  }
}
BENCHMARK(BM_DarkChannel15)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_Airlight(benchmark::State& state) {
  const RgbImage& frame = Frame();
  const FloatImage dark = DarkChannel(frame, 15);
  const DehazeOptions options;
  for (auto _ : state) benchmark::DoNotOptimize(EstimateAirlight(frame, dark, options));
}
BENCHMARK(BM_Airlight)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_GuidedFilterOwn_r61(benchmark::State& state) {
  const RgbImage& frame = Frame();
  const FloatImage grey = GreyFromRgb(frame);
  const DehazeOptions options;
  const FloatImage raw = EstimateTransmission(frame, {0.85f, 0.88f, 0.9f}, options);
  for (auto _ : state) {
    FloatImage q = GuidedFilter(grey, raw, CenteredWindow(61), 1e-3);
    benchmark::DoNotOptimize(q.data.data());
  }
}
BENCHMARK(BM_GuidedFilterOwn_r61)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_GuidedFilterXimgproc_r61(benchmark::State& state) {
  SetSingleThread();
  const RgbImage& frame = Frame();
  const FloatImage grey = GreyFromRgb(frame);
  const DehazeOptions options;
  const FloatImage raw = EstimateTransmission(frame, {0.85f, 0.88f, 0.9f}, options);
  for (auto _ : state) {
    FloatImage q = GuidedFilterOpenCv(grey, raw, 61, 1e-3);
    benchmark::DoNotOptimize(q.data.data());
  }
}
BENCHMARK(BM_GuidedFilterXimgproc_r61)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_RecoverAndGamma(benchmark::State& state) {
  const RgbImage& frame = Frame();
  const FloatImage t0(kWidth, kHeight, 0.5f);
  for (auto _ : state) {
    FloatImage t = t0;
    RgbImage J = RecoverRadiance(frame, &t, {0.85f, 0.88f, 0.9f}, 0.1, 0.5);
    benchmark::DoNotOptimize(J.data.data());
  }
}
BENCHMARK(BM_RecoverAndGamma)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace smokegs::dehaze

BENCHMARK_MAIN();
