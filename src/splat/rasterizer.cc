// Projection (EWA splatting, SH colour), binning (depth sort + tile lists) and the
// projection half of the backward pass (its per-Gaussian arithmetic in project_lanes.cc).
// The blend kernels live in blend.cc.
#include "smokegs/splat/rasterizer.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <numeric>
#include <string>

#include <tbb/parallel_for.h>
#include <Eigen/Core>
#include <Eigen/LU>

#include "smokegs/io/error.h"
#include "src/splat/internal.h"

namespace smokegs::splat {

using Eigen::Matrix2f;
using Eigen::Matrix3f;
using Eigen::Vector3f;
using Mat23f = Eigen::Matrix<float, 2, 3>;

Camera Camera::FromView(const View& view) {
  Camera c;
  c.width = view.camera.width;
  c.height = view.camera.height;
  c.fx = static_cast<float>(view.camera.fx);
  c.fy = static_cast<float>(view.camera.fy);
  c.cx = static_cast<float>(view.camera.cx);
  c.cy = static_cast<float>(view.camera.cy);
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) c.R[3 * i + j] = static_cast<float>(view.R(i, j));
    c.t[i] = static_cast<float>(view.t(i));
  }
  return c;
}

void Camera::Check() const {
  if (width <= 0 || height <= 0 || width > 65536 || height > 65536) {
    throw Error("splat::Camera: image size " + std::to_string(width) + "x" + std::to_string(height) +
                " is not in [1, 65536]");
  }
  bool finite = std::isfinite(fx) && std::isfinite(fy) && std::isfinite(cx) && std::isfinite(cy);
  for (float v : R) finite = finite && std::isfinite(v);
  for (float v : t) finite = finite && std::isfinite(v);
  if (!finite) throw Error("splat::Camera: non-finite intrinsics or pose");
  if (!(fx > 0) || !(fy > 0)) throw Error("splat::Camera: focal lengths must be positive");
}

void RenderOptions::Check() const {
  if (sh_degree < 0 || sh_degree > 3) {
    throw Error("splat::RenderOptions: sh_degree " + std::to_string(sh_degree) + " is not in [0, 3]");
  }
  if (!(near_plane > 0)) throw Error("splat::RenderOptions: near_plane must be > 0");
  if (!(low_pass >= 0)) throw Error("splat::RenderOptions: low_pass must be >= 0");
  if (mip_filter && !(low_pass > 0)) {
    throw Error("splat::RenderOptions: mip_filter needs low_pass > 0");
  }
  if (!(sigma_cutoff > 0)) throw Error("splat::RenderOptions: sigma_cutoff must be > 0");
  if (!(min_alpha >= 0 && min_alpha < max_alpha && max_alpha < 1)) {
    throw Error("splat::RenderOptions: need 0 <= min_alpha < max_alpha < 1");
  }
  if (!(min_transmittance >= 0 && min_transmittance < 1)) {
    throw Error("splat::RenderOptions: min_transmittance must be in [0, 1)");
  }
}

float GaussianGrads::Mean2dGradNorm(size_t i) const { return std::hypot(means2d[2 * i], means2d[2 * i + 1]); }
float GaussianGrads::Mean2dAbsGradNorm(size_t i) const {
  return std::hypot(means2d_abs[2 * i], means2d_abs[2 * i + 1]);
}

float FastExp(float x) { return internal::ExpPoly(x); }

namespace {

using internal::CamData;
using internal::PoseAcc;

bool Finite(float v) { return std::isfinite(v); }

// Everything the projection of one Gaussian computes (the backward recomputes it, 16 at a
// time: project_lanes.cc).
struct Proj {
  Vector3f p, pc;  // world and camera position
  float qn[4];     // normalised quaternion (w, x, y, z)
  float qnorm;
  Matrix3f Rq, M;  // rotation, M = Rq * diag(s)
  Vector3f s;
  Matrix3f Sigma, SigmaC;
  Mat23f J;
  float u, v;  // clamped x/z, y/z
  Matrix2f S2, S2d, conic;
  float det0, det1, comp;
  float sig, opacity;
  Vector3f dirn;
  float dir_len;
  float Y[16];
  float color_raw[3], color[3];
  float mx, my;
};

CamData MakeCamData(const Camera& cam) {
  CamData d;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) d.W(i, j) = cam.R[3 * i + j];
    d.t(i) = cam.t[i];
  }
  d.C = -d.W.transpose() * d.t;
  // gsplat's clamp of the Jacobian's x/z, y/z to 1.3x the field of view (keeps far
  // off-screen Gaussians from producing huge footprints).
  const float tan_fovx = 0.5f * cam.width / cam.fx, tan_fovy = 0.5f * cam.height / cam.fy;
  d.lim_x_pos = (cam.width - cam.cx) / cam.fx + 0.3f * tan_fovx;
  d.lim_x_neg = cam.cx / cam.fx + 0.3f * tan_fovx;
  d.lim_y_pos = (cam.height - cam.cy) / cam.fy + 0.3f * tan_fovy;
  d.lim_y_neg = cam.cy / cam.fy + 0.3f * tan_fovy;
  return d;
}

// Returns false when the Gaussian is culled (behind the near plane, degenerate, non-finite).
bool ProjectOne(const GaussianParams& gp, size_t i, const Camera& cam, const CamData& cd, const RenderOptions& opt,
                Proj& P) {
  P.p = Vector3f(gp.means[3 * i], gp.means[3 * i + 1], gp.means[3 * i + 2]);
  P.pc = cd.W * P.p + cd.t;
  const float x = P.pc.x(), y = P.pc.y(), z = P.pc.z();
  if (!(z >= opt.near_plane) || !Finite(x) || !Finite(y) || !Finite(z)) return false;

  const float rz = 1.0f / z;
  const float ux = x * rz, vy = y * rz;
  P.u = std::clamp(ux, -cd.lim_x_neg, cd.lim_x_pos);
  P.v = std::clamp(vy, -cd.lim_y_neg, cd.lim_y_pos);
  P.mx = cam.fx * ux + cam.cx;
  P.my = cam.fy * vy + cam.cy;
  for (int k = 0; k < 3; ++k) P.s(k) = std::exp(gp.log_scales[3 * i + k]);
  // Most of a room's Gaussians lie outside any one view: cull those whose footprint cannot
  // reach the image before the covariance and the SH colour. The 2D covariance's largest
  // eigenvalue is at most |J|_F^2 max(s)^2 + low_pass, and the contributing ellipse reaches
  // at most k <= sigma_cutoff (* 1.002 padding) standard deviations along any axis; 1 %
  // and a pixel of slack keep the bound conservative under float rounding.
  const float jx = cam.fx * rz, jy = cam.fy * rz;
  const float smax = std::max({P.s(0), P.s(1), P.s(2)});
  const float jj = jx * jx * (1.0f + P.u * P.u) + jy * jy * (1.0f + P.v * P.v);
  const float reach = 1.01f * opt.sigma_cutoff * std::sqrt(jj * smax * smax + opt.low_pass) + 1.0f;
  if (P.mx + reach < 0.0f || P.mx - reach > float(cam.width) || P.my + reach < 0.0f ||
      P.my - reach > float(cam.height)) {
    return false;
  }

  const float* q = gp.quats + 4 * i;
  const float qn2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
  if (!(qn2 > 1e-24f) || !Finite(qn2)) return false;
  P.qnorm = std::sqrt(qn2);
  for (int k = 0; k < 4; ++k) P.qn[k] = q[k] / P.qnorm;
  const float w = P.qn[0], qx = P.qn[1], qy = P.qn[2], qz = P.qn[3];
  P.Rq << 1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - w * qz), 2 * (qx * qz + w * qy), 2 * (qx * qy + w * qz),
      1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - w * qx), 2 * (qx * qz - w * qy), 2 * (qy * qz + w * qx),
      1 - 2 * (qx * qx + qy * qy);
  P.M = P.Rq * P.s.asDiagonal();
  P.Sigma = P.M * P.M.transpose();
  P.SigmaC = cd.W * P.Sigma * cd.W.transpose();

  P.J << cam.fx * rz, 0, -cam.fx * P.u * rz, 0, cam.fy * rz, -cam.fy * P.v * rz;
  P.S2 = P.J * P.SigmaC * P.J.transpose();
  P.S2(0, 1) = P.S2(1, 0) = 0.5f * (P.S2(0, 1) + P.S2(1, 0));
  P.S2d = P.S2;
  P.S2d(0, 0) += opt.low_pass;
  P.S2d(1, 1) += opt.low_pass;
  P.det0 = P.S2(0, 0) * P.S2(1, 1) - P.S2(0, 1) * P.S2(0, 1);
  P.det1 = P.S2d(0, 0) * P.S2d(1, 1) - P.S2d(0, 1) * P.S2d(0, 1);
  if (!(P.det1 > 0) || !Finite(P.det1)) return false;
  if (opt.mip_filter) {
    if (!(P.det0 > 0)) return false;
    P.comp = std::sqrt(P.det0 / P.det1);
  } else {
    P.comp = 1.0f;
  }
  const float rdet = 1.0f / P.det1;
  P.conic << P.S2d(1, 1) * rdet, -P.S2d(0, 1) * rdet, -P.S2d(0, 1) * rdet, P.S2d(0, 0) * rdet;
  P.sig = 1.0f / (1.0f + std::exp(-gp.opacity_logits[i]));
  P.opacity = P.sig * P.comp;

  // SH colour seen from the camera centre.
  const Vector3f dir = P.p - cd.C;
  P.dir_len = dir.norm();
  P.dirn = P.dir_len > 0 ? Vector3f(dir / P.dir_len) : Vector3f(0, 0, 1);
  const int K = (opt.sh_degree + 1) * (opt.sh_degree + 1);
  internal::ShBasisOf<float>(opt.sh_degree, P.dirn.x(), P.dirn.y(), P.dirn.z(), P.Y, nullptr);
  const float* sh = gp.sh + i * gp.sh_stride * 3;
  for (int c = 0; c < 3; ++c) {
    float acc = 0.5f;
    for (int k = 0; k < K; ++k) acc += P.Y[k] * sh[3 * k + c];
    P.color_raw[c] = acc;
    P.color[c] = acc > 0 ? acc : 0.0f;
  }
  bool finite = Finite(P.mx) && Finite(P.my) && Finite(P.opacity) && Finite(P.conic(0, 0)) && Finite(P.conic(0, 1)) &&
                Finite(P.conic(1, 1)) && Finite(P.color[0]) && Finite(P.color[1]) && Finite(P.color[2]) &&
                Finite(P.S2d(0, 0)) && Finite(P.S2d(1, 1));
  return finite;
}

// Calls f(tile_x, tile_y) for every tile holding at least one pixel centre inside the
// contributing ellipse of s (with a small outward margin: the blend tests exactly).
template <typename F>
void ForEachTile(const Splat& s, int width, int height, F&& f) {
  const float k = s.k;
  const float ey = s.ey;
  // Clamp in float before converting: huge footprints must not overflow an int.
  const int py0 = static_cast<int>(std::ceil(std::clamp(s.my - ey - 0.5f, 0.0f, float(height))));
  const int py1 = static_cast<int>(std::floor(std::clamp(s.my + ey - 0.5f, -1.0f, height - 1.0f)));
  if (py0 > py1) return;
  const float sqx = std::sqrt(s.sxx);
  const float slope = s.sxy / s.syy;                        // centre x per unit dy
  const float hw2 = std::max(s.sxx - s.sxy * slope, 0.0f);  // = det / syy = 1 / conic_a
  const float dy_l = -k * s.sxy / sqx, dy_r = -dy_l;        // y of left/right extremes
  const float margin = 0.01f + 1e-3f * k * sqx;
  for (int ty = py0 / kTileSize; ty <= py1 / kTileSize; ++ty) {
    const int ya = std::max(ty * kTileSize, py0), yb = std::min(ty * kTileSize + kTileSize - 1, py1);
    float d0 = ya + 0.5f - s.my, d1 = yb + 0.5f - s.my;
    d0 = std::max(d0, -ey);
    d1 = std::min(d1, ey);
    if (d0 > d1) continue;
    auto half = [&](float dy) {
      const float r = k * k - dy * dy / s.syy;
      return std::sqrt(std::max(r, 0.0f) * hw2);
    };
    const float yl = std::clamp(dy_l, d0, d1), yr = std::clamp(dy_r, d0, d1);
    const float xmin = slope * yl - half(yl) - margin;
    const float xmax = slope * yr + half(yr) + margin;
    int px0 = static_cast<int>(std::ceil(std::clamp(s.mx + xmin - 0.5f, -1.0f, float(width))));
    int px1 = static_cast<int>(std::floor(std::clamp(s.mx + xmax - 0.5f, -1.0f, float(width))));
    px0 = std::max(px0, 0);
    px1 = std::min(px1, width - 1);
    if (px0 > px1) continue;
    for (int tx = px0 / kTileSize; tx <= px1 / kTileSize; ++tx) f(tx, ty);
  }
}

void ResizeNoShrink(std::vector<uint32_t>& v, size_t n) {
  if (v.size() < n) v.resize(n);
}

}  // namespace

void Project(const GaussianParams& gp, const Camera& cam, const RenderOptions& opt, RasterContext& ctx) {
  cam.Check();
  opt.Check();
  const size_t n = gp.count;
  if (n > 0 && (!gp.means || !gp.log_scales || !gp.quats || !gp.opacity_logits || !gp.sh)) {
    throw Error("splat::Project: a parameter array is null");
  }
  if (n > 0 && gp.sh_stride < (opt.sh_degree + 1) * (opt.sh_degree + 1)) {
    throw Error("splat::Project: sh_stride " + std::to_string(gp.sh_stride) + " is too small for SH degree " +
                std::to_string(opt.sh_degree));
  }
  if (n >= (size_t(1) << 31)) throw Error("splat::Project: too many Gaussians");
  ctx.camera = cam;
  ctx.options = opt;
  ctx.count = n;
  ctx.tiles_x = (cam.width + kTileSize - 1) / kTileSize;
  ctx.tiles_y = (cam.height + kTileSize - 1) / kTileSize;
  ctx.splats.resize(n);
  ctx.tile_count.resize(n);
  ctx.radii.resize(n);
  ctx.means2d.resize(2 * n);
  ctx.view_depths.resize(n);
  const CamData cd = MakeCamData(cam);
  const float max_k2 = opt.sigma_cutoff * opt.sigma_cutoff;
  tbb::parallel_for(tbb::blocked_range<size_t>(0, n, 1024), [&](const auto& range) {
    Proj P;
    for (size_t i = range.begin(); i != range.end(); ++i) {
      ctx.tile_count[i] = 0;
      ctx.radii[i] = 0;
      ctx.means2d[2 * i] = ctx.means2d[2 * i + 1] = 0;
      ctx.view_depths[i] = 0;
      if (!ProjectOne(gp, i, cam, cd, opt, P)) continue;
      // Contributing region: Mahalanobis^2 <= min(cutoff^2, 2 ln(o / min_alpha)), padded
      // so that float rounding in the blend can never reach outside it.
      float k2 = max_k2;
      if (opt.min_alpha > 0) {
        if (!(P.opacity >= opt.min_alpha)) continue;
        k2 = std::min(k2, 2.0f * std::log(P.opacity / opt.min_alpha));
      } else if (!(P.opacity > 0)) {
        continue;
      }
      k2 = k2 * 1.002f + 1e-4f;
      Splat& s = ctx.splats[i];
      s.mx = P.mx;
      s.my = P.my;
      s.ca = P.conic(0, 0);
      s.cb = P.conic(0, 1);
      s.cc = P.conic(1, 1);
      s.opacity = P.opacity;
      s.r = P.color[0];
      s.g = P.color[1];
      s.b = P.color[2];
      s.z = P.pc.z();
      s.sxx = P.S2d(0, 0);
      s.sxy = P.S2d(0, 1);
      s.syy = P.S2d(1, 1);
      s.k = std::sqrt(k2);
      s.ey = s.k * std::sqrt(s.syy) * 1.001f + 0.01f;
      s.pad = 0;
      uint32_t count = 0;
      ForEachTile(s, cam.width, cam.height, [&](int, int) { ++count; });
      if (count == 0) continue;
      ctx.tile_count[i] = count;
      const float b = 0.5f * (P.S2d(0, 0) + P.S2d(1, 1));
      const float lambda = b + std::sqrt(std::max(0.1f, b * b - P.det1));
      ctx.radii[i] = static_cast<int32_t>(std::min(std::ceil(3.0f * std::sqrt(lambda)), 1e9f));
      ctx.radii[i] = std::max(ctx.radii[i], 1);
      ctx.means2d[2 * i] = P.mx;
      ctx.means2d[2 * i + 1] = P.my;
      ctx.view_depths[i] = P.pc.z();
    }
  });
}

void Bin(RasterContext& ctx) {
  const size_t n = ctx.count;
  // Visible ids in index order, then a stable LSD radix sort on the depth's float bits
  // (depths are positive, so the bit pattern orders like the value): front to back,
  // ties by index -- exactly the order of a stable global depth sort.
  ResizeNoShrink(ctx.sorted, n);
  ResizeNoShrink(ctx.sort_tmp, n);
  ResizeNoShrink(ctx.keys, n);
  ResizeNoShrink(ctx.keys_tmp, n);
  size_t m = 0;
  for (size_t i = 0; i < n; ++i) {
    if (ctx.tile_count[i] > 0) {
      ctx.sorted[m] = static_cast<uint32_t>(i);
      ctx.keys[m] = std::bit_cast<uint32_t>(ctx.splats[i].z);
      ++m;
    }
  }
  ctx.num_visible = m;
  {
    uint32_t* key = ctx.keys.data();
    uint32_t* key2 = ctx.keys_tmp.data();
    uint32_t* val = ctx.sorted.data();
    uint32_t* val2 = ctx.sort_tmp.data();
    for (int shift = 0; shift < 32; shift += 11) {
      uint32_t hist[2048] = {0};
      for (size_t i = 0; i < m; ++i) ++hist[(key[i] >> shift) & 2047];
      uint32_t sum = 0;
      for (uint32_t& h : hist) {
        const uint32_t c = h;
        h = sum;
        sum += c;
      }
      for (size_t i = 0; i < m; ++i) {
        const uint32_t d = hist[(key[i] >> shift) & 2047]++;
        key2[d] = key[i];
        val2[d] = val[i];
      }
      std::swap(key, key2);
      std::swap(val, val2);
    }
    // 3 passes: the result is in the scratch buffers.
    std::swap(ctx.sorted, ctx.sort_tmp);
    std::swap(ctx.keys, ctx.keys_tmp);
  }

  // Gaussian-major pairs (rank order), then a stable counting sort by tile.
  ctx.pair_offset.resize(m + 1);
  uint64_t total = 0;
  for (size_t r = 0; r < m; ++r) {
    ctx.pair_offset[r] = total;
    total += ctx.tile_count[ctx.sorted[r]];
  }
  ctx.pair_offset[m] = total;
  if (total >= (uint64_t(1) << 32)) throw Error("splat::Bin: more than 2^32 tile pairs");
  ctx.num_pairs = total;
  ResizeNoShrink(ctx.pair_tile, total);
  ResizeNoShrink(ctx.pair_pos, total);
  ResizeNoShrink(ctx.tile_list, total);
  const int tiles_x = ctx.tiles_x;
  const size_t num_tiles = size_t(ctx.tiles_x) * ctx.tiles_y;
  const int width = ctx.camera.width, height = ctx.camera.height;
  tbb::parallel_for(tbb::blocked_range<size_t>(0, m, 512), [&](const auto& range) {
    for (size_t r = range.begin(); r != range.end(); ++r) {
      uint32_t* out = ctx.pair_tile.data() + ctx.pair_offset[r];
      ForEachTile(ctx.splats[ctx.sorted[r]], width, height,
                  [&](int tx, int ty) { *out++ = static_cast<uint32_t>(ty * tiles_x + tx); });
    }
  });
  // Fixed chunking (independent of the thread count) keeps the result deterministic;
  // it is fully determined anyway (stable sort), chunks only enable parallelism.
  const size_t kChunks = 16;
  const size_t chunk = (total + kChunks - 1) / kChunks;
  ctx.chunk_counts.assign(kChunks * num_tiles, 0);
  tbb::parallel_for(size_t(0), kChunks, [&](size_t c) {
    uint32_t* counts = ctx.chunk_counts.data() + c * num_tiles;
    const size_t e1 = std::min(total, (c + 1) * chunk);
    for (size_t e = c * chunk; e < e1; ++e) ++counts[ctx.pair_tile[e]];
  });
  ctx.tile_start.resize(num_tiles + 1);
  uint32_t sum = 0;
  for (size_t t = 0; t < num_tiles; ++t) {
    ctx.tile_start[t] = sum;
    for (size_t c = 0; c < kChunks; ++c) {
      uint32_t& v = ctx.chunk_counts[c * num_tiles + t];
      const uint32_t cnt = v;
      v = sum;
      sum += cnt;
    }
  }
  ctx.tile_start[num_tiles] = sum;
  tbb::parallel_for(size_t(0), kChunks, [&](size_t c) {
    uint32_t* next = ctx.chunk_counts.data() + c * num_tiles;
    const size_t e1 = std::min(total, (c + 1) * chunk);
    // Pairs of chunk c belong to ranks r with pair_offset[r] in the chunk.
    size_t r =
        std::upper_bound(ctx.pair_offset.begin(), ctx.pair_offset.begin() + m, c * chunk) - ctx.pair_offset.begin();
    r = r > 0 ? r - 1 : 0;
    for (size_t e = c * chunk; e < e1; ++e) {
      while (ctx.pair_offset[r + 1] <= e) ++r;
      const uint32_t pos = next[ctx.pair_tile[e]]++;
      ctx.tile_list[pos] = ctx.sorted[r];
      ctx.pair_pos[e] = pos;
    }
  });
}

void Blend(RasterContext& ctx) { internal::BlendTiles(ctx); }

void Render(const GaussianParams& params, const Camera& camera, const RenderOptions& options, RasterContext& ctx) {
  Project(params, camera, options, ctx);
  Bin(ctx);
  Blend(ctx);
}

namespace {

// Gaussian i (depth rank r)'s screen-space gradient: its pairs' gradients summed in pair
// order (deterministic).
void SumPairGrads(const RasterContext& ctx, size_t r, float* g) {
  const int P_ = internal::kPairGrads;
  for (int k = 0; k < P_; ++k) g[k] = 0.f;
  for (uint64_t e = ctx.pair_offset[r]; e < ctx.pair_offset[r + 1]; ++e) {
    const float* pg = ctx.pair_grads.data() + size_t(ctx.pair_pos[e]) * P_;
    for (int k = 0; k < P_; ++k) g[k] += pg[k];
  }
}

}  // namespace

void BackwardScreen(RasterContext& ctx, const OutputGrads& og, std::vector<float>& screen_grads) {
  if (og.depth && !ctx.options.depth)
    throw Error("splat::BackwardScreen: a depth gradient, but the forward made no depth map");
  static_assert(kScreenGrads == internal::kPairGrads);
  screen_grads.assign(ctx.count * kScreenGrads, 0.f);
  if (ctx.num_visible == 0) return;
  internal::BackwardTiles(ctx, og);
  tbb::parallel_for(size_t(0), ctx.num_visible,
                    [&](size_t r) { SumPairGrads(ctx, r, &screen_grads[size_t(ctx.sorted[r]) * kScreenGrads]); });
}

void Backward(const GaussianParams& gp, const Camera& cam, const RenderOptions& opt, RasterContext& ctx,
              const OutputGrads& og, GaussianGrads& grads, const BackwardOptions& bopt) {
  const size_t n = gp.count;
  if (n != ctx.count) throw Error("splat::Backward: Gaussian count differs from the forward");
  if (og.depth && !ctx.options.depth)
    throw Error("splat::Backward: a depth gradient, but the forward made no depth map");
  if (bopt.extra_screen_grads && bopt.extra_screen_grads->size() != n * kScreenGrads)
    throw Error("splat::Backward: extra_screen_grads must hold N * kScreenGrads values");
  grads.means.assign(3 * n, 0);
  grads.log_scales.assign(3 * n, 0);
  grads.quats.assign(4 * n, 0);
  grads.opacity_logits.assign(n, 0);
  grads.sh.assign(n * gp.sh_stride * 3, 0);
  grads.means2d.assign(2 * n, 0);
  grads.means2d_abs.assign(2 * n, 0);
  std::fill(std::begin(grads.camera_R), std::end(grads.camera_R), 0.0);
  std::fill(std::begin(grads.camera_t), std::end(grads.camera_t), 0.0);
  std::fill(std::begin(grads.pose_twist), std::end(grads.pose_twist), 0.0);
  if (ctx.num_visible == 0) return;

  internal::BackwardTiles(ctx, og);

  // Per Gaussian: sum its pairs' gradients in pair order (deterministic), then the
  // projection backward, 16 consecutive ranks side by side. Pose gradients are summed per
  // fixed chunk of ranks in double, in rank order, and the chunks reduced in order, so the
  // result does not depend on the threads.
  const size_t m = ctx.num_visible;
  const CamData cd = MakeCamData(cam);
  constexpr size_t kRankChunk = 2048;
  const size_t num_chunks = (m + kRankChunk - 1) / kRankChunk;
  std::vector<PoseAcc> pose_chunks(bopt.camera_grad ? num_chunks : 0);
  const float* extra = bopt.extra_screen_grads ? bopt.extra_screen_grads->data() : nullptr;
  tbb::parallel_for(size_t(0), num_chunks, [&](size_t chunk) {
    PoseAcc* pose = bopt.camera_grad ? &pose_chunks[chunk] : nullptr;
    const size_t r1 = std::min(m, (chunk + 1) * kRankChunk);
    constexpr int kL = internal::kProjectLanes;
    static_assert(kRankChunk % kL == 0);
    for (size_t r0 = chunk * kRankChunk; r0 < r1; r0 += kL) {
      const int n = int(std::min<size_t>(kL, r1 - r0));
      uint32_t ids[kL];
      float g_lanes[internal::kPairGrads][kL] = {};
      for (int l = 0; l < n; ++l) {
        const uint32_t i = ctx.sorted[r0 + l];
        float g[internal::kPairGrads];
        SumPairGrads(ctx, r0 + l, g);
        if (extra) {
          for (int k = 0; k < kScreenGrads; ++k) g[k] += extra[size_t(i) * kScreenGrads + k];
        }
        grads.means2d[2 * i] = g[0];
        grads.means2d[2 * i + 1] = g[1];
        grads.means2d_abs[2 * i] = g[10];
        grads.means2d_abs[2 * i + 1] = g[11];
        ids[l] = i;
        for (int k = 0; k < internal::kPairGrads; ++k) g_lanes[k][l] = g[k];
      }
      internal::ProjectBackwardLanes(gp, ids, n, cam, cd, opt, g_lanes, grads, pose);
    }
  });
  if (bopt.camera_grad) {
    for (const PoseAcc& a : pose_chunks) {
      for (int k = 0; k < 9; ++k) grads.camera_R[k] += a.GW[k];
      for (int k = 0; k < 3; ++k) grads.camera_t[k] += a.gt[k];
    }
    // Twist of the left perturbation: dR = [w]x R, dt = [w]x t + v.
    // dL = <M, [w]x> + <g_t, v>, M = G_R R^T + g_t t^T.
    double M[9] = {0};
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) {
        double acc = grads.camera_t[r] * cam.t[c];
        for (int k = 0; k < 3; ++k) acc += grads.camera_R[3 * r + k] * cam.R[3 * c + k];
        M[3 * r + c] = acc;
      }
    }
    grads.pose_twist[0] = M[7] - M[5];
    grads.pose_twist[1] = M[2] - M[6];
    grads.pose_twist[2] = M[3] - M[1];
    for (int k = 0; k < 3; ++k) grads.pose_twist[3 + k] = grads.camera_t[k];
  }
}

}  // namespace smokegs::splat
