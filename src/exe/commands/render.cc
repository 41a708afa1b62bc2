// smokegs render: RGB (PNG) and depth (float32 TIFF, camera-space z, 0 where empty) of a
// trained model for any camera set, as OUT/rgb/<stem>.png and OUT/depth/<stem>.tiff.
#include <cstdio>
#include <set>
#include <string>

#include "../command.h"
#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/image.h"
#include "smokegs/io/options.h"
#include "smokegs/io/scene.h"
#include "smokegs/splat/ply.h"
#include "smokegs/splat/train_trainer.h"

namespace smokegs {
namespace {

int RunRender(int argc, char** argv) {
  std::string model_path, input_path, output_path, images, split = "test", background = "white";
  OptionManager options("render",
                        "Render a trained model (point_cloud.ply) for a camera set (COLMAP model, "
                        "transforms JSON or RealX3D scene): OUT/rgb/<stem>.png, OUT/depth/<stem>.tiff.");
  options.AddRequired("model_path", &model_path, "model folder (point_cloud.ply) or a .ply file");
  options.AddRequired("input_path", &input_path, "cameras: COLMAP model, transforms .json or RealX3D scene");
  options.AddRequired("output_path", &output_path, "output folder");
  options.AddDefault("Render.images", &images, "a.jpg,b.jpg: only these views of the camera set");
  options.AddDefault("Render.split", &split, "split of a RealX3D scene");
  options.AddDefault("Render.background", &background, "white, black or r,g,b (match training)");
  if (HandleHelp(options, argc, argv)) return 0;

  std::filesystem::path ply = model_path;
  if (std::filesystem::is_directory(ply)) ply /= "point_cloud.ply";
  const splat::GaussianModel model = splat::ReadPly(ply);
  splat::RenderOptions ro;
  if (background == "white") {
    ro.background[0] = ro.background[1] = ro.background[2] = 1.f;
  } else if (background != "black") {
    const auto parts = SplitList(background);
    if (parts.size() != 3) throw Error("--Render.background must be white, black or r,g,b");
    for (int c = 0; c < 3; ++c) ro.background[c] = std::stof(parts[c]);
  }
  std::vector<View> views = LoadCameraSet(input_path, split);
  const auto wanted_list = SplitList(images);
  if (!wanted_list.empty()) {
    std::set<std::string> wanted(wanted_list.begin(), wanted_list.end());
    std::vector<View> kept;
    for (const View& v : views) {
      if (wanted.erase(v.name)) kept.push_back(v);
    }
    if (!wanted.empty()) throw Error("--Render.images: no view named '" + *wanted.begin() + "' in " + input_path);
    views = std::move(kept);
  }
  const std::filesystem::path out(output_path);
  EnsureDirectory(out / "rgb");
  EnsureDirectory(out / "depth");
  splat::RasterContext ctx;
  for (const View& v : views) {
    const splat::Camera camera = splat::Camera::FromView(v);
    splat::RenderModel(model, camera, ro, ctx);
    RgbImage rgb(camera.width, camera.height);
    rgb.data = ctx.rgb;
    FloatImage depth(camera.width, camera.height);
    depth.data = ctx.depth;
    const std::string stem = std::filesystem::path(v.name).stem().string();
    WritePng(out / "rgb" / (stem + ".png"), rgb);
    WriteFloatTiff(out / "depth" / (stem + ".tiff"), depth);
  }
  std::fprintf(stderr, "render: %zu views of %zu Gaussians -> %s\n", views.size(), model.size(),
               output_path.c_str());
  return 0;
}

}  // namespace

SMOKEGS_REGISTER_COMMAND("render", "render RGB and depth of a trained model for a camera set", RunRender);

}  // namespace smokegs
