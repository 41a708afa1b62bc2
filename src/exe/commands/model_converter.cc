// smokegs model_converter: COLMAP model BIN <-> TXT, like `colmap model_converter`.
#include <iostream>

#include "../command.h"
#include "smokegs/io/colmap_model.h"
#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/options.h"

namespace smokegs {
namespace {

int RunModelConverter(int argc, char** argv) {
  std::string input_path, output_path, output_type = "BIN";
  OptionManager options("model_converter",
                        "Convert a COLMAP sparse model between binary and text formats "
                        "(records written sorted by id; COLMAP 3.8 layouts and %.17g numbers).");
  options.AddRequired(
      "input_path", &input_path,
      "model folder (cameras/images/points3D .bin or .txt), or a sparse/ folder of models (the largest is used)");
  options.AddRequired("output_path", &output_path, "output folder (created if missing)");
  options.AddDefault("output_type", &output_type, "BIN or TXT");
  if (HandleHelp(options, argc, argv)) return 0;

  std::string type = output_type;
  for (char& c : type) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  if (type != "BIN" && type != "TXT") {
    throw Error("--output_type must be BIN or TXT, got '" + output_type + "'");
  }
  std::string note;
  const std::filesystem::path model_path = ResolveModelPath(input_path, &note);
  if (!note.empty()) std::cerr << note << "\n";
  const Reconstruction model = ReadReconstruction(model_path);
  const ModelFormat format = type == "BIN" ? ModelFormat::kBinary : ModelFormat::kText;
  // Writing the same format into the input folder would replace the user's files.
  std::error_code ec;
  if (std::filesystem::equivalent(output_path, model_path, ec) && DetectModelFormat(model_path) == format) {
    throw Error("--output_path " + output_path + " is the input model folder; refusing to overwrite it");
  }
  WriteReconstruction(model, output_path, format);
  std::cerr << "Wrote " << model.cameras.size() << " cameras, " << model.images.size() << " images, "
            << model.points3D.size() << " points to " << output_path << " (" << type << ")\n";
  return 0;
}

}  // namespace
SMOKEGS_REGISTER_COMMAND("model_converter", "convert a COLMAP model between BIN and TXT", RunModelConverter);
}  // namespace smokegs
