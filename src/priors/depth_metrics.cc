#include "smokegs/priors/depth_metrics.h"

#include <cmath>
#include <string>

#include "smokegs/io/error.h"

namespace smokegs::priors {

void DepthErrorAccumulator::Add(double p, double g) {
  if (!(p > 0) || !(g > 0) || !std::isfinite(p) || !std::isfinite(g)) return;
  ++count_;
  const double e = p - g;
  sum_abs_rel_ += std::abs(e) / g;
  sum_sq_ += e * e;
  if (std::max(p / g, g / p) < 1.25) ++delta1_;
}

void DepthErrorAccumulator::Merge(const DepthErrorAccumulator& o) {
  count_ += o.count_;
  sum_abs_rel_ += o.sum_abs_rel_;
  sum_sq_ += o.sum_sq_;
  delta1_ += o.delta1_;
}

DepthErrorStats DepthErrorAccumulator::Stats() const {
  DepthErrorStats s;
  s.count = count_;
  if (count_ == 0) return s;
  s.abs_rel = sum_abs_rel_ / double(count_);
  s.rmse = std::sqrt(sum_sq_ / double(count_));
  s.delta1 = double(delta1_) / double(count_);
  return s;
}

DepthErrorAccumulator CompareDepthMaps(const FloatImage& predicted, const FloatImage& reference) {
  if (predicted.width != reference.width || predicted.height != reference.height) {
    throw Error("depth comparison: predicted " + std::to_string(predicted.width) + "x" +
                std::to_string(predicted.height) + " vs reference " + std::to_string(reference.width) + "x" +
                std::to_string(reference.height));
  }
  DepthErrorAccumulator acc;
  for (size_t i = 0; i < predicted.data.size(); ++i) acc.Add(predicted.data[i], reference.data[i]);
  return acc;
}

DepthErrorAccumulator CompareDepthAtSamples(const FloatImage& predicted, const std::vector<DepthSample>& samples) {
  DepthErrorAccumulator acc;
  for (const DepthSample& s : samples) {
    const int x = static_cast<int>(std::floor(s.u));
    const int y = static_cast<int>(std::floor(s.v));
    if (x < 0 || y < 0 || x >= predicted.width || y >= predicted.height) continue;
    acc.Add(predicted.at(x, y), s.z);
  }
  return acc;
}

}  // namespace smokegs::priors
