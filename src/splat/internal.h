// Internal helpers of the splat module: the rasterizer's (projection and blend kernels) and
// the losses' fixed-order sums.
#pragma once

#include <bit>
#include <cstdint>

#include <Eigen/Core>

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
// GCC vector of floats (the blend's tile rows) with I / U its int32 / uint32 lanes:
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

// Real SH basis (3DGS sign convention) at unit direction (x, y, z); optionally the
// partial derivatives w.r.t. x, y, z treated as independent. F: float, or a GCC vector of
// floats (the projection backward's lanes).
template <typename F>
void ShBasisOf(int degree, F x, F y, F z, F* Y, F (*dY)[3]) {
  constexpr float kC0 = 0.28209479177387814f;
  constexpr float kC1 = 0.4886025119029199f;
  constexpr float kC2[5] = {1.0925484305920792f, -1.0925484305920792f, 0.31539156525252005f, -1.0925484305920792f,
                            0.5462742152960396f};
  constexpr float kC3[7] = {-0.5900435899266435f, 2.890611442640554f, -0.4570457994644658f, 0.3731763325901154f,
                            -0.4570457994644658f, 1.445305721320277f, -0.5900435899266435f};
  const F zero = F{};
  Y[0] = zero + kC0;
  if (dY) dY[0][0] = dY[0][1] = dY[0][2] = zero;
  if (degree < 1) return;
  Y[1] = -kC1 * y;
  Y[2] = kC1 * z;
  Y[3] = -kC1 * x;
  if (dY) {
    dY[1][0] = zero, dY[1][1] = zero - kC1, dY[1][2] = zero;
    dY[2][0] = zero, dY[2][1] = zero, dY[2][2] = zero + kC1;
    dY[3][0] = zero - kC1, dY[3][1] = zero, dY[3][2] = zero;
  }
  if (degree < 2) return;
  const F xx = x * x, yy = y * y, zz = z * z;
  Y[4] = kC2[0] * x * y;
  Y[5] = kC2[1] * y * z;
  Y[6] = kC2[2] * (2.0f * zz - xx - yy);
  Y[7] = kC2[3] * x * z;
  Y[8] = kC2[4] * (xx - yy);
  if (dY) {
    dY[4][0] = kC2[0] * y, dY[4][1] = kC2[0] * x, dY[4][2] = zero;
    dY[5][0] = zero, dY[5][1] = kC2[1] * z, dY[5][2] = kC2[1] * y;
    dY[6][0] = -2.0f * kC2[2] * x, dY[6][1] = -2.0f * kC2[2] * y, dY[6][2] = 4.0f * kC2[2] * z;
    dY[7][0] = kC2[3] * z, dY[7][1] = zero, dY[7][2] = kC2[3] * x;
    dY[8][0] = 2.0f * kC2[4] * x, dY[8][1] = -2.0f * kC2[4] * y, dY[8][2] = zero;
  }
  if (degree < 3) return;
  Y[9] = kC3[0] * y * (3.0f * xx - yy);
  Y[10] = kC3[1] * x * y * z;
  Y[11] = kC3[2] * y * (4.0f * zz - xx - yy);
  Y[12] = kC3[3] * z * (2.0f * zz - 3.0f * xx - 3.0f * yy);
  Y[13] = kC3[4] * x * (4.0f * zz - xx - yy);
  Y[14] = kC3[5] * z * (xx - yy);
  Y[15] = kC3[6] * x * (xx - 3.0f * yy);
  if (dY) {
    dY[9][0] = 6.0f * kC3[0] * x * y, dY[9][1] = kC3[0] * (3.0f * xx - 3.0f * yy), dY[9][2] = zero;
    dY[10][0] = kC3[1] * y * z, dY[10][1] = kC3[1] * x * z, dY[10][2] = kC3[1] * x * y;
    dY[11][0] = -2.0f * kC3[2] * x * y, dY[11][1] = kC3[2] * (4.0f * zz - xx - 3.0f * yy),
    dY[11][2] = 8.0f * kC3[2] * y * z;
    dY[12][0] = -6.0f * kC3[3] * x * z, dY[12][1] = -6.0f * kC3[3] * y * z,
    dY[12][2] = kC3[3] * (6.0f * zz - 3.0f * xx - 3.0f * yy);
    dY[13][0] = kC3[4] * (4.0f * zz - 3.0f * xx - yy), dY[13][1] = -2.0f * kC3[4] * x * y,
    dY[13][2] = 8.0f * kC3[4] * x * z;
    dY[14][0] = 2.0f * kC3[5] * x * z, dY[14][1] = -2.0f * kC3[5] * y * z, dY[14][2] = kC3[5] * (xx - yy);
    dY[15][0] = kC3[6] * (3.0f * xx - 3.0f * yy), dY[15][1] = -6.0f * kC3[6] * x * y, dY[15][2] = zero;
  }
}

// The camera as the projection uses it (rasterizer.cc's MakeCamData).
struct CamData {
  Eigen::Matrix3f W;
  Eigen::Vector3f t, C;  // C = camera centre
  float lim_x_pos, lim_x_neg, lim_y_pos, lim_y_neg;
};

// A chunk of Gaussians' camera-pose gradient, summed in rank order.
struct PoseAcc {
  double GW[9] = {0};
  double gt[3] = {0};
};

// The projection backward (project_lanes.cc) of up to kProjectLanes Gaussians ids[0..n)
// side by side: their projection recomputed, then the gradients of their means, scales,
// rotations, opacities and SH from the screen-space gradients g[q][lane] (the blend's
// kPairGrads per Gaussian), written into out; the pose gradient added to *pose in lane
// order when pose is not null.
inline constexpr int kProjectLanes = 16;
void ProjectBackwardLanes(const GaussianParams& gp, const uint32_t* ids, int n, const Camera& cam, const CamData& cd,
                          const RenderOptions& opt, const float (*g)[kProjectLanes], GaussianGrads& out, PoseAcc* pose);

// Blend kernels (blend.cc).
void BlendTiles(RasterContext& ctx);
void BackwardTiles(RasterContext& ctx, const OutputGrads& out_grads);

}  // namespace smokegs::splat::internal
