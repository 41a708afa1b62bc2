// smokegs render: RGB (PNG) and depth (float32 TIFF, camera-space z, 0 where empty) of a
// trained model for any camera set, as OUT/rgb/<stem>.png and OUT/depth/<stem>.tiff. A
// model folder with a medium (medium.bin, --Train.branch medium) also gets the re-smoked
// view OUT/smoky/<stem>.png and its transmission OUT/transmission/<stem>.tiff (a camera
// the medium was not fitted to gets no drift and exposure 1).
#include <chrono>
#include <cstdio>
#include <optional>
#include <set>
#include <string>

#include "../command.h"
#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/image.h"
#include "smokegs/io/layout.h"
#include "smokegs/io/options.h"
#include "smokegs/io/scene.h"
#include "smokegs/splat/medium.h"
#include "smokegs/splat/medium_deveil.h"
#include "smokegs/splat/ply.h"
#include "smokegs/splat/train_run.h"
#include "smokegs/splat/train_trainer.h"

namespace smokegs {
namespace {

int RunRender(int argc, char** argv) {
  std::string model_path, input_path, output_path, images, split = "test", background = "white";
  OptionManager options("render",
                        "Render a trained model (point_cloud.ply) for a camera set (COLMAP model, "
                        "transforms JSON or RealX3D scene): OUT/rgb/<stem>.png, OUT/depth/<stem>.tiff.");
  options.AddRequired(
      "model_path", &model_path,
      "model folder (point_cloud.ply; with medium.bin also OUT/smoky/ and OUT/transmission/) or a .ply");
  options.AddRequired("input_path", &input_path, "cameras: COLMAP model, transforms .json or RealX3D scene");
  options.AddRequired("output_path", &output_path, "output folder");
  options.AddDefault("Render.images", &images, "a.jpg,b.jpg: only these views of the camera set");
  options.AddDefault("Render.split", &split, "split of a RealX3D scene");
  options.AddDefault("Render.background", &background, "white, black or r,g,b (match training)");
  if (HandleHelp(options, argc, argv)) return 0;

  const std::filesystem::path out(output_path);
  // A camera-set folder (RealX3D scene, COLMAP model) is never written into.
  CheckOutputNotInsideInputFolders(out, {input_path});
  const splat::GaussianModel model = splat::ReadModel(model_path);
  splat::RenderOptions ro;
  ParseColorOption("Render.background", background, ro.background);
  const std::vector<View> views =
      SelectViewsByName(LoadCameraSet(input_path, split), SplitList(images), "Render.images", input_path);
  EnsureDirectory(out / layout::kRgb);
  EnsureDirectory(out / layout::kDepth);
  // The medium of a --Train.branch medium model folder, when there is one.
  std::optional<splat::MediumFile> medium;
  splat::MediumOptions medium_options;  // the composite's, as trained
  const std::filesystem::path medium_path = std::filesystem::path(model_path) / splat::kMediumFileName;
  if (std::filesystem::is_directory(model_path) && std::filesystem::exists(medium_path)) {
    medium = splat::ReadMediumFile(medium_path);
    medium_options = splat::MediumCompositeOptions(model_path);
    EnsureDirectory(out / layout::kSmoky);
    EnsureDirectory(out / layout::kTransmission);
  }
  splat::MediumWorkspace medium_ws;
  splat::RasterContext ctx;
  splat::MediumRender with_medium;
  for (size_t k = 0; k < views.size(); ++k) {
    const View& v = views[k];
    const auto start = std::chrono::steady_clock::now();
    const std::string stem = std::filesystem::path(v.name).stem().string();
    if (medium) {
      splat::RenderWithMedium(model, *medium, medium_options, v, ro, medium_ws, ctx, &with_medium);
      WritePng(layout::SmokyFile(out, stem), with_medium.smoky);
      WriteFloatTiff(layout::TransmissionFile(out, stem), with_medium.transmission);
    } else {
      splat::RenderModel(model, splat::Camera::FromView(v), ro, ctx);
      with_medium.clean = RgbImage(v.camera.width, v.camera.height);
      with_medium.clean.data = ctx.rgb;
      with_medium.depth = FloatImage(v.camera.width, v.camera.height);
      with_medium.depth.data = ctx.depth;
    }
    WritePng(layout::RgbFile(out, stem), with_medium.clean);
    WriteFloatTiff(layout::DepthFile(out, stem), with_medium.depth);
    std::fprintf(stderr, "render [%zu/%zu] %s  %dx%d  %.2f s\n", k + 1, views.size(), v.name.c_str(), v.camera.width,
                 v.camera.height, std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
  }
  std::fprintf(stderr, "render: %zu views of %zu Gaussians -> %s\n", views.size(), model.size(), output_path.c_str());
  return 0;
}

}  // namespace

SMOKEGS_REGISTER_COMMAND("render", "render RGB and depth of a trained model for a camera set", RunRender);

}  // namespace smokegs
