#include "smokegs/splat/ssim.h"

#include <cmath>
#include <random>
#include <vector>

#include <gtest/gtest.h>

namespace smokegs::splat {
namespace {

std::vector<float> RandomImage(int w, int h, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0.f, 1.f);
  std::vector<float> v(size_t(w) * h * 3);
  for (float& x : v) x = u(rng);
  return v;
}

TEST(Ssim, IdenticalImagesGiveOne) {
  const int w = 17, h = 13;
  const auto x = RandomImage(w, h, 1);
  SsimWorkspace ws;
  EXPECT_NEAR(Ssim(x.data(), x.data(), w, h, ws), 1.0, 1e-5);
  const auto y = RandomImage(w, h, 2);
  EXPECT_LT(Ssim(x.data(), y.data(), w, h, ws), 0.5);
}

// Direct per-pixel definition with zero padding, in double: checks the separable blur.
// With `weights` ([h][w]) the mean is of weight * SSIM.
double SsimReference(const std::vector<float>& x, const std::vector<float>& y, int w, int h,
                     const std::vector<float>* weights = nullptr) {
  double win[11], sum = 0;
  for (int i = -5; i <= 5; ++i) sum += win[i + 5] = std::exp(-(i * i) / 4.5);
  for (double& v : win) v /= sum;
  const double c1 = 1e-4, c2 = 9e-4;
  double total = 0;
  for (int c = 0; c < 3; ++c)
    for (int py = 0; py < h; ++py)
      for (int px = 0; px < w; ++px) {
        double mx = 0, my = 0, xx = 0, yy = 0, xy = 0;
        for (int dy = -5; dy <= 5; ++dy)
          for (int dx = -5; dx <= 5; ++dx) {
            const int qx = px + dx, qy = py + dy;
            if (qx < 0 || qy < 0 || qx >= w || qy >= h) continue;
            const double g = win[dx + 5] * win[dy + 5];
            const double a = x[(size_t(qy) * w + qx) * 3 + c], b = y[(size_t(qy) * w + qx) * 3 + c];
            mx += g * a;
            my += g * b;
            xx += g * a * a;
            yy += g * b * b;
            xy += g * a * b;
          }
        const double sx = xx - mx * mx, sy = yy - my * my, sxy = xy - mx * my;
        const double weight = weights ? (*weights)[size_t(py) * w + px] : 1.0;
        total += weight * (2 * mx * my + c1) * (2 * sxy + c2) / ((mx * mx + my * my + c1) * (sx + sy + c2));
      }
  return total / (3.0 * w * h);
}

// x correlated with y (x = mix * y + (1 - mix) * noise) so the SSIM is in a typical
// training range.
struct ImagePair {
  std::vector<float> x, y;
};
ImagePair CorrelatedPair(int w, int h, uint32_t seed, float mix) {
  ImagePair p{RandomImage(w, h, seed), RandomImage(w, h, seed + 1)};
  for (size_t i = 0; i < p.x.size(); ++i) p.x[i] = mix * p.y[i] + (1 - mix) * p.x[i];
  return p;
}

// Central difference of the direct definition w.r.t. element i of x.
double FiniteDifference(const std::vector<float>& x, const std::vector<float>& y, int w, int h, size_t i,
                        const std::vector<float>* weights = nullptr) {
  const double eps = 1e-3;
  std::vector<float> xp = x, xm = x;
  xp[i] += eps;
  xm[i] -= eps;
  return (SsimReference(xp, y, w, h, weights) - SsimReference(xm, y, w, h, weights)) / (2 * eps);
}

TEST(Ssim, MatchesDirectDefinition) {
  const int w = 14, h = 9;
  const auto x = RandomImage(w, h, 3), y = RandomImage(w, h, 4);
  SsimWorkspace ws;
  EXPECT_NEAR(Ssim(x.data(), y.data(), w, h, ws), SsimReference(x, y, w, h), 2e-6);
}

TEST(Ssim, BackwardMatchesFiniteDifferences) {
  const int w = 16, h = 12;
  const auto [x, y] = CorrelatedPair(w, h, 5, 0.7f);
  SsimWorkspace ws;
  std::vector<float> grad(x.size(), 0.f);
  const float scale = 2.5f;
  Ssim(x.data(), y.data(), w, h, ws, grad.data(), scale);
  std::mt19937 rng(7);
  for (int trial = 0; trial < 40; ++trial) {
    const size_t i = rng() % x.size();
    const double fd = scale * FiniteDifference(x, y, w, h, i);
    EXPECT_NEAR(grad[i], fd, 2e-3 * std::abs(fd) + 2e-6) << "element " << i;
  }
  // The gradient accumulates into d_x.
  std::vector<float> twice = grad;
  Ssim(x.data(), y.data(), w, h, ws, twice.data(), scale);
  for (size_t i = 0; i < x.size(); i += 37) EXPECT_NEAR(twice[i], 2 * grad[i], 1e-6 + 1e-5 * std::abs(grad[i]));
}

// Taller than one band of rows (the blur streams bands of 64 rows with a halo): the value
// and the gradient near the band edges still match the direct definition.
TEST(Ssim, BandEdgesMatchDirectDefinition) {
  const int w = 21, h = 150;
  const auto [x, y] = CorrelatedPair(w, h, 8, 0.6f);
  SsimWorkspace ws;
  std::vector<float> grad(x.size(), 0.f);
  EXPECT_NEAR(Ssim(x.data(), y.data(), w, h, ws, grad.data(), 1.f), SsimReference(x, y, w, h), 2e-6);
  for (int row : {0, 58, 63, 64, 69, 127, 128, 149}) {
    for (int c : {0, 2}) {
      const size_t i = (size_t(row) * w + 10) * 3 + c;
      const double fd = FiniteDifference(x, y, w, h, i);
      EXPECT_NEAR(grad[i], fd, 2e-3 * std::abs(fd) + 2e-7) << "row " << row << " channel " << c;
    }
  }
  // The value alone (no backward) is the same.
  SsimWorkspace fresh;
  EXPECT_EQ(Ssim(x.data(), y.data(), w, h, fresh), Ssim(x.data(), y.data(), w, h, ws, grad.data(), 1.f));
}

// Per-pixel weights (the source's transmission weighting): the value is the weighted mean
// of the SSIM map, the gradient matches its central differences, and weights of 1 change
// nothing, bit for bit.
TEST(Ssim, WeightedMatchesDirectDefinitionAndFiniteDifferences) {
  const int w = 16, h = 12;
  const auto [x, y] = CorrelatedPair(w, h, 9, 0.7f);
  std::vector<float> weights(size_t(w) * h);
  std::mt19937 rng(10);
  std::uniform_real_distribution<float> u(0.f, 2.f);
  for (float& v : weights) v = u(rng);
  SsimWorkspace ws;
  std::vector<float> grad(x.size(), 0.f);
  const float scale = -0.2f;
  const double value = Ssim(x.data(), y.data(), w, h, ws, grad.data(), scale, weights.data());
  EXPECT_NEAR(value, SsimReference(x, y, w, h, &weights), 2e-6);
  EXPECT_GT(std::abs(value - SsimReference(x, y, w, h)), 1e-3);  // the weights do change it
  for (int trial = 0; trial < 40; ++trial) {
    const size_t i = rng() % x.size();
    const double fd = scale * FiniteDifference(x, y, w, h, i, &weights);
    EXPECT_NEAR(grad[i], fd, 2e-3 * std::abs(fd) + 2e-6) << "element " << i;
  }
  const std::vector<float> ones(size_t(w) * h, 1.f);
  std::vector<float> plain(x.size(), 0.f), unit(x.size(), 0.f);
  EXPECT_EQ(Ssim(x.data(), y.data(), w, h, ws, plain.data(), scale),
            Ssim(x.data(), y.data(), w, h, ws, unit.data(), scale, ones.data()));
  EXPECT_EQ(plain, unit);
}

}  // namespace
}  // namespace smokegs::splat
