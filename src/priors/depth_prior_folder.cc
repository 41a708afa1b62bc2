#include "smokegs/priors/depth_prior_folder.h"

#include <chrono>
#include <filesystem>

#include <nlohmann/json.hpp>

#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/image.h"
#include "smokegs/io/layout.h"
#include "smokegs/priors/depth_inputs.h"
#include "smokegs/priors/mesh.h"
#include "smokegs/priors/sparse_depth.h"
#include "smokegs/splat/ply.h"

namespace smokegs::priors {
namespace {

double SecondsSince(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

// The caster of the mesh or of the model's ellipsoids; its source goes into the manifest.
DepthCaster MakeCaster(const DepthPriorFolderOptions& o, nlohmann::json& manifest, DepthPriorFolderSummary& summary) {
  if (!o.mesh_path.empty()) {
    const TriangleMesh mesh = ReadMesh(o.mesh_path);
    manifest["source"] = {{"mesh", o.mesh_path}, {"triangles", mesh.triangles.size()}};
    return DepthCaster::FromMesh(mesh);
  }
  const splat::GaussianModel model = splat::ReadModel(o.model_path);
  const Ellipsoids e = GaussiansToEllipsoids(model, o.ellipsoid);
  manifest["source"] = {{"model", o.model_path},
                        {"gaussians", model.size()},
                        {"ellipsoids", e.size()},
                        {"min_opacity", o.ellipsoid.min_opacity},
                        {"sigma_scale", o.ellipsoid.sigma_scale}};
  summary.num_gaussians = model.size();
  summary.num_ellipsoids = e.size();
  return DepthCaster::FromEllipsoids(e);
}

}  // namespace

void DepthPriorFolderOptions::Check() const {
  ellipsoid.Check();
  if (model_path.empty() && mesh_path.empty()) throw Error("depth_prior: give --model_path or --mesh_path");
  if (input_path.empty()) throw Error("depth_prior: --input_path is required");
  if (output_path.empty()) throw Error("depth_prior: --output_path is required");
}

DepthPriorFolderSummary WriteDepthPriors(const DepthPriorFolderOptions& o) {
  o.Check();
  const std::filesystem::path out(o.output_path);
  CheckOutputNotInsideInputFolders(out, {o.input_path});
  const CameraSetWithPoints cameras = LoadCameraSetWithPoints(o.input_path, o.split);

  DepthPriorFolderSummary summary;
  const auto t0 = std::chrono::steady_clock::now();
  nlohmann::json manifest;
  const DepthCaster caster = MakeCaster(o, manifest, summary);
  summary.build_seconds = SecondsSince(t0);

  EnsureDirectory(out / layout::kDepth);
  EnsureDirectory(out / "mask");
  summary.sparse = o.write_sparse && cameras.sparse.has_value() && !cameras.sparse->points3D.empty();
  nlohmann::json views = nlohmann::json::array();
  for (const View& v : cameras.views) {
    const std::string stem = std::filesystem::path(v.name).stem().string();
    const auto t1 = std::chrono::steady_clock::now();
    const FloatImage depth = caster.CastDepth(v);
    summary.cast_seconds += SecondsSince(t1);
    const FloatImage mask = ValidityMask(depth);
    size_t hits = 0;
    for (float m : mask.data) hits += m > 0.f;
    WriteFloatTiff(layout::DepthFile(out, stem), depth);
    WriteGreyPng(out / "mask" / (stem + ".png"), mask);
    nlohmann::json entry = {{"name", v.name}, {"coverage", double(hits) / double(mask.data.size())}};
    // Only views of the SfM model have tracks (a RealX3D test split has none).
    if (summary.sparse && cameras.sparse->FindImageByName(v.name)) {
      const auto samples = SparseSamplesForView(*cameras.sparse, v);
      EnsureDirectory(out / layout::kSparseDepth);
      WriteFloatTiff(layout::SparseDepthFile(out, stem), SparseDepthMap(samples, v.camera.width, v.camera.height));
      entry["sparse_points"] = samples.size();
    }
    views.push_back(entry);
  }
  manifest["input_path"] = o.input_path;
  manifest["split"] = o.split;
  manifest["views"] = views;
  manifest["build_seconds"] = summary.build_seconds;
  manifest["cast_seconds"] = summary.cast_seconds;
  WriteFileAtomic(out / "depth_prior.json", manifest.dump(2) + "\n");
  summary.num_views = cameras.views.size();
  summary.num_primitives = caster.num_primitives();
  return summary;
}

}  // namespace smokegs::priors
