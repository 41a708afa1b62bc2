// Internal helpers of the splat module: the rasterizer's (projection and blend kernels) and
// the losses' fixed-order sums.
#pragma once

#include <bit>
#include <cstdint>

#include "smokegs/splat/rasterizer.h"

namespace smokegs::splat::internal {

// Floats of per-(tile, Gaussian) gradient kept by the backward blend:
// mx, my, conic a, b, c, opacity, r, g, b, z, |mx|, |my|.
inline constexpr int kPairGrads = 12;

// Expected depth = sum w z / max(sum w, kDepthEps).
inline constexpr float kDepthEps = 1e-10f;

// exp(x), x clamped to [-87, +inf) (callers pass x <= 0). Cephes expf: range reduction
// x = k ln2 + r (Cody-Waite two-constant split), |r| <= ln2/2, degree-6 polynomial;
// relative error about 1-2 ulp (<= 3e-7, tested). Written branch-free with integer
// bit tricks so that GCC vectorises it inside the 16-lane pixel loops. F is float, or a
// GCC vector of floats (the forward blend's rows) with I / U its int32 / uint32 lanes:
// the same operations on every lane.
template <typename F, typename I, typename U>
inline F ExpPolyOf(F x) {
  x = x < -87.0f ? F{} - 87.0f : x;
  const float magic = 12582912.0f;  // 1.5 * 2^23: adding rounds to an integer
  const F t = x * 1.44269504088896341f + magic;
  const F kf = t - magic;
  const I ki = std::bit_cast<I>(t) - 0x4B400000;
  F r = x - kf * 0.693359375f;
  r = r - kf * -2.12194440e-4f;
  F p = F{} + 1.9875691500e-4f;
  p = p * r + 1.3981999507e-3f;
  p = p * r + 8.3334519073e-3f;
  p = p * r + 4.1665795894e-2f;
  p = p * r + 1.6666665459e-1f;
  p = p * r + 5.0000001201e-1f;
  p = p * (r * r) + r + 1.0f;
  return std::bit_cast<F>(std::bit_cast<U>(p) + (std::bit_cast<U>(ki) << 23));
}
inline float ExpPoly(float x) { return ExpPolyOf<float, int32_t, uint32_t>(x); }

// Fixed-order pairwise sum of eight double lanes: reductions that must not depend on the
// thread count or the vector width (the SSIM and L1 loss sums).
inline double SumLanes(const double (&v)[8]) {
  return ((v[0] + v[4]) + (v[2] + v[6])) + ((v[1] + v[5]) + (v[3] + v[7]));
}

// Blend kernels (blend.cc).
void BlendTiles(RasterContext& ctx);
void BackwardTiles(RasterContext& ctx, const OutputGrads& out_grads);

}  // namespace smokegs::splat::internal
