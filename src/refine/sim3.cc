#include "smokegs/refine/sim3.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <random>

#include <Eigen/Geometry>
#include <Eigen/SVD>

#include "smokegs/io/error.h"
#include "third_party_glue/ceres/ceres_solvers.h"

namespace smokegs::refine {
namespace {

// Singular values of the centred points (descending).
Eigen::Vector3d SpreadSingularValues(const std::vector<Eigen::Vector3d>& points) {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& p : points) mean += p;
  mean /= double(points.size());
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
  for (const auto& p : points) scatter += (p - mean) * (p - mean).transpose();
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(scatter);
  return svd.singularValues().cwiseMax(0.0).cwiseSqrt();
}

bool IsCollinear(const std::vector<Eigen::Vector3d>& points, double ratio) {
  const Eigen::Vector3d s = SpreadSingularValues(points);
  return !(s[0] > 0) || s[1] <= ratio * s[0];
}

// Umeyama without checks (callers guarantee >= 3 non-collinear points).
Sim3 Umeyama(const std::vector<Eigen::Vector3d>& src, const std::vector<Eigen::Vector3d>& dst) {
  Eigen::Matrix3Xd a(3, src.size()), b(3, dst.size());
  for (size_t i = 0; i < src.size(); ++i) {
    a.col(i) = src[i];
    b.col(i) = dst[i];
  }
  const Eigen::Matrix4d T = Eigen::umeyama(a, b, true);
  Sim3 s;
  const Eigen::Matrix3d sR = T.topLeftCorner<3, 3>();
  s.scale = std::cbrt(sR.determinant());
  s.rotation = sR / s.scale;
  s.translation = T.topRightCorner<3, 1>();
  return s;
}

double RmsSpread(const std::vector<Eigen::Vector3d>& points) {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& p : points) mean += p;
  mean /= double(points.size());
  double sum = 0;
  for (const auto& p : points) sum += (p - mean).squaredNorm();
  return std::sqrt(sum / double(points.size()));
}

}  // namespace

Sim3 Sim3::Inverse() const {
  Sim3 inv;
  inv.scale = 1.0 / scale;
  inv.rotation = rotation.transpose();
  inv.translation = -inv.scale * (inv.rotation * translation);
  return inv;
}

Eigen::Matrix4d Sim3::Matrix() const {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.topLeftCorner<3, 3>() = scale * rotation;
  m.topRightCorner<3, 1>() = translation;
  return m;
}

void CheckSim3Observable(const std::vector<Eigen::Vector3d>& src, const std::vector<Eigen::Vector3d>& dst,
                         double collinear_ratio, const std::string& what) {
  if (src.size() != dst.size()) {
    throw Error(what + ": " + std::to_string(src.size()) + " source but " + std::to_string(dst.size()) +
                " target points");
  }
  if (src.size() < 3) {
    throw Error(what + ": a similarity transform needs at least 3 matched cameras, got " + std::to_string(src.size()));
  }
  for (size_t i = 0; i < src.size(); ++i) {
    if (!src[i].allFinite() || !dst[i].allFinite()) {
      throw Error(what + ": non-finite camera centre at match " + std::to_string(i));
    }
  }
  if (IsCollinear(src, collinear_ratio)) {
    throw Error(what +
                ": the source camera centres are collinear (or coincident); the "
                "rotation about their line is unobservable");
  }
  if (IsCollinear(dst, collinear_ratio)) {
    throw Error(what +
                ": the reference camera centres are collinear (or coincident); the "
                "rotation about their line is unobservable");
  }
}

Sim3 EstimateSim3Umeyama(const std::vector<Eigen::Vector3d>& src, const std::vector<Eigen::Vector3d>& dst) {
  CheckSim3Observable(src, dst, 1e-3, "Umeyama");
  return Umeyama(src, dst);
}

void Sim3AlignmentOptions::Check() const {
  if (!(max_error >= 0) || !std::isfinite(max_error)) throw Error("Align.max_error must be >= 0");
  if (!(max_error_fraction > 0)) throw Error("Align.max_error_fraction must be > 0");
  if (ransac_iterations < 0) throw Error("Align.ransac_iterations must be >= 0");
  if (max_iterations < 1) throw Error("Align.max_iterations must be >= 1");
  if (!(collinear_ratio > 0 && collinear_ratio < 1)) throw Error("Align.collinear_ratio must be in (0, 1)");
  glue::ParseRobustLoss(loss);
}

namespace {

using Points = std::vector<Eigen::Vector3d>;

// Indices i with |s * src_i - dst_i| <= max_error.
std::vector<size_t> InliersOf(const Sim3& s, const Points& src, const Points& dst, double max_error) {
  std::vector<size_t> inliers;
  for (size_t i = 0; i < src.size(); ++i) {
    if ((s * src[i] - dst[i]).norm() <= max_error) inliers.push_back(i);
  }
  return inliers;
}

void Select(const std::vector<size_t>& indices, const Points& src, const Points& dst, Points* sel_src,
            Points* sel_dst) {
  sel_src->clear();
  sel_dst->clear();
  for (size_t i : indices) {
    sel_src->push_back(src[i]);
    sel_dst->push_back(dst[i]);
  }
}

// RANSAC over minimal samples (the closed form on all matches is pulled by outliers): the
// inliers of the best sample (most inliers, then least summed error); empty if none has 3.
std::vector<size_t> RansacInliers(const Points& src, const Points& dst, double max_error,
                                  const Sim3AlignmentOptions& options) {
  const size_t n = src.size();
  if (options.ransac_iterations <= 0 || n <= 3) return {};
  std::mt19937_64 rng(options.seed);
  std::uniform_int_distribution<size_t> pick(0, n - 1);
  size_t best = 0;
  double best_err = 0;
  Sim3 best_sim3;
  for (int it = 0; it < options.ransac_iterations; ++it) {
    size_t i0 = pick(rng), i1 = pick(rng), i2 = pick(rng);
    if (i0 == i1 || i0 == i2 || i1 == i2) continue;
    const Points s = {src[i0], src[i1], src[i2]};
    const Points d = {dst[i0], dst[i1], dst[i2]};
    if (IsCollinear(s, 0.05) || IsCollinear(d, 0.05)) continue;
    const Sim3 candidate = Umeyama(s, d);
    size_t count = 0;
    double err = 0;
    for (size_t i = 0; i < n; ++i) {
      const double e = (candidate * src[i] - dst[i]).norm();
      if (e <= max_error) {
        ++count;
        err += e;
      }
    }
    if (count > best || (count == best && err < best_err)) {
      best = count;
      best_err = err;
      best_sim3 = candidate;
    }
  }
  return best >= 3 ? InliersOf(best_sim3, src, dst, max_error) : std::vector<size_t>{};
}

// One Ceres fit of result->sim3 to the matches `inliers`, with a Cauchy-type loss scaled
// to their noise (1.5 x median error).
void FitSim3(const Points& src, const Points& dst, const std::vector<size_t>& inliers,
             const Sim3AlignmentOptions& options, bool first_round, Sim3AlignmentResult* result) {
  Points fit_src, fit_dst;
  Select(inliers, src, dst, &fit_src, &fit_dst);
  std::vector<double> errs;
  for (size_t i : inliers) errs.push_back((result->sim3 * src[i] - dst[i]).norm());
  std::nth_element(errs.begin(), errs.begin() + errs.size() / 2, errs.end());
  const double loss_scale = std::max(1.5 * errs[errs.size() / 2], 1e-9 * result->max_error);
  double log_scale = std::log(result->sim3.scale);
  const Eigen::Quaterniond q0(result->sim3.rotation);
  double q[4] = {q0.w(), q0.x(), q0.y(), q0.z()};
  double t[3] = {result->sim3.translation.x(), result->sim3.translation.y(), result->sim3.translation.z()};
  glue::SolverSettings settings;
  settings.max_iterations = options.max_iterations;
  settings.function_tolerance = 1e-15;
  settings.parameter_tolerance = 1e-15;
  const glue::SolverReport report =
      glue::SolveSim3(fit_src, fit_dst, glue::ParseRobustLoss(options.loss), loss_scale, &log_scale, q, t, settings);
  if (!report.usable) throw Error("Sim3 alignment: Ceres failed: " + report.message);
  result->sim3.scale = std::exp(log_scale);
  result->sim3.rotation = Eigen::Quaterniond(q[0], q[1], q[2], q[3]).normalized().toRotationMatrix();
  result->sim3.translation = Eigen::Vector3d(t[0], t[1], t[2]);
  if (first_round) result->initial_cost = report.initial_cost;
  result->final_cost = report.final_cost;
  result->iterations += report.iterations;
}

// Per-match errors, inlier flags and RMS of the final transform.
void ScoreAlignment(const Points& src, const Points& dst, Sim3AlignmentResult* result) {
  const size_t n = src.size();
  double sum_in = 0, sum_all = 0;
  result->errors.resize(n);
  result->inlier.resize(n);
  for (size_t i = 0; i < n; ++i) {
    const double e = (result->sim3 * src[i] - dst[i]).norm();
    result->errors[i] = e;
    result->inlier[i] = e <= result->max_error;
    sum_all += e * e;
    if (result->inlier[i]) {
      ++result->num_inliers;
      sum_in += e * e;
    }
  }
  result->rms_all = std::sqrt(sum_all / double(n));
  result->rms_inliers = result->num_inliers ? std::sqrt(sum_in / double(result->num_inliers)) : 0;
}

}  // namespace

Sim3AlignmentResult AlignPointSets(const std::vector<Eigen::Vector3d>& src, const std::vector<Eigen::Vector3d>& dst,
                                   const Sim3AlignmentOptions& options) {
  options.Check();
  CheckSim3Observable(src, dst, options.collinear_ratio, "Sim3 alignment");
  const size_t n = src.size();
  Sim3AlignmentResult result;
  result.max_error = options.max_error > 0 ? options.max_error : options.max_error_fraction * RmsSpread(dst);
  if (!(result.max_error > 0)) throw Error("Sim3 alignment: reference cameras have no spread");

  std::vector<size_t> inliers = RansacInliers(src, dst, result.max_error, options);
  Points in_src, in_dst;
  Select(inliers, src, dst, &in_src, &in_dst);
  if (in_src.size() >= 3 && !IsCollinear(in_src, options.collinear_ratio) &&
      !IsCollinear(in_dst, options.collinear_ratio)) {
    result.initial = Umeyama(in_src, in_dst);
  } else {
    result.initial = Umeyama(src, dst);
  }

  // Ceres on the inliers: near least squares for them, bounded influence for mislabelled
  // ones. Matches are then relabelled against max_error over all of them and the
  // refinement repeated until the inlier set is stable (at most 4 rounds).
  if (inliers.size() < 3) {
    inliers.clear();
    for (size_t i = 0; i < n; ++i) inliers.push_back(i);
  }
  result.sim3 = result.initial;
  for (int round = 0; round < 4; ++round) {
    FitSim3(src, dst, inliers, options, round == 0, &result);
    std::vector<size_t> relabelled = InliersOf(result.sim3, src, dst, result.max_error);
    if (relabelled == inliers) break;
    Points rs, rd;
    Select(relabelled, src, dst, &rs, &rd);
    if (relabelled.size() < 3 || IsCollinear(rs, options.collinear_ratio) || IsCollinear(rd, options.collinear_ratio)) {
      break;  // keep the last well-posed fit; the result reports the inlier count
    }
    inliers = std::move(relabelled);
  }
  ScoreAlignment(src, dst, &result);
  return result;
}

std::vector<CameraCorrespondence> MatchCamerasByName(const Reconstruction& model, const std::vector<View>& reference) {
  auto collect = [&](auto key_of) {
    std::map<std::string, const View*> by_key;
    std::map<std::string, int> counts;
    for (const View& v : reference) {
      const std::string key = key_of(v.name);
      by_key[key] = &v;
      ++counts[key];
    }
    std::vector<CameraCorrespondence> matches;
    for (const auto& [id, image] : model.images) {
      const std::string key = key_of(image.name);
      auto it = by_key.find(key);
      if (it == by_key.end() || counts[key] != 1) continue;  // ambiguous stems never match
      matches.push_back({image.name, id, image.Center(), it->second->Center()});
    }
    return matches;
  };
  std::vector<CameraCorrespondence> exact = collect([](const std::string& s) { return s; });
  if (!exact.empty()) return exact;
  return collect([](const std::string& s) { return std::filesystem::path(s).stem().string(); });
}

Reconstruction TransformReconstruction(const Reconstruction& model, const Sim3& sim3) {
  Reconstruction out = model;
  for (auto& [id, image] : out.images) {
    const Eigen::Matrix3d R = image.Rotation() * sim3.rotation.transpose();
    const Eigen::Vector3d t = sim3.scale * image.Translation() - R * sim3.translation;
    image.qvec = RotationToQuaternion(R);
    image.tvec = {t.x(), t.y(), t.z()};
  }
  for (auto& [id, point] : out.points3D) {
    const Eigen::Vector3d x = sim3 * Eigen::Vector3d(point.xyz[0], point.xyz[1], point.xyz[2]);
    point.xyz = {x.x(), x.y(), x.z()};
  }
  return out;
}

ModelAlignment AlignModelToCameras(const Reconstruction& model, const std::vector<View>& reference,
                                   const Sim3AlignmentOptions& options, const std::string& model_name) {
  ModelAlignment alignment;
  alignment.matches = MatchCamerasByName(model, reference);
  if (model.images.empty()) throw Error(model_name + ": the model has no images");
  if (alignment.matches.size() < 3) {
    throw Error(model_name + ": only " + std::to_string(alignment.matches.size()) +
                " of its images match a reference camera by name; a similarity transform "
                "needs at least 3");
  }
  std::vector<Eigen::Vector3d> src, dst;
  for (const auto& m : alignment.matches) {
    src.push_back(m.model_center);
    dst.push_back(m.reference_center);
  }
  try {
    alignment.result = AlignPointSets(src, dst, options);
  } catch (const Error& e) {
    throw Error(model_name + ": " + e.what());
  }
  return alignment;
}

}  // namespace smokegs::refine
