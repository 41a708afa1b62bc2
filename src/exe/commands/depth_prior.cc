// smokegs depth_prior: ray-cast depth priors (Embree) for every view of a camera set,
// from a user mesh (PLY/OBJ) or the model's Gaussians as opaque ellipsoids, plus the
// sparse depth of the COLMAP points when the camera set has them.
//   DIR/depth/<stem>.tiff         float32 camera-space z, 0 = no hit
//   DIR/mask/<stem>.png           255 where the ray hit something
//   DIR/sparse_depth/<stem>.tiff  projected COLMAP track points (0 elsewhere)
//   DIR/depth_prior.json          options, per-view coverage
#include <cstdio>

#include "../command.h"
#include "smokegs/io/options.h"
#include "smokegs/priors/depth_prior_folder.h"

namespace smokegs {
namespace {

int RunDepthPrior(int argc, char** argv) {
  priors::DepthPriorFolderOptions o;
  OptionManager options("depth_prior",
                        "Ray-cast depth priors (Embree) of a mesh or of a model's Gaussians as opaque "
                        "ellipsoids: DIR/depth/<stem>.tiff (camera z, 0 = no hit), DIR/mask/<stem>.png, "
                        "DIR/sparse_depth/<stem>.tiff from the COLMAP points when present.");
  options.AddDefault("model_path", &o.model_path, "model folder (point_cloud.ply) or .ply; needed without --mesh_path");
  options.AddRequired("input_path", &o.input_path, "cameras: COLMAP model, transforms .json or RealX3D scene");
  options.AddRequired("output_path", &o.output_path, "output folder");
  options.AddDefault("mesh_path", &o.mesh_path, "triangle mesh (.ply or .obj) to ray cast instead of the Gaussians");
  options.AddDefault("DepthPrior.split", &o.split, "split of a RealX3D scene (train or test)");
  options.AddDefault("DepthPrior.min_opacity", &o.ellipsoid.min_opacity,
                     "Gaussians with opacity >= this become ellipsoids");
  options.AddDefault("DepthPrior.sigma_scale", &o.ellipsoid.sigma_scale, "ellipsoid semi-axes in Gaussian sigmas (k)");
  options.AddDefault("DepthPrior.sparse", &o.write_sparse,
                     "also write sparse_depth/ from the COLMAP points when present");
  if (HandleHelp(options, argc, argv)) return 0;

  const priors::DepthPriorFolderSummary s = priors::WriteDepthPriors(o);
  if (o.mesh_path.empty()) {
    std::fprintf(stderr, "depth_prior: %zu of %zu Gaussians as ellipsoids (opacity >= %g, %g sigma)\n",
                 s.num_ellipsoids, s.num_gaussians, o.ellipsoid.min_opacity, o.ellipsoid.sigma_scale);
  }
  std::fprintf(stderr, "depth_prior: %zu views (%zu primitives, BVH %.2f s, casting %.2f s)%s -> %s\n", s.num_views,
               s.num_primitives, s.build_seconds, s.cast_seconds, s.sparse ? " + sparse depth" : "",
               o.output_path.c_str());
  return 0;
}

}  // namespace

SMOKEGS_REGISTER_COMMAND("depth_prior", "ray-cast depth priors (mesh or Gaussians) and sparse COLMAP depth",
                         RunDepthPrior);

}  // namespace smokegs
