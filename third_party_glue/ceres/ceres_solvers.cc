#include "third_party_glue/ceres/ceres_solvers.h"

#include <algorithm>
#include <cstring>
#include <memory>

#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include "smokegs/io/error.h"

namespace smokegs::glue {
namespace {

std::unique_ptr<ceres::LossFunction> MakeLoss(RobustLoss loss, double scale) {
  switch (loss) {
    case RobustLoss::kHuber: return std::make_unique<ceres::HuberLoss>(scale);
    case RobustLoss::kCauchy: return std::make_unique<ceres::CauchyLoss>(scale);
    case RobustLoss::kTrivial: break;
  }
  return nullptr;
}

void FillReport(const ceres::Solver::Summary& summary, SolverReport* report) {
  report->initial_cost = summary.initial_cost;
  report->final_cost = summary.final_cost;
  report->iterations = summary.num_successful_steps + summary.num_unsuccessful_steps;
  report->usable = summary.IsSolutionUsable();
  report->message = summary.message;
}

ceres::Solver::Options LeastSquaresOptions(const SolverSettings& settings) {
  ceres::Solver::Options options;
  options.linear_solver_type = ceres::DENSE_NORMAL_CHOLESKY;
  options.max_num_iterations = settings.max_iterations;
  options.function_tolerance = settings.function_tolerance;
  options.gradient_tolerance = settings.gradient_tolerance;
  options.parameter_tolerance = settings.parameter_tolerance;
  options.minimizer_progress_to_stdout = settings.verbose;
  options.logging_type = settings.verbose ? ceres::PER_MINIMIZER_ITERATION : ceres::SILENT;
  options.num_threads = 1;  // the callbacks are themselves parallel (and cache-shared)
  return options;
}

struct Sim3Residual {
  Sim3Residual(const Eigen::Vector3d& src, const Eigen::Vector3d& dst) : src(src), dst(dst) {}
  template <typename T>
  bool operator()(const T* log_scale, const T* q, const T* t, T* residual) const {
    const T p[3] = {T(src.x()), T(src.y()), T(src.z())};
    T rp[3];
    ceres::UnitQuaternionRotatePoint(q, p, rp);
    const T s = exp(log_scale[0]);
    for (int k = 0; k < 3; ++k) residual[k] = s * rp[k] + t[k] - T(dst[k]);
    return true;
  }
  Eigen::Vector3d src, dst;
};

// One evaluation of the dense callback, shared by every group's cost function. Ceres
// evaluates all residual blocks at one parameter vector before moving on (num_threads =
// 1), so a cache keyed by the parameter values costs one callback per vector.
class DenseEvaluationCache {
 public:
  explicit DenseEvaluationCache(const DenseResidualProblem& problem) : problem_(problem) {
    size_t total = 0;
    for (int size : problem.parameter_block_sizes) {
      offsets_.push_back(total);
      total += size;
    }
    values_.assign(total, 0.0);
    const size_t rows = size_t(problem.num_groups) * problem.group_size;
    residuals_.assign(rows, 0.0);
    jacobians_.resize(problem.parameter_block_sizes.size());
    for (size_t b = 0; b < jacobians_.size(); ++b) {
      jacobians_[b].assign(rows * problem.parameter_block_sizes[b], 0.0);
    }
  }

  // Makes the cache hold the evaluation at `parameters` (with Jacobians if needed).
  bool Ensure(const double* const* parameters, bool need_jacobians) {
    bool same = valid_;
    for (size_t b = 0; same && b < offsets_.size(); ++b) {
      same = std::memcmp(values_.data() + offsets_[b], parameters[b],
                         sizeof(double) * problem_.parameter_block_sizes[b]) == 0;
    }
    if (same && (has_jacobians_ || !need_jacobians)) return ok_;
    for (size_t b = 0; b < offsets_.size(); ++b) {
      std::memcpy(values_.data() + offsets_[b], parameters[b], sizeof(double) * problem_.parameter_block_sizes[b]);
    }
    std::vector<double*> jac(offsets_.size(), nullptr);
    if (need_jacobians) {
      for (size_t b = 0; b < jac.size(); ++b) jac[b] = jacobians_[b].data();
    }
    std::vector<const double*> params(offsets_.size());
    for (size_t b = 0; b < params.size(); ++b) params[b] = values_.data() + offsets_[b];
    ok_ = problem_.evaluate(params.data(), residuals_.data(), need_jacobians ? jac.data() : nullptr);
    ++evaluations_;
    valid_ = true;
    has_jacobians_ = need_jacobians;
    return ok_;
  }

  const double* residuals(int group) const { return residuals_.data() + size_t(group) * problem_.group_size; }
  const double* jacobian(size_t block, int group) const {
    return jacobians_[block].data() + size_t(group) * problem_.group_size * problem_.parameter_block_sizes[block];
  }
  int evaluations() const { return evaluations_; }

 private:
  const DenseResidualProblem& problem_;
  std::vector<size_t> offsets_;
  std::vector<double> values_;
  std::vector<double> residuals_;
  std::vector<std::vector<double>> jacobians_;
  bool valid_ = false, has_jacobians_ = false, ok_ = false;
  int evaluations_ = 0;
};

class GroupCost : public ceres::CostFunction {
 public:
  GroupCost(DenseEvaluationCache* cache, const DenseResidualProblem& problem, int group)
      : cache_(cache), group_(group) {
    set_num_residuals(problem.group_size);
    *mutable_parameter_block_sizes() =
        std::vector<int32_t>(problem.parameter_block_sizes.begin(), problem.parameter_block_sizes.end());
  }
  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override {
    if (!cache_->Ensure(parameters, jacobians != nullptr)) return false;
    const int rows = num_residuals();
    std::copy_n(cache_->residuals(group_), rows, residuals);
    if (jacobians != nullptr) {
      for (size_t b = 0; b < parameter_block_sizes().size(); ++b) {
        if (jacobians[b] == nullptr) continue;
        std::copy_n(cache_->jacobian(b, group_), size_t(rows) * parameter_block_sizes()[b], jacobians[b]);
      }
    }
    return true;
  }

 private:
  DenseEvaluationCache* cache_;
  int group_;
};

class FirstOrderAdapter : public ceres::FirstOrderFunction {
 public:
  explicit FirstOrderAdapter(const FirstOrderProblem& problem) : problem_(problem) {}
  bool Evaluate(const double* parameters, double* cost, double* gradient) const override {
    ++evaluations_;
    return problem_.evaluate(parameters, cost, gradient);
  }
  int NumParameters() const override { return problem_.num_parameters; }
  int evaluations() const { return evaluations_; }

 private:
  const FirstOrderProblem& problem_;
  mutable int evaluations_ = 0;
};

}  // namespace

RobustLoss ParseRobustLoss(const std::string& name) {
  if (name == "none" || name == "trivial" || name == "squared") return RobustLoss::kTrivial;
  if (name == "huber") return RobustLoss::kHuber;
  if (name == "cauchy") return RobustLoss::kCauchy;
  throw Error("unknown robust loss '" + name + "' (expected none, huber or cauchy)");
}

SolverReport SolveSim3(const std::vector<Eigen::Vector3d>& src, const std::vector<Eigen::Vector3d>& dst,
                       RobustLoss loss, double loss_scale, double* log_scale, double quat_wxyz[4],
                       double translation[3], const SolverSettings& settings) {
  if (src.size() != dst.size() || src.empty()) {
    throw Error("SolveSim3: need equally many (and at least one) source and target points");
  }
  std::unique_ptr<ceres::LossFunction> loss_function = MakeLoss(loss, loss_scale);
  ceres::Problem::Options problem_options;
  problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(problem_options);
  for (size_t i = 0; i < src.size(); ++i) {
    problem.AddResidualBlock(
        new ceres::AutoDiffCostFunction<Sim3Residual, 3, 1, 4, 3>(new Sim3Residual(src[i], dst[i])),
        loss_function.get(), log_scale, quat_wxyz, translation);
  }
  problem.SetManifold(quat_wxyz, new ceres::QuaternionManifold());
  ceres::Solver::Options options = LeastSquaresOptions(settings);
  options.linear_solver_type = ceres::DENSE_QR;
  ceres::Solver::Summary summary;
  ceres::Solve(options, &problem, &summary);
  SolverReport report;
  FillReport(summary, &report);
  report.evaluations = summary.num_residual_evaluations;
  return report;
}

SolverReport SolveDenseResidualProblem(const DenseResidualProblem& problem, const SolverSettings& settings) {
  if (problem.parameter_blocks.size() != problem.parameter_block_sizes.size() || problem.parameter_blocks.empty() ||
      problem.num_groups <= 0 || problem.group_size <= 0 || !problem.evaluate) {
    throw Error("SolveDenseResidualProblem: malformed problem (no groups, parameters or callback)");
  }
  DenseEvaluationCache cache(problem);
  std::unique_ptr<ceres::LossFunction> loss_function = MakeLoss(problem.loss, problem.loss_scale);
  ceres::Problem::Options problem_options;
  problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem ceres_problem(problem_options);
  for (int g = 0; g < problem.num_groups; ++g) {
    ceres_problem.AddResidualBlock(new GroupCost(&cache, problem, g), loss_function.get(), problem.parameter_blocks);
  }
  for (size_t b = 0; b < problem.constant_blocks.size(); ++b) {
    if (problem.constant_blocks[b]) ceres_problem.SetParameterBlockConstant(problem.parameter_blocks[b]);
  }
  ceres::Solver::Summary summary;
  ceres::Solve(LeastSquaresOptions(settings), &ceres_problem, &summary);
  SolverReport report;
  FillReport(summary, &report);
  report.evaluations = cache.evaluations();
  return report;
}

SolverReport SolveFirstOrderProblem(const FirstOrderProblem& problem, double* x, const SolverSettings& settings) {
  if (problem.num_parameters <= 0 || !problem.evaluate) {
    throw Error("SolveFirstOrderProblem: malformed problem (no parameters or callback)");
  }
  auto* adapter = new FirstOrderAdapter(problem);
  ceres::GradientProblem gradient_problem(adapter);  // takes ownership
  ceres::GradientProblemSolver::Options options;
  options.line_search_direction_type = ceres::LBFGS;
  options.max_num_iterations = settings.max_iterations;
  options.function_tolerance = settings.function_tolerance;
  options.gradient_tolerance = settings.gradient_tolerance;
  options.parameter_tolerance = settings.parameter_tolerance;
  options.minimizer_progress_to_stdout = settings.verbose;
  options.logging_type = settings.verbose ? ceres::PER_MINIMIZER_ITERATION : ceres::SILENT;
  ceres::GradientProblemSolver::Summary summary;
  ceres::Solve(options, gradient_problem, x, &summary);
  SolverReport report;
  report.initial_cost = summary.initial_cost;
  report.final_cost = summary.final_cost;
  report.iterations = static_cast<int>(summary.iterations.size()) - 1;
  report.evaluations = adapter->evaluations();
  report.usable = summary.IsSolutionUsable();
  report.message = summary.message;
  return report;
}

}  // namespace smokegs::glue
