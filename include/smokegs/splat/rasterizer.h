// A tiled, threaded, exact CPU rasterizer for 3D Gaussian splats with a full backward
// pass (gsplat-style explicit API: Project -> Bin -> Blend, then Backward).
//
// Conventions
//  - Camera: x_cam = R * x_world + t (COLMAP/OpenCV, looks down +z, x right, y down).
//    A camera-space point projects to u = fx * x/z + cx, v = fy * y/z + cy in COLMAP's
//    continuous image coordinates (top-left image corner is (0,0)); pixel (px, py) is
//    the unit square whose centre is (px + 0.5, py + 0.5). Every per-pixel quantity is
//    evaluated at that centre.
//  - A Gaussian contributes to a pixel iff, at the pixel centre, its Mahalanobis
//    distance is <= sigma_cutoff (3 sigma), alpha = min(max_alpha, o * exp(power)) >=
//    min_alpha and the pixel has not terminated. A pixel terminates just before the
//    first Gaussian that would bring its transmittance below min_transmittance (that
//    Gaussian is not applied; the 3DGS rule). This makes the image independent of the
//    tiling: tiles are an acceleration structure only (tiles are culled with the exact
//    ellipse, so the result equals a naive per-pixel renderer).
//  - Gaussians are composited front to back in view depth z; ties by Gaussian index.
//  - Outputs: rgb = sum_i c_i w_i + T_final * background, w_i = alpha_i * T_i;
//    alpha = 1 - T_final; depth = sum_i w_i z_i / max(sum_i w_i, 1e-10) (0 where nothing
//    was hit; the weight sum is accumulated directly, not as 1 - T_final).
//
// Usage per training iteration (one RasterContext per thread/view stream, reused):
//   splat::Render(params, camera, options, ctx);     // = Project + Bin + Blend
//   ... loss on ctx.rgb / ctx.alpha / ctx.depth, dL/d(outputs) ...
//   splat::Backward(params, camera, options, ctx, {d_rgb, d_alpha, d_depth}, grads);
// Backward must be called with the same params/camera/options as the last Render on ctx.
// All buffers are reused: after warm-up no allocation happens unless sizes grow.
// Results (forward and backward) are bit-identical for any number of TBB threads.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "smokegs/io/view.h"

namespace smokegs::splat {

inline constexpr int kTileSize = 16;

// Plain pinhole camera (floats: this is what the hot path uses).
struct Camera {
  int width = 0;
  int height = 0;
  float fx = 0, fy = 0, cx = 0, cy = 0;
  float R[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};  // world -> camera rotation, row-major
  float t[3] = {0, 0, 0};                    // world -> camera translation
  static Camera FromView(const View& view);
  void Check() const;  // throws smokegs::Error on a non-positive size/focal or non-finite value
};

// Non-owning views of the per-Gaussian parameters (N = count). Layouts are row-major.
struct GaussianParams {
  size_t count = 0;
  const float* means = nullptr;           // [N][3] world position
  const float* log_scales = nullptr;      // [N][3] log of the axis standard deviations
  const float* quats = nullptr;           // [N][4] (w, x, y, z), normalised inside
  const float* opacity_logits = nullptr;  // [N]    opacity = sigmoid(logit)
  const float* sh = nullptr;              // [N][sh_stride][3] SH coefficients (RGB)
  int sh_stride = 16;                     // coefficients per channel stored: 1, 4, 9 or 16
};

struct RenderOptions {
  int sh_degree = 3;  // degree in use, <= sqrt(sh_stride) - 1
  float background[3] = {0, 0, 0};
  float near_plane = 0.01f;  // cull z < near_plane
  float low_pass = 0.3f;     // added to the 2D covariance diagonal (px^2)
  bool mip_filter = false;   // Mip-Splatting 2D filter: opacity *=
                             //   sqrt(det(S2) / det(S2 + low_pass I))
  // Thresholds of the compositing rule (defaults = 3DGS). Tests relax them to make the
  // rendered function smooth for finite differences.
  float sigma_cutoff = 3.0f;
  float min_alpha = 1.0f / 255.0f;
  float max_alpha = 0.99f;
  float min_transmittance = 1e-4f;
  // false: no depth map (ctx.depth is 0, ctx.weight_sum is 1 - T): the blend skips its
  // depth and weight-sum accumulators, and Backward refuses a depth gradient.
  bool depth = true;
  void Check() const;
};

// One projected Gaussian as the blend kernels read it (one cache line).
struct alignas(64) Splat {
  float mx, my;         // 2D mean (continuous image coordinates)
  float ca, cb, cc;     // conic = inverse dilated 2D covariance [[ca, cb], [cb, cc]]
  float opacity;        // sigmoid(logit) (* mip compensation)
  float r, g, b;        // colour from SH (+0.5, clamped at 0)
  float z;              // view depth
  float ey;             // vertical half-extent of the contributing ellipse (px, padded)
  float sxx, sxy, syy;  // dilated 2D covariance
  float k;              // effective cutoff in sigmas (<= sigma_cutoff, from min_alpha)
  float pad;
};

// Preallocated state reused across calls; the forward saves what backward needs.
struct RasterContext {
  // ---- outputs of Blend (row-major, width * height pixels) ----
  std::vector<float> rgb;    // [H][W][3]
  std::vector<float> alpha;  // [H][W]   accumulated alpha = 1 - T_final
  std::vector<float> depth;  // [H][W]   expected view depth
  // ---- per-Gaussian screen-space data from Project (length N; for densification) ----
  std::vector<int32_t> radii;      // ceil(3 sqrt(lambda_max)) px; 0 = culled / not drawn
  std::vector<float> means2d;      // [N][2]
  std::vector<float> view_depths;  // [N] view z (valid where radii > 0)
  // ---- statistics of the last Blend ----
  size_t num_visible = 0;   // Gaussians with at least one tile
  size_t num_pairs = 0;     // (tile, Gaussian) pairs
  uint64_t tile_evals = 0;  // sum over tiles of tile_processed * 256
  uint64_t row_evals = 0;   // Gaussian-pixel evaluations actually executed (16/row)

  // ---- internal (saved for Backward) ----
  Camera camera;
  RenderOptions options;
  size_t count = 0;
  int tiles_x = 0, tiles_y = 0;
  std::vector<Splat> splats;         // [N] by Gaussian id
  std::vector<uint32_t> tile_count;  // [N] tiles per Gaussian
  std::vector<uint32_t> sorted;      // visible ids, front to back
  std::vector<uint32_t> sort_tmp;
  std::vector<uint32_t> keys, keys_tmp;
  std::vector<uint64_t> pair_offset;     // [visible + 1] by depth rank
  std::vector<uint32_t> pair_tile;       // [pairs] Gaussian-major (rank order)
  std::vector<uint32_t> pair_pos;        // [pairs] position of the pair in tile_list
  std::vector<uint32_t> tile_start;      // [tiles + 1]
  std::vector<uint32_t> tile_list;       // [pairs] Gaussian ids, tile-major, front to back
  std::vector<uint32_t> chunk_counts;    // binning scratch
  std::vector<float> final_T;            // [H][W]
  std::vector<float> weight_sum;         // [H][W] sum of blend weights
  std::vector<uint32_t> last_contrib;    // [H][W] 1 + list index of the last applied one
  std::vector<uint32_t> tile_processed;  // [tiles] 1 + the furthest list entry a row reached (fwd)
  std::vector<uint64_t> tile_row_evals;  // [tiles]
  std::vector<float> pair_grads;         // [pairs][kPairGrads] backward scratch
};

void Project(const GaussianParams& params, const Camera& camera, const RenderOptions& options, RasterContext& ctx);
void Bin(RasterContext& ctx);
void Blend(RasterContext& ctx);
// Project + Bin + Blend.
void Render(const GaussianParams& params, const Camera& camera, const RenderOptions& options, RasterContext& ctx);

// Gradients of the loss w.r.t. the outputs; any may be null (= zero). Sizes as the outputs.
struct OutputGrads {
  const float* rgb = nullptr;
  const float* alpha = nullptr;
  const float* depth = nullptr;
};

// Gradients w.r.t. everything Render read. Overwritten (resized to N) by Backward.
struct GaussianGrads {
  std::vector<float> means, log_scales, quats, opacity_logits, sh;  // layouts as params
  // Screen space, for densification: dL/dmean2d (px units) summed over pixels, and the
  // sum over pixels of |per-pixel dL/dmean2d| per component (AbsGS). Norms via
  // Mean2dGradNorm / Mean2dAbsGradNorm.
  std::vector<float> means2d, means2d_abs;
  // Camera pose: dL/dR (row-major) and dL/dt, and the same as a 6-vector twist for the
  // left perturbation R' = exp([w]x) R, t' = exp([w]x) t + v (camera frame):
  // pose_twist = (dL/dw, dL/dv).
  double camera_R[9] = {0};
  double camera_t[3] = {0};
  double pose_twist[6] = {0};

  float Mean2dGradNorm(size_t i) const;
  float Mean2dAbsGradNorm(size_t i) const;
};

// Per-Gaussian screen-space gradients (BackwardScreen, BackwardOptions::extra_screen_grads),
// [N][kScreenGrads]: mean2d x, y, conic a, b, c, opacity, colour r, g, b (the colour the
// blend read), view depth z, and |per-pixel dL/dmean2d| x, y.
inline constexpr int kScreenGrads = 12;

struct BackwardOptions {
  bool camera_grad = true;
  // Added to the blend's screen-space gradients before the projection backward: the
  // gradient of other renders of the same projection (e.g. the medium's per-Gaussian form
  // blends smoke-attenuated colours of the same splats; see medium.h). Null: none.
  const std::vector<float>* extra_screen_grads = nullptr;
};

void Backward(const GaussianParams& params, const Camera& camera, const RenderOptions& options, RasterContext& ctx,
              const OutputGrads& out_grads, GaussianGrads& grads, const BackwardOptions& backward_options = {});

// The blend's half of Backward: dL/d(screen-space quantities) of every Gaussian for the
// last Blend on ctx (its splats as they were blended), zero for Gaussians not drawn.
// Nothing is propagated to the parameters (Backward with extra_screen_grads does that).
void BackwardScreen(RasterContext& ctx, const OutputGrads& out_grads, std::vector<float>& screen_grads);

// exp(x) for x in [-87, 0] (clamped below), vectorisable; max relative error <= 3e-7
// (checked in tests against std::exp). Exposed for the tests.
float FastExp(float x);

}  // namespace smokegs::splat
