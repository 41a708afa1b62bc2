#include "smokegs/refine/exposure.h"

#include <algorithm>
#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "smokegs/io/error.h"
#include "test_util.h"

namespace smokegs::refine {
namespace {

// A textured render-like image: smooth gradients plus blobs, values in [0.05, 0.85].
RgbImage Texture(int w, int h, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> u(0, 1);
  RgbImage img(w, h);
  float phase[3][2];
  for (auto& p : phase) p[0] = 6 * u(rng), p[1] = 6 * u(rng);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      for (int c = 0; c < 3; ++c) {
        const float v = 0.45f + 0.2f * std::sin(0.21f * x + phase[c][0]) * std::cos(0.17f * y + phase[c][1]) +
                        0.2f * (u(rng) - 0.5f);
        img.pixel(x, y)[c] = std::clamp(v, 0.05f, 0.85f);
      }
    }
  }
  return img;
}

// Target = clip(gain * source + bias) + noise, with 5 % of the pixels replaced by unrelated
// values (specular highlights, moving smoke) that the Huber loss must shrug off.
RgbImage Expose(const RgbImage& src, const Exposure& e, double noise_sigma, double outlier_fraction, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> noise(0, float(noise_sigma));
  std::uniform_real_distribution<float> u(0, 1);
  RgbImage out = e.Applied(src);
  for (size_t p = 0; p < out.num_pixels(); ++p) {
    const bool outlier = u(rng) < outlier_fraction;
    for (int c = 0; c < 3; ++c) {
      float& v = out.data[3 * p + c];
      v = outlier ? u(rng) : v + noise(rng);
      v = std::clamp(v, 0.f, 1.f);
    }
  }
  return out;
}

TEST(Exposure, RecoversGainsAndBiasesWithinOnePercent) {
  // Gains over the 0.8 - 1.25 range, biases +-0.05; clipping included (1.25 * 0.85
  // + 0.05 > 1).
  const std::vector<Exposure> cases = {
      {{0.8, 1.0, 1.25}, {0.05, -0.05, 0.0}},
      {{1.25, 0.8, 0.9}, {-0.05, 0.05, 0.03}},
      {{1.1, 1.2, 0.85}, {0.02, -0.03, -0.05}},
  };
  const RgbImage src = Texture(96, 64, 3);
  double worst_gain = 0, worst_bias = 0;
  for (size_t k = 0; k < cases.size(); ++k) {
    const RgbImage target = Expose(src, cases[k], 0.003, 0.05, 100 + k);
    const ExposureFit fit = FitAffineExposure(src, target);
    for (int c = 0; c < 3; ++c) {
      const double ge = std::abs(fit.exposure.gain[c] / cases[k].gain[c] - 1.0);
      const double be = std::abs(fit.exposure.bias[c] - cases[k].bias[c]);
      worst_gain = std::max(worst_gain, ge);
      worst_bias = std::max(worst_bias, be);
      EXPECT_LT(ge, 0.01) << "case " << k << " channel " << c;
      // 1 % of the bias interval [-0.05, 0.05] (width 0.1), absolute.
      EXPECT_LT(be, 1e-3) << "case " << k << " channel " << c;
    }
    EXPECT_LT(fit.final_cost, 0.5 * fit.initial_cost);
    EXPECT_GT(fit.iterations, 0);
  }
  std::printf("exposure: worst gain error %.2e (relative), worst bias error %.2e (absolute)\n", worst_gain, worst_bias);

  // Without the robust loss the 5 % outliers bias the fit visibly.
  ExposureFitOptions plain;
  plain.loss = "none";
  const RgbImage target = Expose(src, cases[0], 0.003, 0.05, 100);
  const ExposureFit naive = FitAffineExposure(src, target, plain);
  double naive_gain = 0;
  for (int c = 0; c < 3; ++c)
    naive_gain = std::max(naive_gain, std::abs(naive.exposure.gain[c] / cases[0].gain[c] - 1.0));
  EXPECT_GT(naive_gain, 3 * worst_gain);
}

TEST(Exposure, DonorAlignmentMatchesTheSource) {
  const RgbImage source = Texture(64, 48, 9);
  // The donor is the same view, rendered 20 % darker with a blue cast.
  Exposure donor_exposure{{0.8, 0.82, 0.9}, {0.0, 0.01, 0.04}};
  const RgbImage donor = donor_exposure.Applied(source);
  const DonorAlignment a = AlignDonorExposure(donor, source);
  double max_diff = 0;
  for (size_t i = 0; i < source.data.size(); ++i) {
    max_diff = std::max(max_diff, double(std::abs(a.aligned.data[i] - source.data[i])));
  }
  EXPECT_LT(max_diff, 1e-4);
  EXPECT_NEAR(a.fit.exposure.gain[0], 1 / 0.8, 1e-4);
}

TEST(Exposure, BadInputIsAnError) {
  const RgbImage src = Texture(32, 32, 1);
  EXPECT_THROW(FitAffineExposure(RgbImage(), src), Error);
  EXPECT_THROW(FitAffineExposure(src, RgbImage(16, 16, 0.5f)), Error);
  EXPECT_ERROR_CONTAINS(FitAffineExposure(RgbImage(32, 32, 0.5f), src, {}, nullptr, "donor_3"), "donor_3", "flat");
  // Fully clipped target: no usable samples.
  EXPECT_THROW(FitAffineExposure(src, RgbImage(32, 32, 1.0f)), Error);
}

TEST(Exposure, TableRoundTrip) {
  test::TempDir dir("refine_exposure");
  std::vector<NamedExposure> rows = {{"a.png", {{1.1, 0.9, 1.0}, {0.01, -0.02, 0.0}}, 2.0, 0.5}, {"b.png", {}, 0, 0}};
  WriteExposureTable(dir / "exposure.json", rows);
  const auto back = ReadExposureTable(dir / "exposure.json");
  ASSERT_EQ(back.size(), 2u);
  EXPECT_EQ(back[0].name, "a.png");
  EXPECT_DOUBLE_EQ(back[0].exposure.gain[1], 0.9);
  EXPECT_DOUBLE_EQ(back[0].exposure.bias[1], -0.02);
  EXPECT_DOUBLE_EQ(back[0].final_cost, 0.5);
  EXPECT_THROW(ReadExposureTable(dir / "missing.json"), Error);
}

}  // namespace
}  // namespace smokegs::refine
