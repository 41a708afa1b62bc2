#include <cmath>
#include <vector>

#include <gtest/gtest.h>

#include "smokegs/splat/adam.h"

namespace smokegs::splat {
namespace {

TEST(Adam, FirstStepMovesEachParameterByLr) {
  // With bias correction the first step is lr * g / (|g| + eps) = lr * sign(g).
  std::vector<float> p = {1.f, -2.f, 3.f}, g = {0.5f, -10.f, 0.f};
  AdamState s;
  AdamStep(p.data(), g.data(), p.size(), 0.1f, s);
  EXPECT_NEAR(p[0], 0.9f, 1e-6);
  EXPECT_NEAR(p[1], -1.9f, 1e-6);
  EXPECT_FLOAT_EQ(p[2], 3.f);
  EXPECT_EQ(s.step, 1);
}

TEST(Adam, ConvergesOnAQuadratic) {
  // f(p) = sum_i a_i (p_i - c_i)^2, badly conditioned: Adam is scale invariant per coordinate.
  const std::vector<float> a = {1.f, 100.f, 0.01f}, c = {3.f, -1.f, 0.5f};
  std::vector<float> p = {0.f, 0.f, 0.f}, g(3);
  AdamState s;
  const double f0 = [&] {
    double f = 0;
    for (int i = 0; i < 3; ++i) f += a[i] * (p[i] - c[i]) * (p[i] - c[i]);
    return f;
  }();
  for (int it = 0; it < 3000; ++it) {
    for (int i = 0; i < 3; ++i) g[i] = 2 * a[i] * (p[i] - c[i]);
    AdamStep(p.data(), g.data(), 3, 0.01f, s);
  }
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(p[i], c[i], 2e-2) << i;
  double f = 0;
  for (int i = 0; i < 3; ++i) f += a[i] * (p[i] - c[i]) * (p[i] - c[i]);
  EXPECT_LT(f, 1e-3 * f0);
}

TEST(Adam, TwoRatesUseTheHeadRateForTheFirstValues) {
  std::vector<float> p(6, 0.f), g(6, 1.f);
  AdamState s;
  AdamStepTwoRates(p.data(), g.data(), 2, 3, 1, 0.1f, 0.01f, s);
  EXPECT_NEAR(p[0], -0.1f, 1e-6);
  EXPECT_NEAR(p[1], -0.01f, 1e-7);
  EXPECT_NEAR(p[3], -0.1f, 1e-6);
  EXPECT_NEAR(p[5], -0.01f, 1e-7);
}

}  // namespace
}  // namespace smokegs::splat
