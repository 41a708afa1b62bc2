// smokegs undistort: a COLMAP workspace with OpenCV-type distortion -> PINHOLE images +
// model (like `colmap image_undistorter`, without the dense-reconstruction files).
#include <iostream>

#include "../command.h"
#include "smokegs/io/options.h"
#include "smokegs/io/undistort.h"

namespace smokegs {
namespace {

int RunUndistort(int argc, char** argv) {
  std::string image_path, input_path, output_path;
  OptionManager options("undistort",
                        "Undistort images of SIMPLE_RADIAL / RADIAL / OPENCV / FULL_OPENCV cameras to "
                        "PINHOLE (same size, cropped to valid pixels). Writes OUT/images and OUT/sparse.");
  options.AddRequired("image_path", &image_path, "folder with the distorted images");
  options.AddRequired("input_path", &input_path, "COLMAP model (or sparse/ folder of models)");
  options.AddRequired("output_path", &output_path, "output workspace folder");
  if (HandleHelp(options, argc, argv)) return 0;
  const size_t n = UndistortWorkspace(image_path, input_path, output_path);
  std::cerr << "Undistorted " << n << " images into " << output_path << "/images, model in " << output_path
            << "/sparse\n";
  return 0;
}

}  // namespace
SMOKEGS_REGISTER_COMMAND("undistort", "undistort OpenCV-type cameras to PINHOLE images + model", RunUndistort);
}  // namespace smokegs
