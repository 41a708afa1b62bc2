// smokegs dehaze: dark-channel-prior pseudo-clean frames for a folder (or a RealX3D
// scene's train/). See include/smokegs/dehaze/dark_channel.h for the algorithm and
// include/smokegs/dehaze/dehaze_folder.h for the outputs.
#include <cstdio>
#include <string>

#include "../command.h"
#include "smokegs/dehaze/dehaze_folder.h"
#include "smokegs/io/options.h"

namespace smokegs {
namespace {

int RunDehaze(int argc, char** argv) {
  std::string image_path, output_path, sparse_path;
  dehaze::DehazeFolderOptions folder;
  dehaze::DehazeOptions dcp;
  OptionManager options("dehaze",
                        "Dark-channel-prior dehazing of every image in a folder (or a RealX3D "
                        "scene's train/), same file names in the output folder, plus "
                        "airlight.json and optional transmission maps.");
  options.AddRequired("image_path", &image_path, "folder of smoky frames, or a RealX3D scene");
  options.AddRequired("output_path", &output_path, "output folder (not the input folder or inside it)");
  options.AddDefault("num_threads", &folder.num_threads, "images in parallel; -1: all cores");
  options.AddDefault("Dehaze.patch_size", &dcp.patch_size, "dark-channel patch size (px)");
  options.AddDefault("Dehaze.omega", &dcp.omega, "fraction of haze removed, (0, 1]");
  options.AddDefault("Dehaze.airlight_fraction", &dcp.airlight_fraction,
                     "top fraction of dark-channel pixels considered for the airlight");
  options.AddDefault("Dehaze.airlight_method", &dcp.airlight_method, dehaze::AirlightMethods(),
                     "brightest (He et al.: the brightest candidate) or mean (He-Zhang "
                     "dehaze.py: mean of the candidates)");
  options.AddDefault("Dehaze.airlight_clip", &dcp.airlight_clip,
                     "pixels whose dark channel or own darkest channel is >= this (clipped windows, lamps) are "
                     "not airlight candidates; 1 = keep all");
  options.AddDefault("Dehaze.airlight_scope", &dcp.airlight_scope, dehaze::AirlightScopes(),
                     "frame (A per image, the method), scene (one A: the median of the frames' estimates), "
                     "haze_lines (one A: the scene median's brightest channel, the hue where the frames' colours of "
                     "each COLMAP track, lines through the airlight, meet) or auto (haze_lines where the frames have "
                     "a COLMAP model, else frame)");
  options.AddDefault("Dehaze.sparse_path", &sparse_path,
                     "haze_lines: the frames' COLMAP model; empty: IMAGE_PATH/sparse/0, IMAGE_PATH/sparse or "
                     "../sparse/0 beside a train/ folder");
  std::string given_airlight;
  options.AddDefault("Dehaze.airlight", &given_airlight,
                     "R,G,B: this airlight for every frame (in the frames' encoding), no estimate; "
                     "empty: estimate it");
  options.AddDefault("Dehaze.guided_radius", &dcp.guided_radius, "guided-filter radius r (window 2r+1)");
  options.AddDefault("Dehaze.guided_window", &dcp.guided_window,
                     "> 0: explicit guided-filter box width with OpenCV's anchor (the He-Zhang "
                     "reference uses 60); 0: use guided_radius");
  options.AddDefault("Dehaze.guided_eps", &dcp.guided_eps, "guided-filter epsilon");
  options.AddDefault("Dehaze.t_min", &dcp.t_min, "lower bound of the transmission");
  options.AddDefault("Dehaze.gamma", &dcp.gamma,
                     "gamma enhancement J^gamma; 1 = off (the method's recipe: 0.5 with --Dehaze.linearize 1)");
  options.AddDefault("Dehaze.linearize", &dcp.linearize,
                     "decode the frames (I^x) before the dark channel prior and encode the result back; 1 = work "
                     "on the encoded values (the method's recipe), 2.2 = an sRGB-like camera encoding");
  options.AddDefault("Dehaze.write_transmission", &folder.write_transmission,
                     "also write OUT/transmission/<stem>.tiff (float32 t maps)");
  if (HandleHelp(options, argc, argv)) return 0;
  dcp.airlight = dehaze::ParseAirlight(given_airlight);
  dcp.Check();
  folder.image_path = image_path;
  folder.output_path = output_path;
  folder.sparse_path = sparse_path;
  const dehaze::DehazeFolderSummary summary = dehaze::DehazeFolder(folder, dcp);
  std::fprintf(stderr, "dehaze: %zu images from %s -> %s\n", summary.airlight.size(),
               summary.input_dir.string().c_str(), output_path.c_str());
  return 0;
}

}  // namespace

SMOKEGS_REGISTER_COMMAND("dehaze", "dark-channel-prior pseudo-clean images for a folder of smoky frames", RunDehaze);

}  // namespace smokegs
