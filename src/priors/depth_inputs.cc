#include "smokegs/priors/depth_inputs.h"

#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/scene.h"
#include "smokegs/splat/ply.h"
#include "smokegs/splat/rasterizer.h"

namespace smokegs::priors {

CameraSetWithPoints LoadCameraSetWithPoints(const std::filesystem::path& path, const std::string& split) {
  CameraSetWithPoints out;
  out.views = LoadCameraSet(path, split);
  if (LowerExtension(path) == ".json") return out;
  if (IsRealX3DScene(path)) {
    // Loads the scene a second time; cheap next to ray casting and keeps scene.h untouched.
    Scene scene = LoadRealX3DScene(path);
    if (scene.sparse) out.sparse = std::move(*scene.sparse);
    return out;
  }
  out.sparse = ReadReconstruction(ResolveModelPath(path));
  return out;
}

std::vector<DepthSample> SparseSamplesForView(const Reconstruction& model, const View& view) {
  const Image* image = model.FindImageByName(view.name);
  if (!image) return {};
  return ProjectTrackPoints(model, image->image_id, view);
}

std::optional<std::filesystem::path> FindDepthTiff(const std::filesystem::path& dir, const std::string& stem,
                                                   const std::string& split) {
  for (const std::filesystem::path& base : {dir, dir / split}) {
    for (const char* ext : {".tiff", ".tif"}) {
      const std::filesystem::path p = base / (stem + ext);
      std::error_code ec;
      if (std::filesystem::is_regular_file(p, ec)) return p;
    }
  }
  return std::nullopt;
}

FloatImage RenderModelDepth(const splat::GaussianModel& model, const View& view, float min_alpha) {
  const splat::Camera camera = splat::Camera::FromView(view);
  splat::RenderOptions options;
  options.sh_degree = model.active_sh_degree;
  thread_local splat::RasterContext ctx;
  splat::Render(model.Params(), camera, options, ctx);
  FloatImage depth(camera.width, camera.height);
  for (size_t i = 0; i < depth.data.size(); ++i) {
    depth.data[i] = ctx.alpha[i] >= min_alpha ? ctx.depth[i] : 0.f;
  }
  return depth;
}

}  // namespace smokegs::priors
