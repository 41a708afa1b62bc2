#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include <gtest/gtest.h>
#include <tbb/task_arena.h>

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

// The threaded, vectorised update is the textbook one, element for element, for any thread
// count (sizes span several of its blocks; rows of 48 with a head of 3, as SH).
TEST(Adam, ThreadedUpdateIsTheScalarFormulaForAnyThreadCount) {
  const size_t rows = 5000, width = 48, head = 3, n = rows * width;
  std::mt19937 rng(3);
  std::normal_distribution<float> normal;
  std::vector<float> start(n), grads0(n), grads1(n);
  for (size_t i = 0; i < n; ++i) {
    start[i] = normal(rng);
    grads0[i] = normal(rng);
    grads1[i] = 0.1f * normal(rng);
  }
  const float lr_head = 0.01f, lr_tail = 0.0005f;
  // Reference: two steps of the formula in double, rounded to float where Adam stores.
  std::vector<float> ref = start, m(n, 0.f), v(n, 0.f);
  for (int step = 1; step <= 2; ++step) {
    const std::vector<float>& g = step == 1 ? grads0 : grads1;
    for (size_t i = 0; i < n; ++i) {
      m[i] = 0.9f * m[i] + 0.1f * g[i];
      v[i] = 0.999f * v[i] + 0.001f * g[i] * g[i];
      const double m_hat = m[i] / (1 - std::pow(0.9, step)), v_hat = v[i] / (1 - std::pow(0.999, step));
      ref[i] -= float((i % width < head ? lr_head : lr_tail) * m_hat / (std::sqrt(v_hat) + 1e-15));
    }
  }
  std::vector<std::vector<float>> results;
  for (int threads : {1, 2, 3}) {
    tbb::task_arena arena(threads);
    std::vector<float> p = start;
    AdamState s;
    arena.execute([&] {
      AdamStepTwoRates(p.data(), grads0.data(), rows, width, head, lr_head, lr_tail, s);
      AdamStepTwoRates(p.data(), grads1.data(), rows, width, head, lr_head, lr_tail, s);
    });
    results.push_back(p);
  }
  EXPECT_EQ(results[0], results[1]);
  EXPECT_EQ(results[0], results[2]);
  double worst = 0;
  for (size_t i = 0; i < n; ++i) worst = std::max(worst, double(std::abs(results[0][i] - ref[i])));
  EXPECT_LT(worst, 1e-6) << "largest difference from the formula";
}

}  // namespace
}  // namespace smokegs::splat
