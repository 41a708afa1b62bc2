// Depth supervision for training: L1 between the rendered expected depth and a prior on
// the prior's valid pixels, optionally after a per-image least-squares scale/shift fit
// of the prior to the render (for priors that are only relative), with the gradient
// w.r.t. the rendered depth (including the dependence of the fit on the render).
//
//   L = weight / n * sum_{i valid} | r_i - (s p_i + b) |,
//   (s, b) = argmin sum_{i valid} (s p_i + b - r_i)^2   (or s = 1, b = 0 without the fit).
#pragma once

#include <cstddef>
#include <span>
#include <vector>

namespace smokegs::priors {

struct DepthLossOptions {
  double weight = 1.0;
  bool fit_scale_shift = false;  // the prior is relative (up to an affine map)
  // A pixel is valid when prior > 0, the mask (if any) > 0.5 and rendered is finite.
  void Check() const;
};

struct DepthLossResult {
  double loss = 0;
  size_t num_valid = 0;
  double scale = 1, shift = 0;  // the fit applied to the prior (1, 0 without fit)
  bool fitted = false;          // false also when the fit was degenerate (< 2 distinct priors)
};

// rendered, prior (and mask when non-empty) have one entry per pixel. grad (if not
// null) is resized to rendered.size() and receives dL/d(rendered), 0 on invalid pixels
// (they never enter the fit). With the fit, the residual is e = (I - H) r with the hat
// matrix H of [p, 1], so the gradient is (I - H) sign(e) * weight / n (O(n), no matrix).
// Throws smokegs::Error on mismatched sizes. No valid pixel -> loss 0, zero gradient.
DepthLossResult DepthLoss(std::span<const float> rendered, std::span<const float> prior,
                          std::span<const float> mask, const DepthLossOptions& options,
                          std::vector<float>* grad);

}  // namespace smokegs::priors
