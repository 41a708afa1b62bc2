// Central differences of a loss in one float parameter, and the tolerance the medium's
// gradient tests compare analytic gradients with (medium_test.cc, medium_gaussian_test.cc).
#pragma once

#include <cmath>
#include <functional>
#include <string>

#include <gtest/gtest.h>

namespace smokegs::splat {

// (loss(x + eps) - loss(x - eps)) / (2 eps); x is restored.
inline double Central(const std::function<double()>& loss, float& x, float eps) {
  const float keep = x;
  x = keep + eps;
  const double up = loss();
  x = keep - eps;
  const double down = loss();
  x = keep;
  return (up - down) / (2.0 * double(eps));
}

inline void ExpectGradNear(double analytic, double numeric, const std::string& what) {
  EXPECT_NEAR(analytic, numeric, 3e-3 + 1e-2 * std::abs(numeric)) << what;
}

}  // namespace smokegs::splat
