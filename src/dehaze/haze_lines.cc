#include "smokegs/dehaze/haze_lines.h"

#include <tbb/parallel_for.h>
#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <map>
#include <string>

#include "smokegs/io/error.h"
#include "smokegs/io/image.h"

namespace smokegs::dehaze {

void HazeLinesOptions::Check() const {
  if (!(linearize >= 1 && linearize <= 4)) throw Error("haze lines: linearize must be in [1, 4]");
  if (!(clip > 0 && clip <= 1)) throw Error("haze lines: clip must be in (0, 1]");
  if (min_views < 2) throw Error("haze lines: min_views must be >= 2");
  if (!(min_spread >= 0)) throw Error("haze lines: min_spread must be >= 0");
  if (!(min_alignment >= 0 && min_alignment <= 1)) throw Error("haze lines: min_alignment must be in [0, 1]");
}

std::vector<std::vector<Airlight>> SampleTrackColours(const Reconstruction& model,
                                                      const std::vector<std::filesystem::path>& frames) {
  std::map<std::string, std::filesystem::path> by_name;
  for (const auto& f : frames) by_name[f.filename().string()] = f;
  std::vector<std::pair<const Image*, std::filesystem::path>> todo;  // in the model's image order
  for (const auto& [image_id, image] : model.images) {
    const auto frame = by_name.find(std::filesystem::path(image.name).filename().string());
    if (frame != by_name.end()) todo.emplace_back(&image, frame->second);
  }
  // Frames are read in parallel (one per thread at a time); the samples are merged in image
  // order, so the result does not depend on the threads.
  std::vector<std::vector<std::pair<uint64_t, Airlight>>> samples(todo.size());
  tbb::parallel_for(size_t(0), todo.size(), [&](size_t k) {
    const RgbImage rgb = ReadImage(todo[k].second);
    for (const Point2D& p : todo[k].first->points2D) {
      if (!p.HasPoint3D()) continue;
      const double x = std::floor(p.x), y = std::floor(p.y);  // pixel (x, y) spans [x, x + 1)
      if (x < 0 || y < 0 || x >= rgb.width || y >= rgb.height) continue;
      const size_t i = 3 * (size_t(y) * rgb.width + size_t(x));
      samples[k].push_back({p.point3D_id, {rgb.data[i], rgb.data[i + 1], rgb.data[i + 2]}});
    }
  });
  std::map<uint64_t, size_t> index;  // point3D id -> row
  std::vector<std::vector<Airlight>> colours;
  for (const auto& image_samples : samples) {
    for (const auto& [id, colour] : image_samples) {
      auto [it, added] = index.emplace(id, colours.size());
      if (added) colours.emplace_back();
      colours[it->second].push_back(colour);
    }
  }
  return colours;
}

HazeLinesFit IntersectHazeLines(const std::vector<std::vector<Airlight>>& colours, const HazeLinesOptions& options) {
  options.Check();
  Eigen::Matrix3d normal = Eigen::Matrix3d::Zero();
  Eigen::Vector3d rhs = Eigen::Vector3d::Zero();
  HazeLinesFit fit;
  std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>> lines;  // (mean, direction)
  for (const std::vector<Airlight>& samples : colours) {
    if (int(samples.size()) < options.min_views) continue;
    bool clipped = false;
    Eigen::MatrixXd c(samples.size(), 3);
    for (size_t k = 0; k < samples.size(); ++k) {
      for (int ch = 0; ch < 3; ++ch) {
        clipped |= samples[k][ch] >= options.clip;
        c(k, ch) = std::pow(std::max(double(samples[k][ch]), 0.0), options.linearize);
      }
    }
    if (clipped) continue;
    const Eigen::RowVector3d mean = c.colwise().mean();
    const Eigen::Matrix3d scatter = (c.rowwise() - mean).transpose() * (c.rowwise() - mean) / double(samples.size());
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(scatter);
    const double spread = std::sqrt(std::max(eig.eigenvalues()(2), 0.0));
    if (spread < options.min_spread || spread == 0) continue;
    const Eigen::Vector3d v = eig.eigenvectors().col(2);
    // Squared distance of A to the line m + s v is |(I - v v^T)(A - m)|^2.
    const Eigen::Matrix3d projector = Eigen::Matrix3d::Identity() - v * v.transpose();
    normal += spread * projector;
    rhs += spread * projector * mean.transpose();
    lines.emplace_back(mean.transpose(), v);
    ++fit.lines;
  }
  if (fit.lines < 3) {
    throw Error("haze lines: only " + std::to_string(fit.lines) +
                " points seen in enough frames with a colour change (need 3)");
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(normal);
  fit.condition = eig.eigenvalues()(0) / eig.eigenvalues()(2);
  if (!(fit.condition > 1e-6)) throw Error("haze lines: the lines are (nearly) parallel; no intersection");
  const Eigen::Vector3d a = normal.ldlt().solve(rhs);
  for (int ch = 0; ch < 3; ++ch) fit.point[ch] = float(a(ch));
  std::vector<double> cosines;
  for (const auto& [mean, v] : lines) {
    const Eigen::Vector3d to_point = a - mean;
    cosines.push_back(to_point.norm() > 0 ? std::abs(v.dot(to_point)) / to_point.norm() : 1.0);
  }
  std::nth_element(cosines.begin(), cosines.begin() + cosines.size() / 2, cosines.end());
  fit.alignment = cosines[cosines.size() / 2];
  if (fit.alignment < options.min_alignment) {
    throw Error("haze lines: the lines do not meet (median |cos| " + std::to_string(fit.alignment) + " < " +
                std::to_string(options.min_alignment) + "): no common airlight in the frames' colour changes");
  }
  return fit;
}

Airlight AirlightFromHazeLines(const HazeLinesFit& fit, const Airlight& estimate, double linearize) {
  const float top = *std::max_element(fit.point.begin(), fit.point.end());
  if (!(top > 0) || std::any_of(fit.point.begin(), fit.point.end(), [](float x) { return !(x > 0); })) {
    throw Error("haze lines: the intersection is not a colour (a channel <= 0)");
  }
  const float brightest = *std::max_element(estimate.begin(), estimate.end());
  Airlight a;
  for (int ch = 0; ch < 3; ++ch) a[ch] = brightest * float(std::pow(fit.point[ch] / top, 1.0 / linearize));
  return a;
}

}  // namespace smokegs::dehaze
