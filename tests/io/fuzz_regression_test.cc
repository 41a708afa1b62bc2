// Every input a fuzzer ever crashed on (tests/fuzz/regressions/<target>/) must now be a
// clean smokegs::Error or parse, under the normal build and under ASan + UBSan.
#include <functional>
#include <map>

#include <gtest/gtest.h>

#include "smokegs/io/colmap_model.h"
#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/transforms.h"
#include "test_util.h"

namespace fs = std::filesystem;

namespace smokegs {
namespace {

using Parser = std::function<void(std::string_view)>;

const std::map<std::string, Parser>& Parsers() {
  static const std::map<std::string, Parser> parsers = {
      {"cameras_binary_fuzz",
       [](std::string_view b) {
         Reconstruction m;
         ParseCamerasBinary(b, "x", &m);
       }},
      {"images_binary_fuzz",
       [](std::string_view b) {
         Reconstruction m;
         ParseImagesBinary(b, "x", &m);
       }},
      {"points3d_binary_fuzz",
       [](std::string_view b) {
         Reconstruction m;
         ParsePoints3DBinary(b, "x", &m);
       }},
      {"cameras_text_fuzz",
       [](std::string_view b) {
         Reconstruction m;
         ParseCamerasText(b, "x", &m);
       }},
      {"images_text_fuzz",
       [](std::string_view b) {
         Reconstruction m;
         ParseImagesText(b, "x", &m);
       }},
      {"points3d_text_fuzz",
       [](std::string_view b) {
         Reconstruction m;
         ParsePoints3DText(b, "x", &m);
       }},
      {"transforms_fuzz", [](std::string_view b) { ParseTransforms(b, "/nonexistent/t.json"); }},
  };
  return parsers;
}

TEST(FuzzRegressions, EveryCommittedCrashInputIsACleanError) {
  const fs::path root = fs::path(SMOKEGS_SOURCE_DIR) / "tests" / "fuzz" / "regressions";
  ASSERT_TRUE(fs::is_directory(root)) << root;
  size_t cases = 0;
  for (const auto& dir : fs::directory_iterator(root)) {
    // Readers outside io replay theirs in tests/splat/checkpoint_robustness_test.cc and
    // tests/splat/medium_test.cc (medium_fuzz).
    const std::string target = dir.path().filename().string();
    if (target == "checkpoint_fuzz" || target == "ply_fuzz" || target == "medium_fuzz") continue;
    const auto it = Parsers().find(target);
    ASSERT_NE(it, Parsers().end()) << "no parser for " << dir.path();
    for (const auto& file : fs::directory_iterator(dir.path())) {
      const std::string bytes = ReadFileToString(file.path());
      try {
        it->second(bytes);
      } catch (const Error&) {
      }
      ++cases;
    }
  }
  EXPECT_GT(cases, 0u);
}

// Found by the 10-minute transforms_fuzz run: "w": 6e41 was cast to int (undefined).
TEST(FuzzRegressions, ImageSizeOutsideIntRangeIsAClearError) {
  for (const char* size : {"6e41", "-1e12", "0.5", "1e7"}) {
    EXPECT_ERROR_CONTAINS(
        ParseTransforms(
            std::string(R"({"fl_x": 100, "w": )") + size +
                R"(, "h": 10, "frames": [{"file_path": "a.png", "transform_matrix": [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}]})",
            "t.json"),
        "must be in [1, 1048576]")
        << size;
  }
}

TEST(FuzzRegressions, HugeJsonNumberIsMalformedJson) {
  EXPECT_ERROR_CONTAINS(ParseTransforms(R"({"fl_x": 1e999, "frames": []})", "t.json"), "t.json: malformed JSON");
}

}  // namespace
}  // namespace smokegs
