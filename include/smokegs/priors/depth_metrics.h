// Depth error statistics (the usual monocular-depth metrics) between a predicted and a
// reference depth: AbsRel = mean |p - g| / g, RMSE = sqrt(mean (p - g)^2),
// delta1 = fraction with max(p / g, g / p) < 1.25. Pairs with p <= 0 or g <= 0 (or
// non-finite) are not counted.
#pragma once

#include <cstddef>
#include <vector>

#include "smokegs/io/image.h"
#include "smokegs/priors/sparse_depth.h"

namespace smokegs::priors {

struct DepthErrorStats {
  size_t count = 0;
  double abs_rel = 0, rmse = 0, delta1 = 0;  // 0 when count == 0
};

class DepthErrorAccumulator {
 public:
  void Add(double predicted, double reference);  // ignored unless both > 0 and finite
  void Merge(const DepthErrorAccumulator& other);
  DepthErrorStats Stats() const;
  size_t count() const { return count_; }

 private:
  size_t count_ = 0;
  double sum_abs_rel_ = 0, sum_sq_ = 0;
  size_t delta1_ = 0;
};

// Dense maps of the same size; throws Error when the sizes differ.
DepthErrorAccumulator CompareDepthMaps(const FloatImage& predicted, const FloatImage& reference);
// Predicted map sampled at each sample's pixel floor(u), floor(v).
DepthErrorAccumulator CompareDepthAtSamples(const FloatImage& predicted, const std::vector<DepthSample>& samples);

}  // namespace smokegs::priors
