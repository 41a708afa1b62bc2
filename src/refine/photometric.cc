#include "smokegs/refine/photometric.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Geometry>

#include "smokegs/io/error.h"
#include "smokegs/io/view.h"
#include "smokegs/splat/train_resolution.h"
#include "third_party_glue/ceres/ceres_solvers.h"

namespace smokegs::refine {
namespace {

Eigen::Matrix3d Hat(const Eigen::Vector3d& w) {
  Eigen::Matrix3d m;
  m << 0, -w.z(), w.y(), w.z(), 0, -w.x(), -w.y(), w.x(), 0;
  return m;
}

// Ceres' robust functions: rho(s) and rho'(s) of a squared norm s.
struct Robust {
  glue::RobustLoss loss;
  double a;
  double Rho(double s) const {
    switch (loss) {
      case glue::RobustLoss::kHuber: return s <= a * a ? s : 2 * a * std::sqrt(s) - a * a;
      case glue::RobustLoss::kCauchy: return a * a * std::log1p(s / (a * a));
      case glue::RobustLoss::kTrivial: break;
    }
    return s;
  }
  double Drho(double s) const {
    switch (loss) {
      case glue::RobustLoss::kHuber: return s <= a * a ? 1.0 : a / std::sqrt(s);
      case glue::RobustLoss::kCauchy: return 1.0 / (1.0 + s / (a * a));
      case glue::RobustLoss::kTrivial: break;
    }
    return 1.0;
  }
};

struct Level {
  splat::Camera camera;        // intrinsics and size of this level (pose set per render)
  std::vector<float> target;   // [H][W][3]
  std::vector<uint8_t> valid;  // [H][W] pixel used
  size_t num_valid = 0;
};

// Halves an image by 2x2 box averaging (odd last row/column dropped); a pixel is valid if
// all four children are.
Level Downsample(const Level& in) {
  Level out;
  out.camera = splat::DownscaleCamera(in.camera, 2);
  const int w = out.camera.width, h = out.camera.height;
  out.target.assign(size_t(w) * h * 3, 0.f);
  out.valid.assign(size_t(w) * h, 0);
  const int W = in.camera.width;
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      bool ok = true;
      for (int c = 0; c < 3; ++c) {
        float sum = 0;
        for (int dy = 0; dy < 2; ++dy) {
          for (int dx = 0; dx < 2; ++dx) {
            const size_t p = size_t(2 * y + dy) * W + (2 * x + dx);
            sum += in.target[3 * p + c];
            ok = ok && in.valid[p];
          }
        }
        out.target[3 * (size_t(y) * w + x) + c] = 0.25f * sum;
      }
      out.valid[size_t(y) * w + x] = ok;
      out.num_valid += ok;
    }
  }
  return out;
}

// The problem at one pyramid level around the start pose (R0, t0).
class LevelProblem {
 public:
  LevelProblem(const splat::GaussianParams& gaussians, const PhotometricRefineOptions& options, const Level& level,
               const Eigen::Matrix3d& R0, const Eigen::Vector3d& t0)
      : gaussians_(gaussians),
        options_(options),
        level_(level),
        R0_(R0),
        t0_(t0),
        robust_{glue::ParseRobustLoss(options.loss), options.loss_scale},
        render_(options.render) {
    // Render with what the model stores (a degree-0 model with the default degree 3).
    const int stored = int(std::lround(std::sqrt(double(std::max(gaussians.sh_stride, 1))))) - 1;
    render_.sh_degree = std::min(render_.sh_degree, stored);
  }

  void Render(const double* xi) {
    const Eigen::Vector3d w(xi[0], xi[1], xi[2]), v(xi[3], xi[4], xi[5]);
    const Eigen::Matrix3d E = ExpSO3(w);
    const Eigen::Matrix3d R = E * R0_;
    const Eigen::Vector3d t = E * t0_ + v;
    camera_ = level_.camera;
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) camera_.R[3 * i + j] = float(R(i, j));
      camera_.t[i] = float(t[i]);
    }
    splat::Render(gaussians_, camera_, render_, ctx_);
    ++renders_;
  }

  // Residual-form evaluation for LM: params = {xi[6], gain[3], bias[3]}.
  bool Evaluate(const double* const* params, double* residuals, double** jacobians) {
    const double* xi = params[0];
    const double* gain = params[1];
    const double* bias = params[2];
    const size_t n = size_t(level_.camera.width) * level_.camera.height;
    Render(xi);
    for (size_t p = 0; p < n; ++p) {
      for (int c = 0; c < 3; ++c) {
        residuals[3 * p + c] =
            level_.valid[p] ? gain[c] * ctx_.rgb[3 * p + c] + bias[c] - level_.target[3 * p + c] : 0.0;
      }
    }
    if (jacobians == nullptr) return true;
    if (jacobians[1] || jacobians[2]) {
      for (size_t p = 0; p < n; ++p) {
        for (int c = 0; c < 3; ++c) {
          const size_t row = 3 * p + c;
          for (int k = 0; k < 3; ++k) {
            const bool on = level_.valid[p] && k == c;
            if (jacobians[1]) jacobians[1][3 * row + k] = on ? ctx_.rgb[row] : 0.0;
            if (jacobians[2]) jacobians[2][3 * row + k] = on ? 1.0 : 0.0;
          }
        }
      }
    }
    if (jacobians[0]) {
      plus_.resize(3 * n);
      for (int k = 0; k < 6; ++k) {
        const double h = k < 3 ? rotation_step_ : translation_step_;
        double x[6];
        std::copy_n(xi, 6, x);
        x[k] = xi[k] + h;
        Render(x);
        plus_.assign(ctx_.rgb.begin(), ctx_.rgb.end());
        x[k] = xi[k] - h;
        Render(x);
        for (size_t p = 0; p < n; ++p) {
          for (int c = 0; c < 3; ++c) {
            const size_t row = 3 * p + c;
            jacobians[0][6 * row + k] =
                level_.valid[p] ? gain[c] * (double(plus_[row]) - ctx_.rgb[row]) / (2 * h) : 0.0;
          }
        }
      }
    }
    return true;
  }

  // Scalar robust cost and its analytic gradient: x = (w, v, gain, bias).
  double CostAndGradient(const double* x, double* gradient) {
    const double* gain = x + 6;
    const double* bias = x + 9;
    const size_t n = size_t(level_.camera.width) * level_.camera.height;
    Render(x);
    double cost = 0;
    if (gradient) {
      std::fill_n(gradient, 12, 0.0);
      d_rgb_.assign(3 * n, 0.f);
    }
    for (size_t p = 0; p < n; ++p) {
      if (!level_.valid[p]) continue;
      double r[3], s = 0;
      for (int c = 0; c < 3; ++c) {
        r[c] = gain[c] * ctx_.rgb[3 * p + c] + bias[c] - level_.target[3 * p + c];
        s += r[c] * r[c];
      }
      cost += 0.5 * robust_.Rho(s);
      if (gradient) {
        const double d = robust_.Drho(s);
        for (int c = 0; c < 3; ++c) {
          d_rgb_[3 * p + c] = float(d * r[c] * gain[c]);
          gradient[6 + c] += d * r[c] * ctx_.rgb[3 * p + c];
          gradient[9 + c] += d * r[c];
        }
      }
    }
    if (gradient) {
      splat::OutputGrads out;
      out.rgb = d_rgb_.data();
      splat::Backward(gaussians_, camera_, render_, ctx_, out, grads_);
      const Eigen::Vector3d gw(grads_.pose_twist[0], grads_.pose_twist[1], grads_.pose_twist[2]);
      const Eigen::Vector3d gv(grads_.pose_twist[3], grads_.pose_twist[4], grads_.pose_twist[5]);
      // Left perturbation delta = (J_l dw, dv + [v]x J_l dw) of the pose at xi.
      const Eigen::Vector3d w(x[0], x[1], x[2]), v(x[3], x[4], x[5]);
      const Eigen::Vector3d g_w = LeftJacobianSO3(w).transpose() * (gw - Hat(v) * gv);
      for (int k = 0; k < 3; ++k) {
        gradient[k] = g_w[k];
        gradient[3 + k] = gv[k];
      }
    }
    return cost;
  }

  // Mean view depth of the start pose (scale for the translation step); 0 if uncovered.
  double MeanDepth() {
    const double zero[6] = {0, 0, 0, 0, 0, 0};
    Render(zero);
    double sum = 0;
    size_t count = 0;
    for (size_t p = 0; p < ctx_.alpha.size(); ++p) {
      if (ctx_.alpha[p] > 0.5f) {
        sum += ctx_.depth[p];
        ++count;
      }
    }
    covered_ = ctx_.alpha.empty() ? 0 : double(count) / double(ctx_.alpha.size());
    return count ? sum / double(count) : 0.0;
  }

  void SetSteps(double rotation, double translation) {
    rotation_step_ = rotation;
    translation_step_ = translation;
  }
  const std::vector<float>& rgb() const { return ctx_.rgb; }
  int renders() const { return renders_; }
  double covered() const { return covered_; }

 private:
  const splat::GaussianParams& gaussians_;
  const PhotometricRefineOptions& options_;
  const Level& level_;
  Eigen::Matrix3d R0_;
  Eigen::Vector3d t0_;
  Robust robust_;
  splat::RenderOptions render_;
  splat::Camera camera_;
  splat::RasterContext ctx_;
  splat::GaussianGrads grads_;
  std::vector<float> plus_, d_rgb_;
  double rotation_step_ = 1e-3, translation_step_ = 1e-3;
  double covered_ = 0;
  int renders_ = 0;
};

Level FullLevel(const View& view, const RgbImage& target, double clip_margin) {
  Level level;
  level.camera = splat::Camera::FromView(view);
  level.target = target.data;
  level.valid.assign(target.num_pixels(), 0);
  const float lo = float(clip_margin), hi = float(1.0 - clip_margin);
  for (size_t p = 0; p < target.num_pixels(); ++p) {
    bool ok = true;
    for (int c = 0; c < 3; ++c) {
      const float y = target.data[3 * p + c];
      ok = ok && std::isfinite(y) && y > lo && y < hi;
    }
    level.valid[p] = ok;
    level.num_valid += ok;
  }
  return level;
}

void CheckInputs(const splat::GaussianParams& gaussians, const View& view, const RgbImage& target) {
  if (gaussians.count == 0) throw Error(view.name + ": the model has no Gaussians");
  if (target.empty()) throw Error(view.name + ": empty target image");
  const std::string mismatch =
      CameraSizeMismatch("target image", target.width, target.height, view.camera.width, view.camera.height);
  if (!mismatch.empty()) throw Error(view.name + ": " + mismatch);
}

}  // namespace

Eigen::Matrix3d ExpSO3(const Eigen::Vector3d& w) {
  const double theta = w.norm();
  if (theta < 1e-12) return Eigen::Matrix3d::Identity() + Hat(w);
  return Eigen::AngleAxisd(theta, w / theta).toRotationMatrix();
}

Eigen::Matrix3d LeftJacobianSO3(const Eigen::Vector3d& w) {
  const double theta = w.norm();
  const Eigen::Matrix3d W = Hat(w);
  if (theta < 1e-6) return Eigen::Matrix3d::Identity() + 0.5 * W + W * W / 6.0;
  const double t2 = theta * theta;
  return Eigen::Matrix3d::Identity() + (1 - std::cos(theta)) / t2 * W +
         (theta - std::sin(theta)) / (t2 * theta) * W * W;
}

const EnumTable<RefineJacobian>& RefineJacobians() {
  static const EnumTable<RefineJacobian> table = {{RefineJacobian::kNumeric, "numeric"},
                                                  {RefineJacobian::kAnalytic, "analytic"}};
  return table;
}

void PhotometricRefineOptions::Check() const {
  glue::ParseRobustLoss(loss);
  if (num_levels < 1) throw Error("Refine.num_levels must be >= 1");
  if (min_level_size < 1) throw Error("Refine.min_level_size must be >= 1");
  if (max_iterations < 1) throw Error("Refine.max_iterations must be >= 1");
  if (!(loss_scale > 0)) throw Error("Refine.loss_scale must be > 0");
  if (!(rotation_step > 0) || !(translation_step > 0)) throw Error("Refine steps must be > 0");
  if (!(clip_margin >= 0 && clip_margin < 0.5)) throw Error("Refine.clip_margin must be in [0, 0.5)");
  if (!refine_pose && !refine_exposure) throw Error("Refine: nothing to refine (pose and exposure both off)");
  render.Check();
}

double PhotometricCost(const splat::GaussianParams& gaussians, const View& view, const RgbImage& target,
                       const PhotometricRefineOptions& options, const double x[12], double gradient[12]) {
  options.Check();
  CheckInputs(gaussians, view, target);
  const Level level = FullLevel(view, target, options.clip_margin);
  LevelProblem problem(gaussians, options, level, view.R, view.t);
  return problem.CostAndGradient(x, gradient);
}

ViewRefinement RefineViewPhotometric(const splat::GaussianParams& gaussians, const View& view, const RgbImage& target,
                                     const PhotometricRefineOptions& options, const Exposure& initial_exposure) {
  options.Check();
  CheckInputs(gaussians, view, target);
  std::vector<Level> levels = {FullLevel(view, target, options.clip_margin)};
  if (levels[0].num_valid < 16) {
    throw Error(view.name + ": fewer than 16 unclipped target pixels");
  }
  while (int(levels.size()) < options.num_levels) {
    const Level& last = levels.back();
    if (last.camera.width / 2 < options.min_level_size || last.camera.height / 2 < options.min_level_size) break;
    levels.push_back(Downsample(last));
  }

  ViewRefinement result;
  result.exposure = initial_exposure;
  Eigen::Matrix3d R = view.R;
  Eigen::Vector3d t = view.t;
  double gain[3], bias[3];
  for (int c = 0; c < 3; ++c) {
    gain[c] = initial_exposure.gain[c];
    bias[c] = initial_exposure.bias[c];
  }
  const glue::RobustLoss loss = glue::ParseRobustLoss(options.loss);

  auto full_cost = [&](const Eigen::Matrix3d& Rc, const Eigen::Vector3d& tc, double* psnr) {
    LevelProblem p(gaussians, options, levels[0], Rc, tc);
    double x[12] = {0, 0, 0, 0, 0, 0, gain[0], gain[1], gain[2], bias[0], bias[1], bias[2]};
    const double cost = p.CostAndGradient(x, nullptr);
    double se = 0;
    for (size_t px = 0; px < levels[0].valid.size(); ++px) {
      if (!levels[0].valid[px]) continue;
      for (int c = 0; c < 3; ++c) {
        const double r = gain[c] * p.rgb()[3 * px + c] + bias[c] - levels[0].target[3 * px + c];
        se += r * r;
      }
    }
    *psnr = PsnrFromMse(se / (3.0 * double(levels[0].num_valid)));
    result.renders += p.renders();
    return cost / double(levels[0].num_valid);
  };
  result.initial_cost = full_cost(R, t, &result.initial_psnr);

  double depth = 0;
  for (int l = int(levels.size()) - 1; l >= 0; --l) {
    const Level& level = levels[l];
    LevelProblem problem(gaussians, options, level, R, t);
    if (depth == 0) {
      depth = problem.MeanDepth();
      if (problem.covered() < 0.1) {
        throw Error(view.name + ": the model covers only " + std::to_string(int(100 * problem.covered())) +
                    "% of the view");
      }
    }
    const double scale = double(1 << l);
    problem.SetSteps(options.rotation_step * scale, options.translation_step * depth * scale);
    double xi[6] = {0, 0, 0, 0, 0, 0};
    glue::SolverSettings settings;
    settings.max_iterations = options.max_iterations;
    settings.function_tolerance = 1e-9;
    settings.parameter_tolerance = 1e-9;
    glue::SolverReport report;
    if (options.jacobian == RefineJacobian::kNumeric) {
      glue::DenseResidualProblem lsq;
      lsq.parameter_block_sizes = {6, 3, 3};
      lsq.parameter_blocks = {xi, gain, bias};
      lsq.constant_blocks = {!options.refine_pose, !options.refine_exposure, !options.refine_exposure};
      lsq.num_groups = level.camera.width * level.camera.height;
      lsq.group_size = 3;
      lsq.loss = loss;
      lsq.loss_scale = options.loss_scale;
      lsq.evaluate = [&](const double* const* params, double* residuals, double** jacobians) {
        return problem.Evaluate(params, residuals, jacobians);
      };
      report = glue::SolveDenseResidualProblem(lsq, settings);
    } else {
      double x[12] = {0, 0, 0, 0, 0, 0, gain[0], gain[1], gain[2], bias[0], bias[1], bias[2]};
      glue::FirstOrderProblem fo;
      fo.num_parameters = 12;
      fo.evaluate = [&](const double* xv, double* cost, double* gradient) {
        *cost = problem.CostAndGradient(xv, gradient);
        if (gradient) {
          if (!options.refine_pose) std::fill_n(gradient, 6, 0.0);
          if (!options.refine_exposure) std::fill_n(gradient + 6, 6, 0.0);
        }
        return true;
      };
      settings.max_iterations = 4 * options.max_iterations;  // first order: more, cheaper steps
      report = glue::SolveFirstOrderProblem(fo, x, settings);
      std::copy_n(x, 6, xi);
      std::copy_n(x + 6, 3, gain);
      std::copy_n(x + 9, 3, bias);
    }
    if (!report.usable)
      throw Error(view.name + ": Ceres failed at pyramid level " + std::to_string(l) + ": " + report.message);
    result.iterations += report.iterations;
    result.renders += problem.renders();
    const Eigen::Matrix3d E = ExpSO3(Eigen::Vector3d(xi[0], xi[1], xi[2]));
    R = E * R;
    t = E * t + Eigen::Vector3d(xi[3], xi[4], xi[5]);
  }
  for (int c = 0; c < 3; ++c) {
    result.exposure.gain[c] = gain[c];
    result.exposure.bias[c] = bias[c];
  }
  result.final_cost = full_cost(R, t, &result.final_psnr);
  // Keep R orthonormal to double precision.
  result.R = Eigen::Quaterniond(R).normalized().toRotationMatrix();
  result.t = t;
  const double c = std::clamp(((view.R.transpose() * result.R).trace() - 1.0) / 2.0, -1.0, 1.0);
  result.rotation_change_deg = std::acos(c) * 180.0 / M_PI;
  result.translation_change = (view.Center() - (-result.R.transpose() * result.t)).norm();
  return result;
}

}  // namespace smokegs::refine
