// smokegs depth_consistency: AbsRel, RMSE and delta<1.25 of a model's rendered depth
// against (a) the COLMAP points of the camera set and (b) a folder of reference depth
// TIFFs (ray-cast priors or ground truth), per view and pooled over all pixels/points.
#include <cstdio>

#include <nlohmann/json.hpp>

#include "../command.h"
#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/image.h"
#include "smokegs/io/options.h"
#include "smokegs/priors/depth_inputs.h"
#include "smokegs/priors/depth_metrics.h"
#include "smokegs/splat/ply.h"

namespace smokegs {
namespace {

nlohmann::json StatsJson(const priors::DepthErrorStats& s) {
  return {{"count", s.count}, {"abs_rel", s.abs_rel}, {"rmse", s.rmse}, {"delta1", s.delta1}};
}

std::string Cell(const priors::DepthErrorStats& s) {
  if (s.count == 0) return "         -        -      -";
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%10.4f %8.4f %6.3f", s.abs_rel, s.rmse, s.delta1);
  return buf;
}

int RunDepthConsistency(int argc, char** argv) {
  std::string model_path, input_path, depth_path, output_path, split = "train";
  float min_alpha = 0.5f;
  OptionManager options("depth_consistency",
                        "Depth error (AbsRel, RMSE, delta<1.25) of a model's rendered depth against the "
                        "COLMAP points of the camera set and/or a folder of depth TIFFs (by image stem).");
  options.AddRequired("model_path", &model_path, "model folder (point_cloud.ply) or .ply");
  options.AddRequired("input_path", &input_path, "cameras: COLMAP model, transforms .json or RealX3D scene");
  options.AddDefault("depth_path", &depth_path, "folder of reference depth TIFFs <stem>.tiff (or <split>/<stem>.tiff)");
  options.AddDefault("output_path", &output_path, "JSON report (default: depth_consistency.json beside the model)");
  options.AddDefault("DepthConsistency.split", &split, "split of a RealX3D scene (train or test)");
  options.AddDefault("DepthConsistency.min_alpha", &min_alpha,
                     "rendered pixels with alpha below this are not compared");
  if (HandleHelp(options, argc, argv)) return 0;
  if (!(min_alpha >= 0.f && min_alpha <= 1.f)) throw Error("--DepthConsistency.min_alpha must be in [0, 1]");
  if (!depth_path.empty() && !std::filesystem::is_directory(depth_path)) {
    throw FileError(depth_path, "--depth_path is not a folder");
  }

  const priors::CameraSetWithPoints cameras = priors::LoadCameraSetWithPoints(input_path, split);
  const bool sparse = cameras.sparse.has_value() && !cameras.sparse->points3D.empty();
  if (!sparse && depth_path.empty()) {
    throw Error("depth_consistency: " + input_path + " has no COLMAP points and no --depth_path was given");
  }
  std::filesystem::path report = output_path;
  if (report.empty()) {
    const std::filesystem::path m(model_path);
    report = (std::filesystem::is_directory(m) ? m : m.parent_path()) / "depth_consistency.json";
  }
  const splat::GaussianModel model = splat::ReadModel(model_path);

  priors::DepthErrorAccumulator all_sparse, all_dense;
  nlohmann::json views = nlohmann::json::array();
  std::printf("%-24s %8s %26s %8s %26s\n", "view", "points", "sparse AbsRel RMSE d<1.25", "pixels",
              "dense AbsRel RMSE d<1.25");
  for (const View& v : cameras.views) {
    const std::string stem = std::filesystem::path(v.name).stem().string();
    const FloatImage rendered = priors::RenderModelDepth(model, v, min_alpha);
    nlohmann::json entry = {{"name", v.name}};
    priors::DepthErrorStats s_stats, d_stats;
    if (sparse) {
      const auto acc = priors::CompareDepthAtSamples(rendered, priors::SparseSamplesForView(*cameras.sparse, v));
      all_sparse.Merge(acc);
      s_stats = acc.Stats();
      entry["sparse"] = StatsJson(s_stats);
    }
    if (!depth_path.empty()) {
      const auto file = priors::FindDepthTiff(depth_path, stem, split);
      if (!file) throw FileError(depth_path, "no depth TIFF for view '" + v.name + "' (" + stem + ".tiff)");
      const FloatImage reference = ReadFloatTiff(*file);
      if (reference.width != rendered.width || reference.height != rendered.height) {
        throw FileError(*file, "is " + std::to_string(reference.width) + "x" + std::to_string(reference.height) +
                                   ", view '" + v.name + "' is " + std::to_string(rendered.width) + "x" +
                                   std::to_string(rendered.height));
      }
      const auto acc = priors::CompareDepthMaps(rendered, reference);
      all_dense.Merge(acc);
      d_stats = acc.Stats();
      entry["dense"] = StatsJson(d_stats);
    }
    std::printf("%-24s %8zu %26s %8zu %26s\n", v.name.c_str(), s_stats.count, Cell(s_stats).c_str(), d_stats.count,
                Cell(d_stats).c_str());
    views.push_back(entry);
  }
  nlohmann::json overall;
  if (sparse) overall["sparse"] = StatsJson(all_sparse.Stats());
  if (!depth_path.empty()) overall["dense"] = StatsJson(all_dense.Stats());
  std::printf("%-24s %8zu %26s %8zu %26s\n", "overall (pooled)", all_sparse.Stats().count,
              Cell(all_sparse.Stats()).c_str(), all_dense.Stats().count, Cell(all_dense.Stats()).c_str());
  const nlohmann::json doc = {{"model_path", model_path}, {"input_path", input_path}, {"depth_path", depth_path},
                              {"split", split},           {"min_alpha", min_alpha},   {"views", views},
                              {"overall", overall}};
  WriteFileAtomic(report, doc.dump(2) + "\n");
  std::fprintf(stderr, "depth_consistency: %zu views -> %s\n", cameras.views.size(), report.string().c_str());
  return 0;
}

}  // namespace

SMOKEGS_REGISTER_COMMAND("depth_consistency",
                         "depth error of a model's rendered depth vs COLMAP points / a depth folder",
                         RunDepthConsistency);

}  // namespace smokegs
