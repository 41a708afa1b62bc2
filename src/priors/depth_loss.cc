#include "smokegs/priors/depth_loss.h"

#include <cmath>
#include <string>

#include "smokegs/io/error.h"

namespace smokegs::priors {

void DepthLossOptions::Check() const {
  if (!(weight >= 0) || !std::isfinite(weight)) throw Error("depth loss weight must be >= 0");
}

DepthLossResult DepthLoss(std::span<const float> rendered, std::span<const float> prior,
                          std::span<const float> mask, const DepthLossOptions& options,
                          std::vector<float>* grad) {
  options.Check();
  const size_t n = rendered.size();
  if (prior.size() != n || (!mask.empty() && mask.size() != n)) {
    throw Error("depth loss: rendered has " + std::to_string(n) + " pixels, prior " +
                std::to_string(prior.size()) + ", mask " + std::to_string(mask.size()));
  }
  auto valid = [&](size_t i) {
    return prior[i] > 0.f && std::isfinite(prior[i]) && std::isfinite(rendered[i]) &&
           (mask.empty() || mask[i] > 0.5f);
  };
  if (grad) grad->assign(n, 0.f);
  DepthLossResult result;
  // Normal equations of min sum (s p + b - r)^2 over valid pixels (double accumulation).
  double spp = 0, sp = 0, spr = 0, sr = 0;
  size_t m = 0;
  for (size_t i = 0; i < n; ++i) {
    if (!valid(i)) continue;
    ++m;
    const double p = prior[i], r = rendered[i];
    spp += p * p;
    sp += p;
    spr += p * r;
    sr += r;
  }
  result.num_valid = m;
  if (m == 0) return result;
  const double det = double(m) * spp - sp * sp;
  double s = 1, b = 0;
  // Degenerate when the valid priors are (numerically) constant: keep the identity map.
  if (options.fit_scale_shift && m >= 2 && det > 1e-12 * double(m) * spp) {
    s = (double(m) * spr - sp * sr) / det;
    b = (spp * sr - sp * spr) / det;
    result.fitted = true;
  }
  result.scale = s;
  result.shift = b;
  const double w = options.weight / double(m);
  double loss = 0;
  double gp = 0, g1 = 0;  // A^T g with A = [p, 1], g = dL/de
  for (size_t i = 0; i < n; ++i) {
    if (!valid(i)) continue;
    const double e = double(rendered[i]) - (s * prior[i] + b);
    loss += std::abs(e);
    const double g = e > 0 ? w : (e < 0 ? -w : 0.0);
    if (grad) (*grad)[i] = float(g);
    gp += g * prior[i];
    g1 += g;
  }
  result.loss = loss * w;
  if (grad && result.fitted) {
    // e = (I - H) r with the hat matrix H = A (A^T A)^-1 A^T, so dL/dr = (I - H) g.
    // (A^T A)^-1 A^T g = [c_s, c_b]:
    const double cs = (double(m) * gp - sp * g1) / det;
    const double cb = (spp * g1 - sp * gp) / det;
    for (size_t i = 0; i < n; ++i) {
      if (!valid(i)) continue;
      (*grad)[i] = float(double((*grad)[i]) - (cs * prior[i] + cb));
    }
  }
  return result;
}

}  // namespace smokegs::priors
