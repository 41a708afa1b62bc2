#include "smokegs/refine/exposure.h"

#include <cmath>
#include <fstream>
#include <sstream>

#include <nlohmann/json.hpp>

#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "third_party_glue/ceres/ceres_solvers.h"

namespace smokegs::refine {

void Exposure::Apply(float* rgb, size_t num_pixels) const {
  const float g[3] = {float(gain[0]), float(gain[1]), float(gain[2])};
  const float b[3] = {float(bias[0]), float(bias[1]), float(bias[2])};
  for (size_t i = 0; i < num_pixels; ++i) {
    for (int c = 0; c < 3; ++c) rgb[3 * i + c] = g[c] * rgb[3 * i + c] + b[c];
  }
}

RgbImage Exposure::Applied(const RgbImage& image) const {
  RgbImage out = image;
  Apply(out.data.data(), out.num_pixels());
  return out;
}

void ExposureFitOptions::Check() const {
  glue::ParseRobustLoss(loss);
  if (!(loss_scale > 0)) throw Error("exposure loss_scale must be > 0");
  if (max_iterations < 1) throw Error("exposure max_iterations must be >= 1");
  if (!(clip_margin >= 0 && clip_margin < 0.5)) throw Error("exposure clip_margin must be in [0, 0.5)");
  if (min_samples < 2) throw Error("exposure min_samples must be >= 2");
}

ExposureFit FitAffineExposure(const RgbImage& source, const RgbImage& target, const ExposureFitOptions& options,
                              const FloatImage* mask, const std::string& what) {
  options.Check();
  if (source.empty() || target.empty()) throw Error(what + ": empty image");
  if (source.width != target.width || source.height != target.height) {
    throw Error(what + ": image sizes differ (" + std::to_string(source.width) + "x" + std::to_string(source.height) +
                " vs " + std::to_string(target.width) + "x" + std::to_string(target.height) + ")");
  }
  if (mask && (mask->width != source.width || mask->height != source.height)) {
    throw Error(what + ": mask size differs from the images");
  }
  // Usable samples per channel, gathered once: (source, target) pairs.
  const float lo = float(options.clip_margin), hi = float(1.0 - options.clip_margin);
  std::array<std::vector<float>, 3> xs, ys;
  for (size_t p = 0; p < source.num_pixels(); ++p) {
    if (mask && !(mask->data[p] > 0)) continue;
    for (int c = 0; c < 3; ++c) {
      const float x = source.data[3 * p + c], y = target.data[3 * p + c];
      if (!std::isfinite(x) || !std::isfinite(y) || x <= lo || x >= hi || y <= lo || y >= hi) continue;
      xs[c].push_back(x);
      ys[c].push_back(y);
    }
  }
  static const char* kChannel[3] = {"red", "green", "blue"};
  ExposureFit fit;
  for (int c = 0; c < 3; ++c) {
    fit.num_samples[c] = xs[c].size();
    if (xs[c].size() < options.min_samples) {
      throw Error(what + ": only " + std::to_string(xs[c].size()) + " unclipped " + kChannel[c] + " samples (need " +
                  std::to_string(options.min_samples) + ")");
    }
    double mean = 0, var = 0;
    for (float x : xs[c]) mean += x;
    mean /= double(xs[c].size());
    for (float x : xs[c]) var += (x - mean) * (x - mean);
    if (!(std::sqrt(var / double(xs[c].size())) > 1e-4)) {
      throw Error(what + ": the source is flat in " + kChannel[c] + "; its gain is unobservable");
    }
  }

  // One problem, six parameters; each (pixel, channel) sample is its own residual group so
  // the Huber loss acts per sample. Residual order: all red samples, then green, then blue.
  double gain[3] = {1, 1, 1}, bias[3] = {0, 0, 0};
  size_t offsets[4] = {0, xs[0].size(), xs[0].size() + xs[1].size(), 0};
  offsets[3] = offsets[2] + xs[2].size();
  glue::DenseResidualProblem problem;
  problem.parameter_block_sizes = {3, 3};
  problem.parameter_blocks = {gain, bias};
  problem.num_groups = int(offsets[3]);
  problem.group_size = 1;
  problem.loss = glue::ParseRobustLoss(options.loss);
  problem.loss_scale = options.loss_scale;
  problem.evaluate = [&](const double* const* params, double* residuals, double** jacobians) {
    for (int c = 0; c < 3; ++c) {
      const double g = params[0][c], b = params[1][c];
      for (size_t i = 0; i < xs[c].size(); ++i) {
        const size_t row = offsets[c] + i;
        residuals[row] = g * xs[c][i] + b - ys[c][i];
        if (jacobians) {
          for (int k = 0; k < 3; ++k) {
            if (jacobians[0]) jacobians[0][3 * row + k] = k == c ? xs[c][i] : 0.0;
            if (jacobians[1]) jacobians[1][3 * row + k] = k == c ? 1.0 : 0.0;
          }
        }
      }
    }
    return true;
  };
  glue::SolverSettings settings;
  settings.max_iterations = options.max_iterations;
  glue::SolverReport report = glue::SolveDenseResidualProblem(problem, settings);
  if (!report.usable) throw Error(what + ": Ceres failed: " + report.message);
  fit.initial_cost = report.initial_cost;
  fit.iterations = report.iterations;
  if (options.adaptive_scale && problem.loss != glue::RobustLoss::kTrivial) {
    // Huber's influence on gross outliers is proportional to its scale: re-solve with the
    // classical tuning 1.345 sigma, sigma = 1.4826 MAD of the first pass' residuals.
    std::vector<double> abs_res;
    abs_res.reserve(offsets[3]);
    for (int c = 0; c < 3; ++c) {
      for (size_t i = 0; i < xs[c].size(); ++i) {
        abs_res.push_back(std::abs(gain[c] * xs[c][i] + bias[c] - ys[c][i]));
      }
    }
    std::nth_element(abs_res.begin(), abs_res.begin() + abs_res.size() / 2, abs_res.end());
    const double sigma = 1.4826 * abs_res[abs_res.size() / 2];
    const double scale = std::max(1.345 * sigma, 1e-4);
    if (scale < problem.loss_scale) {
      problem.loss_scale = scale;
      report = glue::SolveDenseResidualProblem(problem, settings);
      if (!report.usable) throw Error(what + ": Ceres failed: " + report.message);
      fit.iterations += report.iterations;
    }
  }
  for (int c = 0; c < 3; ++c) {
    if (!(gain[c] > 0) || !std::isfinite(bias[c])) {
      throw Error(what + ": fitted " + std::string(kChannel[c]) + " gain " + std::to_string(gain[c]) +
                  " is not positive (the images do not correspond)");
    }
    fit.exposure.gain[c] = gain[c];
    fit.exposure.bias[c] = bias[c];
  }
  fit.final_cost = report.final_cost;
  return fit;
}

DonorAlignment AlignDonorExposure(const RgbImage& donor, const RgbImage& source, const ExposureFitOptions& options,
                                  const std::string& what) {
  DonorAlignment a;
  a.fit = FitAffineExposure(donor, source, options, nullptr, what);
  a.aligned = a.fit.exposure.Applied(donor);
  return a;
}

void WriteExposureTable(const std::filesystem::path& path, const std::vector<NamedExposure>& rows) {
  nlohmann::json table = nlohmann::json::object();
  for (const NamedExposure& row : rows) {
    const Exposure& e = row.exposure;
    table[row.name] = {{"gain", {e.gain[0], e.gain[1], e.gain[2]}},
                       {"bias", {e.bias[0], e.bias[1], e.bias[2]}},
                       {"initial_cost", row.initial_cost},
                       {"final_cost", row.final_cost}};
  }
  WriteFileAtomic(path, table.dump(2) + "\n");
}

std::vector<NamedExposure> ReadExposureTable(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) throw FileError(path, "cannot open exposure table");
  std::vector<NamedExposure> rows;
  try {
    const nlohmann::json table = nlohmann::json::parse(in);
    for (const auto& [name, entry] : table.items()) {
      NamedExposure row;
      row.name = name;
      for (int c = 0; c < 3; ++c) {
        row.exposure.gain[c] = entry.at("gain").at(c).get<double>();
        row.exposure.bias[c] = entry.at("bias").at(c).get<double>();
      }
      row.initial_cost = entry.value("initial_cost", 0.0);
      row.final_cost = entry.value("final_cost", 0.0);
      rows.push_back(row);
    }
  } catch (const nlohmann::json::exception& e) {
    throw FileError(path, std::string("malformed exposure table: ") + e.what());
  }
  return rows;
}

}  // namespace smokegs::refine
