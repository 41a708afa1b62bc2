// Batch dehazing of a folder of frames (the `smokegs dehaze` command).
//
// Input: a folder of images (jpg/jpeg/png/tif/tiff/bmp, not recursive), or a RealX3D
// scene folder without images of its own, whose train/ subfolder is then used.
// Output folder (created if missing; must not be the input folder, the scene folder or
// inside either):
//   OUT/<same file name>       the pseudo-clean image, format kept by extension: JPEG via
//                              smokegs::WriteJpeg quality 95 (4:2:0), PNG 8-bit (16-bit
//                              when the input PNG was 16-bit), TIFF/BMP via OpenCV.
//   OUT/airlight.json          {"airlight_order": "RGB", "input_path": ..., "options":
//                              {Dehaze.* values}, "images": {"<file name>": [R, G, B]}},
//                              written atomically once every image is done ("scene" and
//                              "haze_lines" scopes add the frames' own estimates; the
//                              latter the fit's model, line count and intersection).
//   OUT/transmission/<stem>.tiff  with write_transmission: the transmission used for the
//                              recovery, max(refined t, t_min), as single-channel float32
//                              TIFF (smokegs::WriteFloatTiff).
// Images are processed in parallel (TBB), each single-threaded; a progress line per image
// goes to stderr. A failing image does not stop the others; afterwards the run throws an
// Error naming the first failure (and airlight.json is not written).
#pragma once

#include <filesystem>
#include <map>
#include <string>

#include "smokegs/dehaze/dark_channel.h"

namespace smokegs::dehaze {

struct DehazeFolderOptions {
  std::filesystem::path image_path;
  std::filesystem::path output_path;
  bool write_transmission = false;
  int num_threads = -1;  // -1: all cores
  bool progress = true;  // one line per image on stderr
  // The COLMAP model whose tracks give the haze lines (airlight scope "haze_lines"); empty:
  // image_path/sparse/0, image_path/sparse or (for a train/ folder) ../sparse/0, the first
  // that exists.
  std::filesystem::path sparse_path;
};

struct DehazeFolderSummary {
  std::filesystem::path input_dir;           // the folder actually read
  std::map<std::string, Airlight> airlight;  // file name -> A (RGB)
};

// image_path itself when it holds images, else image_path/train when that does;
// throws Error naming the path otherwise.
std::filesystem::path ResolveDehazeInputFolder(const std::filesystem::path& image_path);

DehazeFolderSummary DehazeFolder(const DehazeFolderOptions& folder_options, const DehazeOptions& options);

}  // namespace smokegs::dehaze
