// Ceres adapter: the only code that touches Ceres APIs. Three problem shapes cover every
// refinement job of src/refine:
//  * SolveSim3: robust similarity alignment of point pairs (autodiff, quaternion manifold);
//  * SolveDenseResidualProblem: robust least squares whose residuals and Jacobians are
//    produced all at once by a callback (one render gives every pixel), split into
//    residual groups so that the robust loss applies per group (per pixel / per sample);
//  * SolveFirstOrderProblem: L-BFGS on a scalar cost with a callback gradient (for
//    renderers that give vector-Jacobian products only, i.e. a backward pass).
#pragma once

#include <functional>
#include <string>
#include <vector>

#include <Eigen/Core>

namespace smokegs::glue {

enum class RobustLoss { kTrivial, kHuber, kCauchy };

// "none"/"trivial"/"squared", "huber", "cauchy"; throws smokegs::Error otherwise.
RobustLoss ParseRobustLoss(const std::string& name);

struct SolverSettings {
  int max_iterations = 50;
  double function_tolerance = 1e-10;
  double gradient_tolerance = 1e-12;
  double parameter_tolerance = 1e-10;
  bool verbose = false;
};

struct SolverReport {
  double initial_cost = 0;  // Ceres' cost: 1/2 sum of rho(squared group norms)
  double final_cost = 0;
  int iterations = 0;   // Ceres iterations (successful + unsuccessful steps)
  int evaluations = 0;  // callback evaluations
  bool usable = false;  // Ceres' IsSolutionUsable()
  std::string message;  // Ceres' termination message
};

// dst_i ~ exp(log_scale) * R(q) * src_i + t with loss rho(|r_i|^2) (loss_scale in the units
// of dst). q = (w, x, y, z) is kept unit on Ceres' quaternion manifold.
SolverReport SolveSim3(const std::vector<Eigen::Vector3d>& src, const std::vector<Eigen::Vector3d>& dst,
                       RobustLoss loss, double loss_scale, double* log_scale, double quat_wxyz[4],
                       double translation[3], const SolverSettings& settings);

struct DenseResidualProblem {
  std::vector<int> parameter_block_sizes;
  std::vector<double*> parameter_blocks;  // updated in place
  std::vector<bool> constant_blocks;      // empty = none constant
  int num_groups = 0;                     // robust loss applies to each group's norm
  int group_size = 1;
  // Fills residuals[num_groups * group_size] and, where jacobians[b] is not null, the
  // row-major Jacobian [num_groups * group_size][parameter_block_sizes[b]] of block b.
  // Return false when the parameters cannot be evaluated (Ceres then shrinks the step).
  std::function<bool(const double* const* parameters, double* residuals, double** jacobians)> evaluate;
  RobustLoss loss = RobustLoss::kTrivial;
  double loss_scale = 1.0;
};

// Levenberg-Marquardt with dense normal equations (few parameters, many residuals). The
// callback is invoked once per distinct parameter vector (results are cached across the
// per-group cost functions).
SolverReport SolveDenseResidualProblem(const DenseResidualProblem& problem, const SolverSettings& settings);

struct FirstOrderProblem {
  int num_parameters = 0;
  // cost and, when gradient is not null, its gradient [num_parameters].
  std::function<bool(const double* x, double* cost, double* gradient)> evaluate;
};

// L-BFGS with a Wolfe line search.
SolverReport SolveFirstOrderProblem(const FirstOrderProblem& problem, double* x, const SolverSettings& settings);

}  // namespace smokegs::glue
