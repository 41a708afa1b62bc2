// The bad-input matrix (README "Troubleshooting" lists the same cases): each case runs
// the smokegs binary on a broken input and checks a one-line error that names the file
// and the problem, a non-zero exit, no partial output, and untouched inputs. Cases whose
// documented behaviour is to proceed (grey-scale, 16-bit, several sparse/N) check that.
#include <cstdlib>
#include <functional>
#include <map>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "model_fixtures.h"
#include "smokegs/io/colmap_model.h"
#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/image.h"
#include "smokegs/io/transforms.h"
#include "test_util.h"

namespace fs = std::filesystem;

namespace smokegs {
namespace {

using test::TempDir;

// Relative path -> content of every file below `dir`.
std::map<std::string, std::string> Snapshot(const fs::path& dir) {
  std::map<std::string, std::string> files;
  std::error_code ec;
  if (!fs::exists(dir, ec)) return files;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    if (e.is_regular_file()) files[fs::relative(e.path(), dir).string()] = ReadFileToString(e.path());
  }
  return files;
}

struct Case {
  std::string name;
  // Builds the inputs in `in` and returns the smokegs arguments (output goes to `out`).
  std::function<std::string(const fs::path& in, const fs::path& out)> setup;
  int expected_exit;                  // 1 = error, 0 = documented success
  std::vector<std::string> expected;  // substrings of the output
};

void WriteModel(const fs::path& dir, bool binary, const std::function<void(Reconstruction&)>& edit = {}) {
  Reconstruction m = test::RandomModel(41, 3, 5);
  if (edit) edit(m);
  if (binary)
    WriteReconstructionBinary(m, dir);
  else
    WriteReconstructionText(m, dir);
}

// A one-camera PINHOLE model of two 8x6 images and their files.
void WriteWorkspace(const fs::path& in, bool write_second_image, int second_width = 8) {
  Reconstruction m;
  Camera cam;
  cam.camera_id = 1;
  cam.model_id = 2;  // SIMPLE_RADIAL, so `undistort` has work to do
  cam.width = 8;
  cam.height = 6;
  cam.params = {10, 4, 3, 0.01};
  m.cameras[1] = cam;
  for (uint32_t i = 1; i <= 2; ++i) {
    Image img;
    img.image_id = i;
    img.camera_id = 1;
    img.name = "view" + std::to_string(i) + ".png";
    m.images[i] = img;
  }
  WriteReconstructionBinary(m, in / "sparse");
  EnsureDirectory(in / "images");
  WritePng(in / "images" / "view1.png", RgbImage(8, 6, 0.5f));
  if (write_second_image) WritePng(in / "images" / "view2.png", RgbImage(second_width, 6, 0.5f));
}

std::string Q(const fs::path& p) { return "'" + p.string() + "'"; }

// The smokegs under test: $SMOKEGS_TEST_BINARY (scripts/test_asan.sh points it at an
// ASan + UBSan build), else the one built beside this test.
std::string Binary() {
  const char* env = std::getenv("SMOKEGS_TEST_BINARY");
  return env && *env ? env : test::SmokegsBinary();
}

// An INRIA-layout PLY header and `count` zero rows, with the listed properties only.
std::string PlyWith(const std::vector<std::string>& properties, int count) {
  std::string s = "ply\nformat binary_little_endian 1.0\nelement vertex " + std::to_string(count) + "\n";
  for (const std::string& p : properties) s += "property float " + p + "\n";
  s += "end_header\n";
  return s + std::string(size_t(count) * properties.size() * 4, '\0');
}

// A one-row PLY with the INRIA SH-degree-0 properties (all zeros): for cases that must
// fail before the model is read.
std::string OneGaussianPly() {
  return PlyWith({"x", "y", "z", "f_dc_0", "f_dc_1", "f_dc_2", "opacity", "scale_0", "scale_1", "scale_2", "rot_0",
                  "rot_1", "rot_2", "rot_3"},
                 1);
}

std::vector<Case> Cases() {
  std::vector<Case> cases;
  auto convert = [](const fs::path& model, const fs::path& out) {
    return "model_converter --input_path " + Q(model) + " --output_path " + Q(out) + " --output_type TXT";
  };
  cases.push_back({"truncated cameras.bin",
                   [=](const fs::path& in, const fs::path& out) {
                     WriteModel(in / "m", true);
                     const std::string b = ReadFileToString(in / "m" / "cameras.bin");
                     WriteFileAtomic(in / "m" / "cameras.bin", b.substr(0, b.size() - 5));
                     return convert(in / "m", out);
                   },
                   1,
                   {"cameras.bin: truncated"}});
  cases.push_back({"oversized count in points3D.bin",
                   [=](const fs::path& in, const fs::path& out) {
                     WriteModel(in / "m", true);
                     std::string b = ReadFileToString(in / "m" / "points3D.bin");
                     const uint64_t huge = uint64_t(1) << 62;
                     std::memcpy(b.data(), &huge, 8);
                     WriteFileAtomic(in / "m" / "points3D.bin", b);
                     return convert(in / "m", out);
                   },
                   1,
                   {"points3D.bin: corrupt: the number of 3D points"}});
  cases.push_back({"trailing garbage in images.bin",
                   [=](const fs::path& in, const fs::path& out) {
                     WriteModel(in / "m", true);
                     WriteFileAtomic(in / "m" / "images.bin", ReadFileToString(in / "m" / "images.bin") + "xyz");
                     return convert(in / "m", out);
                   },
                   1,
                   {"images.bin: corrupt", "trailing bytes"}});
  cases.push_back({"wrong parameter count for a camera model",
                   [=](const fs::path& in, const fs::path& out) {
                     WriteModel(in / "m", false);
                     WriteFileAtomic(in / "m" / "cameras.txt",
                                     ReadFileToString(in / "m" / "cameras.txt") + "50 OPENCV 8 6 1 2 3 4\n");
                     return convert(in / "m", out);
                   },
                   1,
                   {"cameras.txt: line", "OPENCV needs 8 parameters"}});
  cases.push_back({"unknown camera model id",
                   [=](const fs::path& in, const fs::path& out) {
                     WriteModel(in / "m", true);
                     std::string b = ReadFileToString(in / "m" / "cameras.bin");
                     const int32_t bad = 17;
                     std::memcpy(b.data() + 12, &bad, 4);
                     WriteFileAtomic(in / "m" / "cameras.bin", b);
                     return convert(in / "m", out);
                   },
                   1,
                   {"cameras.bin: camera", "unknown model id 17"}});
  cases.push_back({"unknown camera model name",
                   [=](const fs::path& in, const fs::path& out) {
                     WriteModel(in / "m", false);
                     WriteFileAtomic(in / "m" / "cameras.txt", "1 KANNALA 8 6 1 2 3 4\n");
                     return convert(in / "m", out);
                   },
                   1,
                   {"cameras.txt: line 1: unknown camera model 'KANNALA'"}});
  cases.push_back({"NaN in a pose",
                   [=](const fs::path& in, const fs::path& out) {
                     WriteModel(in / "m", false);
                     const std::string s = ReadFileToString(in / "m" / "images.txt");
                     const auto line = s.find('\n', s.find("# Number of images")) + 1;
                     const auto sp = s.find(' ', line);
                     WriteFileAtomic(in / "m" / "images.txt",
                                     s.substr(0, sp + 1) + "nan" + s.substr(s.find(' ', sp + 1)));
                     return convert(in / "m", out);
                   },
                   1,
                   {"images.txt: line", "non-finite number 'nan'"}});
  cases.push_back({"Inf in a 3D point",
                   [=](const fs::path& in, const fs::path& out) {
                     WriteModel(in / "m", true,
                                [](Reconstruction& m) { m.points3D.begin()->second.xyz[2] = INFINITY; });
                     return convert(in / "m", out);
                   },
                   1,
                   {"point3D", "non-finite position"}});
  cases.push_back(
      {"point track naming a missing image",
       [=](const fs::path& in, const fs::path& out) {
         WriteModel(in / "m", true, [](Reconstruction& m) { m.points3D.begin()->second.track.push_back({777, 0}); });
         return convert(in / "m", out);
       },
       1,
       {"track names missing image 777"}});
  cases.push_back({"image referring to a missing camera",
                   [=](const fs::path& in, const fs::path& out) {
                     WriteModel(in / "m", false, [](Reconstruction& m) { m.images.begin()->second.camera_id = 88; });
                     return convert(in / "m", out);
                   },
                   1,
                   {"refers to missing camera 88"}});
  cases.push_back({"model without points3D file",
                   [=](const fs::path& in, const fs::path& out) {
                     WriteModel(in / "m", true);
                     fs::remove(in / "m" / "points3D.bin");
                     return convert(in / "m", out);
                   },
                   1,
                   {"no COLMAP model here"}});
  cases.push_back({"empty sparse/ folder",
                   [=](const fs::path& in, const fs::path& out) {
                     EnsureDirectory(in / "sparse");
                     return "model_info --input_path " + Q(in / "sparse");
                   },
                   1,
                   {"sparse: no COLMAP model here"}});
  cases.push_back({"several sparse/N models (the largest is used and named)",
                   [=](const fs::path& in, const fs::path& out) {
                     WriteReconstructionBinary(test::RandomModel(1, 2, 3), in / "sparse" / "0");
                     WriteReconstructionBinary(test::RandomModel(2, 5, 3), in / "sparse" / "1");
                     return "model_info --input_path " + Q(in / "sparse");
                   },
                   0,
                   {"found 2 models", "using", "sparse/1", "Registered images:  6"}});
  cases.push_back({"image listed in the model but missing",
                   [=](const fs::path& in, const fs::path& out) {
                     WriteWorkspace(in, false);
                     return "undistort --image_path " + Q(in / "images") + " --input_path " + Q(in / "sparse") +
                            " --output_path " + Q(out);
                   },
                   1,
                   {"view2.png: image file does not exist"}});
  cases.push_back({"image of another size than its camera",
                   [=](const fs::path& in, const fs::path& out) {
                     WriteWorkspace(in, true, 9);
                     return "undistort --image_path " + Q(in / "images") + " --input_path " + Q(in / "sparse") +
                            " --output_path " + Q(out);
                   },
                   1,
                   {"view2.png: image is 9x6 but camera 1 is 8x6"}});
  cases.push_back({"corrupt image file",
                   [=](const fs::path& in, const fs::path& out) {
                     EnsureDirectory(in / "frames");
                     WriteFileAtomic(in / "frames" / "0001.JPG", "\xff\xd8 this is not a JPEG");
                     return "dehaze --image_path " + Q(in / "frames") + " --output_path " + Q(out);
                   },
                   1,
                   {"0001.JPG", "cannot decode"}});
  cases.push_back({"grey-scale image (replicated to RGB)",
                   [=](const fs::path& in, const fs::path& out) {
                     EnsureDirectory(in / "frames");
                     cv::imwrite((in / "frames" / "g.png").string(), cv::Mat(20, 24, CV_8UC1, cv::Scalar(140)));
                     return "dehaze --image_path " + Q(in / "frames") + " --output_path " + Q(out);
                   },
                   0,
                   {}});
  cases.push_back({"16-bit image (read at full depth)",
                   [=](const fs::path& in, const fs::path& out) {
                     EnsureDirectory(in / "frames");
                     cv::imwrite((in / "frames" / "h.png").string(),
                                 cv::Mat(20, 24, CV_16UC3, cv::Scalar(30000, 32000, 34000)));
                     return "dehaze --image_path " + Q(in / "frames") + " --output_path " + Q(out);
                   },
                   0,
                   {}});
  cases.push_back({"output folder inside the input folder",
                   [=](const fs::path& in, const fs::path& out) {
                     EnsureDirectory(in / "frames");
                     WritePng(in / "frames" / "a.png", RgbImage(16, 16, 0.4f));
                     return "dehaze --image_path " + Q(in / "frames") + " --output_path " + Q(in / "frames" / "out");
                   },
                   1,
                   {"inside"}});
  cases.push_back({"non-writable output location (a file where a folder must be)",
                   [=](const fs::path& in, const fs::path& out) {
                     WriteModel(in / "m", true);
                     WriteFileAtomic(in / "blocker", "x");
                     return convert(in / "m", in / "blocker" / "model");
                   },
                   1,
                   {"blocker"}});
  cases.push_back({"disk full during a write (file size limit)",
                   [=](const fs::path& in, const fs::path& out) {
                     WriteModel(in / "m", true);
                     // 1 KiB limit, SIGXFSZ ignored: writes fail with EFBIG like a full disk.
                     return "__ulimit__" + convert(in / "m", out);
                   },
                   1,
                   {"write failed"}});
  cases.push_back({"PLY with missing properties (render)",
                   [=](const fs::path& in, const fs::path& out) {
                     test::WriteTinyTransformsScene(in);
                     // An INRIA point cloud without its opacity column.
                     WriteFileAtomic(in / "model.ply",
                                     PlyWith({"x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2", "scale_0",
                                              "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"},
                                             3));
                     return "render --model_path " + Q(in / "model.ply") + " --input_path " +
                            Q(in / "transforms.json") + " --output_path " + Q(out);
                   },
                   1,
                   {"model.ply: PLY lacks the Gaussian property 'opacity'"}});
  cases.push_back({"render output inside the camera-set folder",
                   [=](const fs::path& in, const fs::path& out) {
                     WriteWorkspace(in, true);
                     WriteFileAtomic(in / "model.ply", OneGaussianPly());
                     return "render --model_path " + Q(in / "model.ply") + " --input_path " + Q(in / "sparse") +
                            " --output_path " + Q(in / "sparse" / "renders");
                   },
                   1,
                   {"inside", "inputs are never overwritten"}});
  cases.push_back({"refine output folder holding the input model",
                   [=](const fs::path& in, const fs::path& out) {
                     WriteWorkspace(in, true);
                     WriteFileAtomic(in / "model.ply", OneGaussianPly());
                     return "refine --model_path " + Q(in / "model.ply") + " --image_path " + Q(in / "images") +
                            " --input_path " + Q(in / "sparse") + " --output_path " + Q(in);
                   },
                   1,
                   {"would replace the input", "inputs are never overwritten"}});
  cases.push_back({"undistort output is the workspace it reads (would replace images/)",
                   [=](const fs::path& in, const fs::path& out) {
                     WriteWorkspace(in, true);
                     return "undistort --image_path " + Q(in / "images") + " --input_path " + Q(in / "sparse") +
                            " --output_path " + Q(in);
                   },
                   1,
                   {"would replace the input", "inputs are never overwritten"}});
  cases.push_back({"checkpoint from another format version (train --resume)",
                   [=](const fs::path& in, const fs::path& out) {
                     test::WriteTinyTransformsScene(in);
                     // A real checkpoint of this scene, its format version byte ("SGSCKPT1") changed.
                     const std::string train = Binary() + " train --input_path " + Q(in / "transforms.json") +
                                               " --output_path " + Q(in / "model") +
                                               " --Train.iterations 10 --Train.random_points 40 --Train.stop_at 3";
                     std::string log;
                     if (test::RunCommand(train, &log) != 0) throw Error("setup: " + log);
                     std::string ckpt = ReadFileToString(in / "model" / "checkpoint.bin");
                     ckpt[7] = '2';
                     WriteFileAtomic(in / "model" / "checkpoint.bin", ckpt);
                     return "train --input_path " + Q(in / "transforms.json") + " --output_path " + Q(in / "model") +
                            " --Train.iterations 10 --Train.random_points 40 --resume 1";
                   },
                   1,
                   {"checkpoint.bin: checkpoint format version 2, this smokegs reads version 1"}});
  cases.push_back(
      {"unknown option",
       [=](const fs::path& in, const fs::path& out) { return "model_info --input_path x --Model.colour red"; },
       1,
       {"unknown option --Model.colour"}});
  cases.push_back({"missing required option",
                   [=](const fs::path& in, const fs::path& out) { return "dehaze --image_path x"; },
                   1,
                   {"missing required option(s) --output_path"}});
  return cases;
}

void PrintTo(const Case& c, std::ostream* os) { *os << c.name; }

class BadInputMatrix : public ::testing::TestWithParam<Case> {};

TEST_P(BadInputMatrix, ClearOneLineErrorNoPartialOutputInputsUntouched) {
  if (!fs::exists(Binary())) GTEST_SKIP() << "smokegs binary not built: " << Binary();
  const Case& c = GetParam();
  TempDir dir;
  const fs::path in = dir / "in";
  const fs::path out = dir / "out";
  EnsureDirectory(in);
  std::string args = c.setup(in, out);
  const auto before = Snapshot(in);
  std::string command = Binary() + " " + args;
  if (args.rfind("__ulimit__", 0) == 0) {
    command = "bash -c \"trap '' XFSZ; ulimit -f 1; " + Binary() + " " + args.substr(10) + "\"";
  }
  std::string output;
  const int rc = test::RunCommand(command, &output);
  EXPECT_EQ(rc, c.expected_exit) << c.name << "\n" << output;
  for (const std::string& s : c.expected)
    EXPECT_NE(output.find(s), std::string::npos) << c.name << ": '" << s << "' in\n" << output;
  EXPECT_EQ(output.find("Sanitizer"), std::string::npos) << c.name << ": sanitizer report\n" << output;
  EXPECT_EQ(Snapshot(in), before) << c.name << ": inputs changed";
  if (c.expected_exit != 0) {
    size_t error_lines = 0;
    for (size_t p = output.find("error:"); p != std::string::npos; p = output.find("error:", p + 1)) ++error_lines;
    EXPECT_EQ(error_lines, 1u) << c.name << ": one error line\n" << output;
    // No partial output: nothing, or only empty folders, under out/.
    for (const auto& [rel, content] : Snapshot(out)) ADD_FAILURE() << c.name << ": left " << rel;
  }
}

INSTANTIATE_TEST_SUITE_P(Cases, BadInputMatrix, ::testing::ValuesIn(Cases()),
                         [](const ::testing::TestParamInfo<Case>& info) {
                           std::string n;
                           for (char ch : info.param.name) n += std::isalnum(static_cast<unsigned char>(ch)) ? ch : '_';
                           return std::to_string(info.index) + "_" + n.substr(0, 40);
                         });

}  // namespace
}  // namespace smokegs
