// SSIM of two RGB images with an 11x11 Gaussian window (sigma 1.5), zero padding (the
// INRIA 3DGS training loss: conv2d with padding 5), C1 = 0.01^2, C2 = 0.03^2, averaged
// over pixels and channels, with the analytic gradient w.r.t. the first image.
#pragma once

#include <cstddef>
#include <vector>

namespace smokegs::splat {

// Scratch reused between calls (no allocation after warm-up).
struct SsimWorkspace {
  std::vector<float> planes;     // planar working buffers
  std::vector<double> row_sums;  // per-row SSIM sums (fixed-order reduction)
};

// x, y: [H][W][3] interleaved. Returns mean SSIM. When d_x is non-null it receives
// d(mean SSIM)/dx scaled by `grad_scale` and ADDED to d_x ([H][W][3]). With `weights`
// ([H][W], one per pixel) the mean is of weights * SSIM map (sum / (W H 3), so weights
// whose mean is 1 keep the scale), and its gradient with it.
double Ssim(const float* x, const float* y, int width, int height, SsimWorkspace& ws, float* d_x = nullptr,
            float grad_scale = 1.f, const float* weights = nullptr);

}  // namespace smokegs::splat
