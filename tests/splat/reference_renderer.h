// A naive, double-precision reference renderer for the rasterizer tests: every pixel
// composites all Gaussians after one global stable depth sort. Written independently of
// src/splat (same documented rules: include/smokegs/splat/rasterizer.h).
#pragma once

#include <algorithm>
#include <cmath>
#include <numeric>
#include <random>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <Eigen/LU>

#include "smokegs/splat/rasterizer.h"

namespace smokegs::splat::test {

struct RefScene {
  size_t n = 0;
  std::vector<double> means, log_scales, quats, logits, sh;  // sh stride 16
  static constexpr int kStride = 16;
};

struct RefCamera {
  int width = 0, height = 0;
  double fx = 0, fy = 0, cx = 0, cy = 0;
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();

  Camera ToFloat() const {
    Camera c;
    c.width = width, c.height = height;
    c.fx = float(fx), c.fy = float(fy), c.cx = float(cx), c.cy = float(cy);
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) c.R[3 * i + j] = float(R(i, j));
      c.t[i] = float(t(i));
    }
    return c;
  }
  // Left perturbation R' = exp([w]x) R, t' = exp([w]x) t + v.
  RefCamera Perturbed(const Eigen::Vector3d& w, const Eigen::Vector3d& v) const {
    RefCamera c = *this;
    Eigen::Matrix3d E = Eigen::Matrix3d::Identity();
    if (w.norm() > 0) E = Eigen::AngleAxisd(w.norm(), w.normalized()).toRotationMatrix();
    c.R = E * R;
    c.t = E * t + v;
    return c;
  }
};

// Float copies of a scene for the rasterizer (they must outlive the GaussianParams).
struct FloatScene {
  std::vector<float> means, log_scales, quats, logits, sh;
  explicit FloatScene(const RefScene& s) {
    auto conv = [](const std::vector<double>& v) { return std::vector<float>(v.begin(), v.end()); };
    means = conv(s.means), log_scales = conv(s.log_scales), quats = conv(s.quats);
    logits = conv(s.logits), sh = conv(s.sh);
  }
  GaussianParams Params() const {
    GaussianParams p;
    p.count = logits.size();
    p.means = means.data(), p.log_scales = log_scales.data(), p.quats = quats.data();
    p.opacity_logits = logits.data(), p.sh = sh.data();
    p.sh_stride = RefScene::kStride;
    return p;
  }
};

struct RefImage {
  std::vector<double> rgb, alpha, depth;
};

inline void RefShBasis(int deg, double x, double y, double z, double* Y) {
  Y[0] = 0.28209479177387814;
  if (deg < 1) return;
  Y[1] = -0.4886025119029199 * y;
  Y[2] = 0.4886025119029199 * z;
  Y[3] = -0.4886025119029199 * x;
  if (deg < 2) return;
  Y[4] = 1.0925484305920792 * x * y;
  Y[5] = -1.0925484305920792 * y * z;
  Y[6] = 0.31539156525252005 * (2 * z * z - x * x - y * y);
  Y[7] = -1.0925484305920792 * x * z;
  Y[8] = 0.5462742152960396 * (x * x - y * y);
  if (deg < 3) return;
  Y[9] = -0.5900435899266435 * y * (3 * x * x - y * y);
  Y[10] = 2.890611442640554 * x * y * z;
  Y[11] = -0.4570457994644658 * y * (4 * z * z - x * x - y * y);
  Y[12] = 0.3731763325901154 * z * (2 * z * z - 3 * x * x - 3 * y * y);
  Y[13] = -0.4570457994644658 * x * (4 * z * z - x * x - y * y);
  Y[14] = 1.445305721320277 * z * (x * x - y * y);
  Y[15] = -0.5900435899266435 * x * (x * x - 3 * y * y);
}

// offset2d (optional, [n][2]) is added to the projected 2D means (for d/dmean2d checks).
inline RefImage RefRender(const RefScene& s, const RefCamera& cam, const RenderOptions& o,
                          const std::vector<double>* offset2d = nullptr) {
  struct G {
    double mx, my, a, b, c, op, col[3], z;
  };
  std::vector<G> gs;
  std::vector<double> zs;
  const Eigen::Vector3d C = -cam.R.transpose() * cam.t;
  const double tfx = 0.5 * cam.width / cam.fx, tfy = 0.5 * cam.height / cam.fy;
  const double lxp = (cam.width - cam.cx) / cam.fx + 0.3 * tfx, lxn = cam.cx / cam.fx + 0.3 * tfx;
  const double lyp = (cam.height - cam.cy) / cam.fy + 0.3 * tfy, lyn = cam.cy / cam.fy + 0.3 * tfy;
  for (size_t i = 0; i < s.n; ++i) {
    const Eigen::Vector3d p(s.means[3 * i], s.means[3 * i + 1], s.means[3 * i + 2]);
    const Eigen::Vector3d pc = cam.R * p + cam.t;
    if (pc.z() < o.near_plane) continue;
    Eigen::Quaterniond q(s.quats[4 * i], s.quats[4 * i + 1], s.quats[4 * i + 2], s.quats[4 * i + 3]);
    if (!(q.norm() > 1e-12)) continue;  // degenerate rotation: culled
    q.normalize();
    const Eigen::Matrix3d Rq = q.toRotationMatrix();
    Eigen::Vector3d sc;
    for (int k = 0; k < 3; ++k) sc(k) = std::exp(s.log_scales[3 * i + k]);
    const Eigen::Matrix3d Sigma = Rq * sc.cwiseAbs2().asDiagonal() * Rq.transpose();
    const Eigen::Matrix3d Sc = cam.R * Sigma * cam.R.transpose();
    const double z = pc.z();
    const double u = std::clamp(pc.x() / z, -lxn, lxp), v = std::clamp(pc.y() / z, -lyn, lyp);
    Eigen::Matrix<double, 2, 3> J;
    J << cam.fx / z, 0, -cam.fx * u / z, 0, cam.fy / z, -cam.fy * v / z;
    const Eigen::Matrix2d S2 = J * Sc * J.transpose();
    const Eigen::Matrix2d S2d = S2 + o.low_pass * Eigen::Matrix2d::Identity();
    const double det0 = S2.determinant(), det1 = S2d.determinant();
    if (!(det1 > 0)) continue;
    double comp = 1;
    if (o.mip_filter) {
      if (!(det0 > 0)) continue;
      comp = std::sqrt(det0 / det1);
    }
    const Eigen::Matrix2d conic = S2d.inverse();
    G g;
    g.mx = cam.fx * pc.x() / z + cam.cx + (offset2d ? (*offset2d)[2 * i] : 0.0);
    g.my = cam.fy * pc.y() / z + cam.cy + (offset2d ? (*offset2d)[2 * i + 1] : 0.0);
    g.a = conic(0, 0), g.b = conic(0, 1), g.c = conic(1, 1);
    g.op = comp / (1 + std::exp(-s.logits[i]));
    g.z = z;
    const Eigen::Vector3d d = (p - C).normalized();
    double Y[16];
    RefShBasis(o.sh_degree, d.x(), d.y(), d.z(), Y);
    const int K = (o.sh_degree + 1) * (o.sh_degree + 1);
    for (int c = 0; c < 3; ++c) {
      double acc = 0.5;
      for (int k = 0; k < K; ++k) acc += Y[k] * s.sh[(i * RefScene::kStride + k) * 3 + c];
      g.col[c] = std::max(acc, 0.0);
    }
    gs.push_back(g);
    zs.push_back(z);
  }
  std::vector<size_t> order(gs.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) {
    return float(zs[a]) < float(zs[b]);  // the rasterizer sorts float depths
  });
  RefImage img;
  const size_t np = size_t(cam.width) * cam.height;
  img.rgb.assign(3 * np, 0), img.alpha.assign(np, 0), img.depth.assign(np, 0);
  const double pmin = -0.5 * double(o.sigma_cutoff) * o.sigma_cutoff;
  for (int py = 0; py < cam.height; ++py) {
    for (int px = 0; px < cam.width; ++px) {
      double T = 1, col[3] = {0, 0, 0}, D = 0, W = 0;
      for (size_t gi : order) {
        const G& g = gs[gi];
        const double dx = g.mx - (px + 0.5), dy = g.my - (py + 0.5);
        const double power = -0.5 * (g.a * dx * dx + g.c * dy * dy) - g.b * dx * dy;
        if (power > 0 || power < pmin) continue;
        const double alpha = std::min<double>(o.max_alpha, g.op * std::exp(power));
        if (alpha < o.min_alpha) continue;
        const double Tn = T * (1 - alpha);
        if (Tn < o.min_transmittance) break;
        for (int c = 0; c < 3; ++c) col[c] += alpha * T * g.col[c];
        D += alpha * T * g.z;
        W += alpha * T;
        T = Tn;
      }
      const size_t pix = size_t(py) * cam.width + px;
      for (int c = 0; c < 3; ++c) img.rgb[3 * pix + c] = col[c] + T * o.background[c];
      img.alpha[pix] = 1 - T;
      img.depth[pix] = D / std::max(W, 1e-10);
    }
  }
  return img;
}

// A camera at the origin looking down +z.
inline RefCamera MakeCamera(int w, int h, double f) {
  RefCamera c;
  c.width = w, c.height = h, c.fx = f, c.fy = f * 1.05, c.cx = w * 0.5 + 0.3, c.cy = h * 0.5 - 0.2;
  // A small generic rotation so that the pose is not the identity.
  c.R = Eigen::AngleAxisd(0.1, Eigen::Vector3d(0.3, -0.5, 0.8).normalized()).toRotationMatrix();
  c.t = Eigen::Vector3d(0.05, -0.1, 0.2);
  return c;
}

struct SceneSpec {
  size_t n = 100;
  double depth_min = 2, depth_max = 6;
  double spread = 0.8;  // |x/z|, |y/z| range in units of the half field of view
  double log_scale_min = -3.5, log_scale_max = -1.5;
  double logit_min = -2, logit_max = 3;
  double sh_dc = 1.0, sh_rest = 0.3;
};

// Random Gaussians inside the view frustum of cam (placed in camera space).
inline RefScene RandomScene(const RefCamera& cam, const SceneSpec& spec, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> U(0, 1);
  std::normal_distribution<double> N(0, 1);
  RefScene s;
  s.n = spec.n;
  for (size_t i = 0; i < spec.n; ++i) {
    const double z = spec.depth_min + (spec.depth_max - spec.depth_min) * U(rng);
    const double hx = 0.5 * cam.width / cam.fx, hy = 0.5 * cam.height / cam.fy;
    const double x = (2 * U(rng) - 1) * spec.spread * hx * z;
    const double y = (2 * U(rng) - 1) * spec.spread * hy * z;
    const Eigen::Vector3d pw = cam.R.transpose() * (Eigen::Vector3d(x, y, z) - cam.t);
    for (int k = 0; k < 3; ++k) s.means.push_back(pw(k));
    for (int k = 0; k < 3; ++k) {
      s.log_scales.push_back(spec.log_scale_min + (spec.log_scale_max - spec.log_scale_min) * U(rng));
    }
    for (int k = 0; k < 4; ++k) s.quats.push_back(N(rng));
    s.logits.push_back(spec.logit_min + (spec.logit_max - spec.logit_min) * U(rng));
    for (int k = 0; k < RefScene::kStride; ++k) {
      for (int c = 0; c < 3; ++c) {
        s.sh.push_back(k == 0 ? spec.sh_dc * U(rng) : spec.sh_rest * (2 * U(rng) - 1));
      }
    }
  }
  return s;
}

}  // namespace smokegs::splat::test
