// `smokegs dehaze` end to end on a tiny folder: same names and formats out, airlight.json,
// transmission maps, a RealX3D-style scene, and the refusals.
#include <cstdio>
#include <fstream>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "dehaze/dehaze_test_util.h"
#include "smokegs/dehaze/dehaze_folder.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/image.h"
#include "test_util.h"

namespace smokegs::dehaze {
namespace {

namespace fs = std::filesystem;

#define REQUIRE_BINARY()                                                            \
  do {                                                                              \
    if (!fs::exists(test::SmokegsBinary())) {                                       \
      GTEST_SKIP() << "smokegs binary not built (" << test::SmokegsBinary() << ")"; \
    }                                                                               \
  } while (0)

std::string Quote(const fs::path& p) { return "'" + p.string() + "'"; }

// A small folder: two PNGs (one 16-bit) and a JPEG of synthetic haze.
void WriteTinyFolder(const fs::path& dir) {
  fs::create_directories(dir);
  const auto a = test::MakeSyntheticHaze(64, 48, {0.8f, 0.85f, 0.9f}, test::HazeLayout::kFloor, 1);
  const auto b = test::MakeSyntheticHaze(40, 30, {0.7f, 0.75f, 0.8f}, test::HazeLayout::kWave, 2);
  WritePng(dir / "frame_000.png", a.hazy);
  WritePng(dir / "frame_001.png", b.hazy, 16);
  WriteJpeg(dir / "frame_002.JPG", a.hazy);
}

std::string RunDehazeCli(const std::string& args, int* status) {
  std::string out;
  *status = test::RunCommand(Quote(test::SmokegsBinary()) + " dehaze " + args, &out);
  return out;
}

TEST(DehazeCli, WritesSameNamesFormatsAirlightAndTransmission) {
  REQUIRE_BINARY();
  test::TempDir tmp("dehaze_cli");
  const fs::path in = tmp / "in", out = tmp / "out";
  WriteTinyFolder(in);
  int status = -1;
  const std::string log = RunDehazeCli("--image_path " + Quote(in) + " --output_path " + Quote(out) +
                                           " --Dehaze.write_transmission 1 --Dehaze.gamma 0.7 --num_threads 2",
                                       &status);
  ASSERT_EQ(status, 0) << log;
  EXPECT_NE(log.find("[3/3]"), std::string::npos) << log;  // progress on stderr

  const auto inputs = ListImageFiles(in);
  ASSERT_EQ(ListImageFiles(out).size(), 3u);
  for (const fs::path& f : inputs) {
    const fs::path o = out / f.filename();
    ASSERT_TRUE(fs::exists(o)) << o;
    ImageFileInfo in_info, out_info;
    const RgbImage input = ReadImage(f, &in_info);
    const RgbImage output = ReadImage(o, &out_info);
    EXPECT_EQ(output.width, input.width);
    EXPECT_EQ(output.height, input.height);
    EXPECT_EQ(out_info.bit_depth, in_info.bit_depth) << o;  // 16-bit PNG stays 16-bit
    const fs::path t = out / "transmission" / (f.stem().string() + ".tiff");
    ASSERT_TRUE(fs::exists(t)) << t;
    const FloatImage tmap = ReadFloatTiff(t);
    EXPECT_EQ(tmap.width, input.width);
    for (float v : tmap.data) ASSERT_GE(v, 0.1f);
  }
  // JPEG magic bytes: written as JPEG although the extension is upper case.
  {
    std::ifstream jpg(out / "frame_002.JPG", std::ios::binary);
    unsigned char magic[2] = {0, 0};
    jpg.read(reinterpret_cast<char*>(magic), 2);
    EXPECT_EQ(magic[0], 0xFF);
    EXPECT_EQ(magic[1], 0xD8);
  }
  // The CLI output equals the library's result (PNG: 8-bit quantisation of Dehaze()).
  {
    DehazeOptions o;
    o.gamma = 0.7;
    const DehazeResult r = Dehaze(ReadImage(in / "frame_000.png"), o);
    const RgbImage written = ReadImage(out / "frame_000.png");
    for (size_t i = 0; i < written.data.size(); ++i) {
      ASSERT_NEAR(written.data[i], QuantizeTo8Bit(r.J.data[i]) / 255.f, 1e-6) << i;
    }
  }
  const auto doc = nlohmann::json::parse(ReadFileToString(out / "airlight.json"));
  EXPECT_EQ(doc.at("airlight_order"), "RGB");
  EXPECT_DOUBLE_EQ(doc.at("options").at("Dehaze.gamma").get<double>(), 0.7);
  EXPECT_DOUBLE_EQ(doc.at("options").at("Dehaze.linearize").get<double>(), 2.2);
  ASSERT_EQ(doc.at("images").size(), 3u);
  for (const fs::path& f : inputs) {
    const auto A = doc.at("images").at(f.filename().string()).get<std::vector<double>>();
    ASSERT_EQ(A.size(), 3u);
    for (double a : A) {
      EXPECT_GT(a, 0.3);
      EXPECT_LE(a, 1.0);
    }
  }
  // Input untouched, no stray temp files in the output.
  EXPECT_EQ(ListImageFiles(in).size(), 3u);
  for (const auto& e : fs::directory_iterator(out)) {
    EXPECT_NE(e.path().filename().string()[0], '.') << e.path();
  }
}

TEST(DehazeCli, UsesTheTrainFolderOfARealX3DScene) {
  REQUIRE_BINARY();
  test::TempDir tmp("dehaze_cli_scene");
  const fs::path scene = tmp / "Akikaze", out = tmp / "pseudo_clean";
  WriteTinyFolder(scene / "train");
  WriteFileAtomic(scene / "transforms_train.json", "{\"frames\": []}\n");
  int status = -1;
  const std::string log = RunDehazeCli("--image_path " + Quote(scene) + " --output_path " + Quote(out), &status);
  ASSERT_EQ(status, 0) << log;
  EXPECT_EQ(ListImageFiles(out).size(), 3u);
  EXPECT_FALSE(fs::exists(out / "transmission"));
  // The scene folder itself (and anything inside it) is refused as output.
  const std::string refused =
      RunDehazeCli("--image_path " + Quote(scene) + " --output_path " + Quote(scene / "dehazed"), &status);
  EXPECT_NE(status, 0);
  EXPECT_NE(refused.find("inside"), std::string::npos) << refused;
}

TEST(DehazeCli, RefusesOutputInsideOrEqualToInput) {
  REQUIRE_BINARY();
  test::TempDir tmp("dehaze_cli_refuse");
  const fs::path in = tmp / "in";
  WriteTinyFolder(in);
  for (const fs::path& out : {in, in / "sub", fs::path(in.string() + "/./")}) {
    int status = -1;
    const std::string log = RunDehazeCli("--image_path " + Quote(in) + " --output_path " + Quote(out), &status);
    EXPECT_EQ(status, 1) << out << ": " << log;
    EXPECT_NE(log.find("error"), std::string::npos) << log;
  }
  EXPECT_EQ(ListImageFiles(in).size(), 3u);
  EXPECT_FALSE(fs::exists(in / "airlight.json"));
  EXPECT_FALSE(fs::exists(in / "sub"));
}

TEST(DehazeCli, UnreadableImageFailsNamingTheFile) {
  REQUIRE_BINARY();
  test::TempDir tmp("dehaze_cli_bad");
  const fs::path in = tmp / "in", out = tmp / "out";
  WriteTinyFolder(in);
  WriteFileAtomic(in / "frame_003.png", "this is not a PNG");
  int status = -1;
  const std::string log = RunDehazeCli("--image_path " + Quote(in) + " --output_path " + Quote(out), &status);
  EXPECT_EQ(status, 1) << log;
  EXPECT_NE(log.find("frame_003.png"), std::string::npos) << log;
  EXPECT_NE(log.find("1 of 4 images failed"), std::string::npos) << log;
  EXPECT_FALSE(fs::exists(out / "airlight.json"));  // only written on full success
  EXPECT_TRUE(fs::exists(out / "frame_000.png"));   // the good frames were still done
}

TEST(DehazeCli, BadOptionsAndMissingInputAreErrors) {
  REQUIRE_BINARY();
  test::TempDir tmp("dehaze_cli_opts");
  const fs::path in = tmp / "in";
  WriteTinyFolder(in);
  int status = -1;
  std::string log =
      RunDehazeCli("--image_path " + Quote(in) + " --output_path " + Quote(tmp / "o") + " --Dehaze.omega 2", &status);
  EXPECT_EQ(status, 1);
  EXPECT_NE(log.find("Dehaze.omega"), std::string::npos) << log;
  log = RunDehazeCli("--image_path " + Quote(tmp / "missing") + " --output_path " + Quote(tmp / "o"), &status);
  EXPECT_EQ(status, 1);
  EXPECT_NE(log.find("missing"), std::string::npos) << log;
  const fs::path empty = tmp / "empty";
  fs::create_directories(empty);
  log = RunDehazeCli("--image_path " + Quote(empty) + " --output_path " + Quote(tmp / "o"), &status);
  EXPECT_EQ(status, 1);
  EXPECT_NE(log.find("no images"), std::string::npos) << log;
  log = RunDehazeCli("-h", &status);
  EXPECT_EQ(status, 0);
  EXPECT_NE(log.find("Dehaze.guided_radius"), std::string::npos) << log;
}

TEST(DehazeFolderLibrary, SceneScopeUsesOneAirlightForEveryFrame) {
  // Three frames of one smoke with slightly different estimates: "scene" dehazes all of
  // them with the per-channel median, recorded beside the frames' own estimates.
  test::TempDir tmp("dehaze_scene_scope");
  const fs::path in = tmp / "in";
  fs::create_directories(in);
  const Airlight veils[] = {{0.80f, 0.80f, 0.80f}, {0.84f, 0.76f, 0.70f}, {0.90f, 0.70f, 0.75f}};
  for (int i = 0; i < 3; ++i) {
    WritePng(in / ("f" + std::to_string(i) + ".png"), test::MakeSyntheticHaze(90, 60, veils[i]).hazy);
  }
  DehazeFolderOptions f;
  f.image_path = in;
  f.output_path = tmp / "frame";
  f.progress = false;
  DehazeOptions o;
  const auto per_frame = DehazeFolder(f, o);
  o.airlight_scope = AirlightScope::kScene;
  f.output_path = tmp / "scene";
  const auto scene = DehazeFolder(f, o);
  std::vector<Airlight> estimates;
  for (const auto& [name, a] : per_frame.airlight) estimates.push_back(a);
  const Airlight median = MedianAirlight(estimates);
  for (const auto& [name, a] : scene.airlight) EXPECT_EQ(a, median) << name;
  const auto doc = nlohmann::json::parse(ReadFileToString(tmp / "scene" / "airlight.json"));
  EXPECT_FLOAT_EQ(doc["scene_airlight"][1].get<float>(), median[1]);
  EXPECT_FLOAT_EQ(doc["frame_airlight"]["f2.png"][0].get<float>(), per_frame.airlight.at("f2.png")[0]);
  EXPECT_EQ(doc["options"]["Dehaze.airlight_scope"], "scene");
  // f0's own estimate is far from the median: its pseudo-clean frame changes.
  EXPECT_NE(ReadFileToString(tmp / "frame" / "f0.png"), ReadFileToString(tmp / "scene" / "f0.png"));
}

TEST(DehazeCli, GivenAirlightIsUsedForEveryFrameAndRecorded) {
  REQUIRE_BINARY();
  test::TempDir tmp("dehaze_given_airlight");
  const fs::path in = tmp / "in";
  fs::create_directories(in);
  const auto haze = test::MakeSyntheticHaze(90, 60, {0.84f, 0.76f, 0.70f});
  WritePng(in / "f0.png", haze.hazy);
  WritePng(in / "f1.png", test::MakeSyntheticHaze(90, 60, {0.8f, 0.8f, 0.8f}).hazy);
  int status = -1;
  std::string log = RunDehazeCli("--image_path " + Quote(in) + " --output_path " + Quote(tmp / "out") +
                                     " --Dehaze.airlight 0.84,0.76,0.7 --Dehaze.gamma 1",
                                 &status);
  ASSERT_EQ(status, 0) << log;
  const auto doc = nlohmann::json::parse(ReadFileToString(tmp / "out" / "airlight.json"));
  for (const char* name : {"f0.png", "f1.png"}) {
    EXPECT_FLOAT_EQ(doc["images"][name][0].get<float>(), 0.84f) << name;
    EXPECT_FLOAT_EQ(doc["images"][name][2].get<float>(), 0.70f) << name;
  }
  EXPECT_FLOAT_EQ(doc["given_airlight"][1].get<float>(), 0.76f);
  EXPECT_FLOAT_EQ(doc["options"]["Dehaze.airlight"][1].get<float>(), 0.76f);
  // The frame is the library's recovery with that airlight (no estimate), not the default one.
  DehazeOptions o;
  o.gamma = 1;
  o.airlight = Airlight{0.84f, 0.76f, 0.70f};
  DehazeResult given;
  DehazeWorkspace ws;
  const RgbImage hazy = ReadImage(in / "f0.png");
  DehazeInto(hazy, o, &given, &ws, &*o.airlight);
  const RgbImage written = ReadImage(tmp / "out" / "f0.png");
  ASSERT_EQ(written.data.size(), given.J.data.size());
  double max_diff = 0;
  for (size_t i = 0; i < written.data.size(); ++i) {
    max_diff = std::max(max_diff, double(std::abs(written.data[i] - given.J.data[i])));
  }
  EXPECT_LE(max_diff, 1.0 / 255 + 1e-6);  // 8-bit PNG quantisation only

  for (const char* bad : {"1,2", "0.8,0,0.8", "0.8,x,0.8", "3,1,1"}) {
    log = RunDehazeCli(
        "--image_path " + Quote(in) + " --output_path " + Quote(tmp / "bad") + " --Dehaze.airlight " + bad, &status);
    EXPECT_EQ(status, 1) << bad;
    EXPECT_NE(log.find("Dehaze.airlight"), std::string::npos) << log;
  }
  EXPECT_FALSE(fs::exists(tmp / "bad" / "airlight.json"));
}

TEST(DehazeFolderLibrary, GreyAndTinyImagesInAFolder) {
  // Library-level (no binary needed): a grey-scale PNG and a 1-pixel PNG go through.
  test::TempDir tmp("dehaze_folder_lib");
  const fs::path in = tmp / "in", out = tmp / "out";
  fs::create_directories(in);
  cv::Mat grey(20, 30, CV_8UC1, cv::Scalar(140));
  grey(cv::Rect(5, 5, 10, 10)).setTo(40);
  ASSERT_TRUE(cv::imwrite((in / "grey.png").string(), grey));
  cv::Mat one(1, 1, CV_8UC3, cv::Scalar(30, 90, 200));
  ASSERT_TRUE(cv::imwrite((in / "one.png").string(), one));
  DehazeFolderOptions f;
  f.image_path = in;
  f.output_path = out;
  f.progress = false;
  f.write_transmission = true;
  const auto summary = DehazeFolder(f, DehazeOptions());
  ASSERT_EQ(summary.airlight.size(), 2u);
  const RgbImage g = ReadImage(out / "grey.png");
  EXPECT_EQ(g.width, 30);
  for (size_t i = 0; i < g.num_pixels(); ++i) {
    ASSERT_EQ(g.data[3 * i], g.data[3 * i + 1]);
    ASSERT_EQ(g.data[3 * i], g.data[3 * i + 2]);
  }
  const RgbImage o = ReadImage(out / "one.png");
  EXPECT_EQ(o.width, 1);
  EXPECT_TRUE(fs::exists(out / "transmission" / "one.tiff"));
}

}  // namespace
}  // namespace smokegs::dehaze
