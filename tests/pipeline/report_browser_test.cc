// The scene report in headless Chromium (Debian's `chromium`): it loads without console
// output, its scripts run (the sliders get their split), and moving a slider moves the
// split on screen. Skips where Chromium is absent (scripts/install_deps.sh installs it).
//
// The report is written directly (no pipeline run) for a workspace whose restored views
// are blue and whose smoky inputs are red: the red share of a screenshot is the slider's
// "before" share.
#include <opencv2/imgcodecs.hpp>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "smokegs/io/file_util.h"
#include "smokegs/pipeline/report.h"
#include "test_util.h"

namespace smokegs::pipeline {
namespace {
namespace fs = std::filesystem;

std::string Chromium() {
  for (const char* name : {"chromium", "chromium-browser", "google-chrome"}) {
    if (test::HaveProgram(name)) return name;
  }
  return "";
}

void WriteSolid(const fs::path& path, const cv::Scalar& bgr) {
  EnsureDirectory(path.parent_path());
  ASSERT_TRUE(cv::imwrite(path.string(), cv::Mat(120, 160, CV_8UC3, bgr)));
}

// Pixels within 40 of `bgr` in every channel.
size_t CountColour(const cv::Mat& image, const cv::Vec3b& bgr) {
  size_t n = 0;
  for (int y = 0; y < image.rows; ++y) {
    for (int x = 0; x < image.cols; ++x) {
      const cv::Vec3b p = image.at<cv::Vec3b>(y, x);
      n += std::abs(p[0] - bgr[0]) < 40 && std::abs(p[1] - bgr[1]) < 40 && std::abs(p[2] - bgr[2]) < 40;
    }
  }
  return n;
}

class ReportBrowserTest : public ::testing::Test {
 protected:
  void SetUp() override {
    chromium_ = Chromium();
    if (chromium_.empty()) GTEST_SKIP() << "chromium is not installed (scripts/install_deps.sh installs it)";
    const fs::path ws = dir_ / "ws";
    WriteSolid(ws / "final/frame_000000.jpg", {200, 60, 20});    // restored: blue
    WriteSolid(dir_ / "smoky/frame_000000.png", {30, 30, 210});  // smoky: red
    for (int f = 0; f < 3; ++f) {
      WriteSolid(ws / "flythrough/frames" / ("path_00000" + std::to_string(f) + ".png"), {40, 200, 40});
    }
    EnsureDirectory(ws / "sfm/colmap");
    WriteFileAtomic(ws / "sfm/colmap/sfm_summary.json",
                    R"({"images_registered": 7, "images_total": 8, "points3D": 885, "mean_reprojection_error": 0.3,
                        "unregistered": ["frame_000014.png"], "camera_model": "PINHOLE", "matcher": "exhaustive"})");
    html_ = ws / "report/report.html";
    EnsureDirectory(html_.parent_path());
    WriteSceneReport(ws, "browser", {{"final", ws / "final"}}, {}, html_,
                     {dir_ / "smoky", ws / "flythrough", ws / "sfm/colmap/sfm_summary.json"});
  }

  // Runs Chromium headless on the report with `hash`; returns its stderr+stdout.
  std::string Run(const std::string& flags, const std::string& hash) {
    std::string out;
    const std::string cmd = chromium_ +
                            " --headless --no-sandbox --disable-gpu --hide-scrollbars --no-first-run "
                            "--enable-logging=stderr --v=0 --virtual-time-budget=3000 " +
                            flags + " 'file://" + html_.string() + hash + "' 2>&1";
    EXPECT_EQ(test::RunCommand(cmd, &out), 0) << out;
    return out;
  }

  test::TempDir dir_{"smokegs_report_browser"};
  std::string chromium_;
  fs::path html_;
};

TEST_F(ReportBrowserTest, LoadsWithoutConsoleOutputAndTheSliderMoves) {
  // No console messages at all (errors, warnings, logs), and the scripts ran: the DOM has
  // the slider's split and the fly-through's first frame.
  const std::string dom = Run("--dump-dom", "#slider=30&still");
  EXPECT_EQ(dom.find(":CONSOLE"), std::string::npos) << dom.substr(0, 4000);
  EXPECT_EQ(dom.find("Uncaught"), std::string::npos) << dom.substr(0, 4000);
  EXPECT_NE(dom.find("width: 30%"), std::string::npos) << "slider script did not run";
  EXPECT_NE(dom.find("id=\"flythrough\" alt=\"fly-through\" src=\"data:image/jpeg"), std::string::npos);
  EXPECT_NE(dom.find("7 of 8"), std::string::npos);
  EXPECT_NE(dom.find("frame_000014.png"), std::string::npos);

  // On screen: with the split at 10 % about a tenth of the slider is the red smoky input,
  // at 90 % about nine tenths.
  const cv::Vec3b red(30, 30, 210), blue(200, 60, 20);
  std::map<int, std::pair<size_t, size_t>> shares;
  for (int split : {10, 90}) {
    const fs::path shot = dir_ / ("shot" + std::to_string(split) + ".png");
    Run("--window-size=1000,2400 --screenshot=" + shot.string(), "#slider=" + std::to_string(split) + "&still");
    const cv::Mat image = cv::imread(shot.string());
    ASSERT_FALSE(image.empty()) << shot;
    shares[split] = {CountColour(image, red), CountColour(image, blue)};
  }
  const auto [red10, blue10] = shares[10];
  const auto [red90, blue90] = shares[90];
  EXPECT_GT(red10, 1000u);
  EXPECT_GT(red90, 5 * red10) << red10 << " " << red90;
  EXPECT_GT(blue10, blue90 + 4 * red10) << blue10 << " " << blue90;
}

}  // namespace
}  // namespace smokegs::pipeline
