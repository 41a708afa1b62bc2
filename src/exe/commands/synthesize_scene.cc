// smokegs synthesize_scene: renders a synthetic smoky multi-view scene with ground truth
// in the RealX3D layout (see datasets/README.md).
#include <chrono>
#include <cstdio>
#include <iostream>

#include "../command.h"
#include "smokegs/io/options.h"
#include "smokegs/synth/synthesize.h"

namespace smokegs {
namespace {

int RunSynthesizeScene(int argc, char** argv) {
  synth::SynthOptions o;
  std::string output_path;
  OptionManager options("synthesize_scene",
                        "Render a synthetic smoky indoor scene with full ground truth (smoky train/, clean "
                        "val/ and test/, depth, transmission, COLMAP model, transforms) into "
                        "<output_path>/<Synth.scene_name>/.");
  options.AddRequired("output_path", &output_path, "folder that receives <scene_name>/");
  options.AddDefault(
      "preset", &o.preset,
      "tiny (6+2 views, 96x64), small (16+4, 320x240), default (24+4, 640x480), realx3d (24+4, 1800x1200), bench "
      "(20+4, 320x240; smoke colour, density, heterogeneity and lighting vary with the seed)");
  options.AddDefault("Synth.look", &o.look, synth::Looks(),
                     "realistic (warm light, clipping window and bulbs, bright warm veil, as real smoke photographs) "
                     "or classic (the neutral look of earlier versions: cool-grey veil, no emitters)");
  options.AddDefault("seed", &o.seed, "layout, textures, smoke, camera jitter and noise all follow from it");
  options.AddDefault("Synth.scene_name", &o.scene_name, "name of the scene folder");
  options.AddDefault("Synth.width", &o.width, "image width (0 = preset)");
  options.AddDefault("Synth.height", &o.height, "image height (0 = preset)");
  options.AddDefault("Synth.num_train", &o.num_train, "train views (0 = preset)");
  options.AddDefault("Synth.num_test", &o.num_test, "test views (-1 = preset)");
  options.AddDefault("Synth.points_per_view", &o.points_per_view, "SfM point candidates per train view (0 = preset)");
  options.AddDefault("Synth.smoke", &o.smoke, "smoke level: none, haze, light, medium, heavy, dense");
  options.AddDefault("Synth.density", &o.density, "multiplier of the smoke level's extinction");
  options.AddDefault("Synth.noise_amount", &o.noise_amount, "heterogeneity of the smoke (std of log density)");
  options.AddDefault("Synth.num_plumes", &o.num_plumes, "rising smoke plumes");
  options.AddDefault("Synth.drift", &o.drift, "metres the smoke drifts between consecutive captures");
  options.AddDefault("Synth.airlight_variation", &o.airlight_variation,
                     "spatial variation of the airlight colour (0 = uniform)");
  options.AddDefault("Synth.albedo_floor", &o.albedo_floor,
                     "lifts every albedo to at least this (< 0: the look's; realistic 0.13, classic 0)");
  options.AddDefault("Synth.light_power_scale", &o.light_power_scale, "multiplier of the look's light power");
  options.AddDefault("Synth.fov_x_deg", &o.fov_x_deg, "horizontal field of view");
  options.AddDefault("Synth.arc_deg", &o.arc_deg, "angle spanned by the camera arc");
  options.AddDefault("Synth.camera_radius", &o.camera_radius, "distance of the cameras from the table (m)");
  options.AddDefault("Synth.camera_height", &o.camera_height, "mean camera height (m)");
  options.AddDefault("Synth.jitter", &o.jitter, "scale of the hand-held jitter (0 = none)");
  options.AddDefault("Synth.supersampling", &o.supersampling, "s x s samples per pixel");
  options.AddDefault("Synth.exposure", &o.exposure, "linear exposure multiplier");
  options.AddDefault("Synth.specular", &o.specular, "multiplier of the mild specular highlights (0 = Lambertian)");
  options.AddDefault("Synth.sensor_noise", &o.sensor_noise, "std of Gaussian sensor noise on the smoky frames");
  options.AddDefault("Synth.jpeg_quality", &o.jpeg_quality, "JPEG quality of all images");
  if (HandleHelp(options, argc, argv)) return 0;

  const auto start = std::chrono::steady_clock::now();
  const synth::SceneSynthesizer synthesizer(o);
  const synth::SynthOptions& r = synthesizer.options();
  std::printf("synthesize_scene: preset %s, look %s, seed %d, %dx%d, %d train + %d test, smoke %s x %.3g\n",
              r.preset.c_str(), EnumName(synth::Looks(), r.look).c_str(), r.seed, r.width, r.height, r.num_train,
              r.num_test, r.smoke.c_str(), r.density);
  std::fflush(stdout);
  const synth::SynthesisResult result = synthesizer.Write(output_path, &std::cout);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::printf("synthesize_scene: %s in %.2f s\n", result.scene_dir.string().c_str(), seconds);
  return 0;
}

}  // namespace

SMOKEGS_REGISTER_COMMAND("synthesize_scene", "render a synthetic smoky scene with ground truth (RealX3D layout)",
                         RunSynthesizeScene);

}  // namespace smokegs
