#include "smokegs/io/geometric_mean.h"

#include <cmath>

#include <gtest/gtest.h>

#include "smokegs/io/error.h"

namespace smokegs {
namespace {

TEST(GeometricMean, KnownInputs) {
  RgbImage a(2, 1), b(2, 1), c(2, 1);
  a.data = {0.1f, 0.25f, 0.0f, 1.0f, 0.5f, 0.9f};
  b.data = {0.2f, 1.00f, 1.0f, 1.0f, 0.5f, 0.9f};
  c.data = {0.4f, 0.0625f, 1.0f, 1.0f, 0.5f, 0.1f};
  const RgbImage m = GeometricMean({&a, &b, &c});
  EXPECT_NEAR(m.data[0], 0.2f, 1e-6);                            // cbrt(0.1*0.2*0.4)
  EXPECT_NEAR(m.data[1], 0.25f, 1e-6);                           // cbrt(0.25*1*0.0625)
  EXPECT_NEAR(m.data[2], std::cbrt(kGeometricMeanFloor), 1e-7);  // zero floored
  EXPECT_NEAR(m.data[3], 1.0f, 1e-6);
  EXPECT_NEAR(m.data[4], 0.5f, 1e-6);
  EXPECT_NEAR(m.data[5], std::cbrt(0.9 * 0.9 * 0.1), 1e-6);
  // Two images: sqrt.
  const RgbImage m2 = GeometricMean({&a, &b});
  EXPECT_NEAR(m2.data[1], 0.5f, 1e-6);
  // A single image is itself (above the floor).
  const RgbImage m1 = GeometricMean({&a});
  EXPECT_NEAR(m1.data[0], 0.1f, 1e-6);
  // A given floor.
  const RgbImage floored = GeometricMean({&a, &b}, 1e-4f);
  EXPECT_NEAR(floored.data[2], std::sqrt(1e-4), 1e-6);
}

TEST(GeometricMean, RejectsBadInput) {
  RgbImage a(2, 2), b(3, 2);
  EXPECT_THROW(GeometricMean({&a, &b}), Error);
  EXPECT_THROW(GeometricMean({}), Error);
  EXPECT_THROW(GeometricMean({&a}, 0.f), Error);
}

}  // namespace
}  // namespace smokegs
