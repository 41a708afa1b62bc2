// smokegs depth_prior: ray-cast depth priors (Embree) for every view of a camera set,
// from a user mesh (PLY/OBJ) or the model's Gaussians as opaque ellipsoids, plus the
// sparse depth of the COLMAP points when the camera set has them.
//   DIR/depth/<stem>.tiff         float32 camera-space z, 0 = no hit
//   DIR/mask/<stem>.png           255 where the ray hit something
//   DIR/sparse_depth/<stem>.tiff  projected COLMAP track points (0 elsewhere)
//   DIR/depth_prior.json          options, per-view coverage
#include <chrono>
#include <cstdio>

#include <nlohmann/json.hpp>

#include "../command.h"
#include "smokegs/splat/ply.h"
#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/image.h"
#include "smokegs/io/layout.h"
#include "smokegs/io/options.h"
#include "smokegs/priors/depth_inputs.h"
#include "smokegs/priors/depth_prior.h"
#include "smokegs/priors/mesh.h"
#include "smokegs/priors/sparse_depth.h"

namespace smokegs {
namespace {

int RunDepthPrior(int argc, char** argv) {
  std::string model_path, input_path, output_path, mesh_path, split = "train";
  priors::EllipsoidOptions ellipsoid;
  bool write_sparse = true;
  OptionManager options("depth_prior",
                        "Ray-cast depth priors (Embree) of a mesh or of a model's Gaussians as opaque "
                        "ellipsoids: DIR/depth/<stem>.tiff (camera z, 0 = no hit), DIR/mask/<stem>.png, "
                        "DIR/sparse_depth/<stem>.tiff from the COLMAP points when present.");
  options.AddDefault("model_path", &model_path, "model folder (point_cloud.ply) or .ply; needed without --mesh_path");
  options.AddRequired("input_path", &input_path, "cameras: COLMAP model, transforms .json or RealX3D scene");
  options.AddRequired("output_path", &output_path, "output folder");
  options.AddDefault("mesh_path", &mesh_path, "triangle mesh (.ply or .obj) to ray cast instead of the Gaussians");
  options.AddDefault("DepthPrior.split", &split, "split of a RealX3D scene (train or test)");
  options.AddDefault("DepthPrior.min_opacity", &ellipsoid.min_opacity, "Gaussians with opacity >= this become ellipsoids");
  options.AddDefault("DepthPrior.sigma_scale", &ellipsoid.sigma_scale, "ellipsoid semi-axes in Gaussian sigmas (k)");
  options.AddDefault("DepthPrior.sparse", &write_sparse, "also write sparse_depth/ from the COLMAP points when present");
  if (HandleHelp(options, argc, argv)) return 0;
  ellipsoid.Check();
  if (model_path.empty() && mesh_path.empty()) throw Error("depth_prior: give --model_path or --mesh_path");

  const std::filesystem::path out(output_path);
  CheckOutputNotInsideInputFolders(out, {input_path});
  const priors::CameraSetWithPoints cameras = priors::LoadCameraSetWithPoints(input_path, split);

  const auto t0 = std::chrono::steady_clock::now();
  nlohmann::json manifest;
  priors::DepthCaster caster = [&] {
    if (!mesh_path.empty()) {
      const priors::TriangleMesh mesh = priors::ReadMesh(mesh_path);
      manifest["source"] = {{"mesh", mesh_path}, {"triangles", mesh.triangles.size()}};
      return priors::DepthCaster::FromMesh(mesh);
    }
    const splat::GaussianModel model = splat::ReadModel(model_path);
    const priors::Ellipsoids e = priors::GaussiansToEllipsoids(model, ellipsoid);
    manifest["source"] = {{"model", model_path}, {"gaussians", model.size()}, {"ellipsoids", e.size()},
                          {"min_opacity", ellipsoid.min_opacity}, {"sigma_scale", ellipsoid.sigma_scale}};
    std::fprintf(stderr, "depth_prior: %zu of %zu Gaussians as ellipsoids (opacity >= %g, %g sigma)\n",
                 e.size(), model.size(), ellipsoid.min_opacity, ellipsoid.sigma_scale);
    return priors::DepthCaster::FromEllipsoids(e);
  }();
  const double build_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  EnsureDirectory(out / layout::kDepth);
  EnsureDirectory(out / "mask");
  const bool sparse = write_sparse && cameras.sparse.has_value() && !cameras.sparse->points3D.empty();
  nlohmann::json views = nlohmann::json::array();
  double cast_s = 0;
  for (const View& v : cameras.views) {
    const std::string stem = std::filesystem::path(v.name).stem().string();
    const auto t1 = std::chrono::steady_clock::now();
    const FloatImage depth = caster.CastDepth(v);
    cast_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count();
    const FloatImage mask = priors::ValidityMask(depth);
    size_t hits = 0;
    for (float m : mask.data) hits += m > 0.f;
    WriteFloatTiff(layout::DepthFile(out, stem), depth);
    WriteGreyPng(out / "mask" / (stem + ".png"), mask);
    nlohmann::json entry = {{"name", v.name}, {"coverage", double(hits) / double(mask.data.size())}};
    // Only views of the SfM model have tracks (a RealX3D test split has none).
    if (sparse && cameras.sparse->FindImageByName(v.name)) {
      const auto samples = priors::SparseSamplesForView(*cameras.sparse, v);
      EnsureDirectory(out / layout::kSparseDepth);
      WriteFloatTiff(layout::SparseDepthFile(out, stem),
                     priors::SparseDepthMap(samples, v.camera.width, v.camera.height));
      entry["sparse_points"] = samples.size();
    }
    views.push_back(entry);
  }
  manifest["input_path"] = input_path;
  manifest["split"] = split;
  manifest["views"] = views;
  manifest["build_seconds"] = build_s;
  manifest["cast_seconds"] = cast_s;
  WriteFileAtomic(out / "depth_prior.json", manifest.dump(2) + "\n");
  std::fprintf(stderr, "depth_prior: %zu views (%zu primitives, BVH %.2f s, casting %.2f s)%s -> %s\n",
               cameras.views.size(), caster.num_primitives(), build_s, cast_s,
               sparse ? " + sparse depth" : "", output_path.c_str());
  return 0;
}

}  // namespace

SMOKEGS_REGISTER_COMMAND("depth_prior", "ray-cast depth priors (mesh or Gaussians) and sparse COLMAP depth",
                         RunDepthPrior);

}  // namespace smokegs
