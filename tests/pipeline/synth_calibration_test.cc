// The synthetic generator's realistic look, calibrated against what the method's first
// stage (the dark channel prior) makes of real smoke photographs. Here rather than in
// tests/synth because it needs both modules.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "smokegs/dehaze/dark_channel.h"
#include "smokegs/eval/metrics.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/image.h"
#include "smokegs/synth/synthesize.h"
#include "test_util.h"

namespace smokegs::synth {
namespace {

// What the dark channel prior makes of a look's smoky frames, against their clean frames.
struct LookMeasurement {
  Eigen::Vector3d smoky_mean = Eigen::Vector3d::Zero(), clean_mean = Eigen::Vector3d::Zero();
  double smoky_std = 0, clean_std = 0;
  double dcp_psnr_gamma_half = 0, dcp_psnr_gamma_one = 0;
  double airlight_min_channel = 0;  // the DCP's estimate, mean over the frames
  // The clean frames' black level: the 1st percentile of each pixel's darkest channel,
  // mean over the frames (real clean photographs: 0.00-0.08; a veil lifts it).
  double clean_black_level = 0;
  double clean_dark_patches = 0;  // DarkPatchFraction of the clean frames, mean
};

// The fraction of pixels whose dark channel (the method's 15 px patch) is below 0.1: the
// patches where the dark channel prior's assumption holds.
double DarkPatchFraction(const RgbImage& image) {
  const FloatImage dark = dehaze::DarkChannel(image, 15);
  double below = 0;
  for (float v : dark.data) below += v < 0.1f;
  return below / double(dark.data.size());
}

LookMeasurement MeasureLook(const std::string& look) {
  SynthOptions o;
  o.preset = "small";
  o.look = ParseEnum(Looks(), look, "look");
  o.num_train = 6;
  o.num_test = 0;
  const SceneSynthesizer synth(o);
  const size_t views = synth.captures().size();
  LookMeasurement m;
  double smoky_sq = 0, clean_sq = 0, pixels = 0;
  for (size_t i = 0; i < views; ++i) {
    const RenderedView r = synth.Render(i, true);
    for (size_t p = 0; p < r.clean.num_pixels(); ++p) {
      for (int k = 0; k < 3; ++k) {
        const double s = r.smoky.data[3 * p + size_t(k)], c = r.clean.data[3 * p + size_t(k)];
        m.smoky_mean[k] += s;
        m.clean_mean[k] += c;
        smoky_sq += s * s;
        clean_sq += c * c;
      }
    }
    pixels += double(r.clean.num_pixels());
    m.clean_black_level += BlackLevel(r.clean) / double(views);
    m.clean_dark_patches += DarkPatchFraction(r.clean) / double(views);
    dehaze::DehazeOptions dcp;
    dcp.linearize = 1.0;  // the real photographs' relations are of the DCP on encoded values
    dcp.gamma = 1.0;
    const dehaze::DehazeResult one = Dehaze(r.smoky, dcp);
    dcp.gamma = 0.5;
    const dehaze::DehazeResult half = Dehaze(r.smoky, dcp);
    m.dcp_psnr_gamma_one += eval::Psnr(one.J, r.clean) / double(views);
    m.dcp_psnr_gamma_half += eval::Psnr(half.J, r.clean) / double(views);
    m.airlight_min_channel += std::min({one.A[0], one.A[1], one.A[2]}) / double(views);
  }
  m.smoky_mean /= pixels;
  m.clean_mean /= pixels;
  m.smoky_std = std::sqrt(smoky_sq / (3 * pixels) - std::pow(m.smoky_mean.mean(), 2));
  m.clean_std = std::sqrt(clean_sq / (3 * pixels) - std::pow(m.clean_mean.mean(), 2));
  std::printf(
      "[ look ] %-9s smoky %.2f %.2f %.2f (std %.3f) clean %.2f %.2f %.2f (std %.3f, black level %.3f, dark "
      "patches %.2f) DCP gamma 0.5 %.2f dB, gamma 1 %.2f dB, airlight min channel %.2f\n",
      look.c_str(), m.smoky_mean.x(), m.smoky_mean.y(), m.smoky_mean.z(), m.smoky_std, m.clean_mean.x(),
      m.clean_mean.y(), m.clean_mean.z(), m.clean_std, m.clean_black_level, m.clean_dark_patches, m.dcp_psnr_gamma_half,
      m.dcp_psnr_gamma_one, m.airlight_min_channel);
  return m;
}

// The relations of real smoke photographs (RealX3D, issue 16): smoky brighter than clean
// with about half its contrast and a warm veil; clipped windows and lamps put the
// brightest-pixel airlight near white; after the dark channel prior, gamma 0.5 beats
// gamma 1. The classic look keeps the opposite gamma relation it always had.
TEST(SceneLook, RealisticSmokeKeepsTheRelationsOfRealPhotographs) {
  const LookMeasurement real = MeasureLook("realistic");
  for (int k = 0; k < 3; ++k) EXPECT_GT(real.smoky_mean[k], real.clean_mean[k] + 0.08) << k;
  EXPECT_GT(real.smoky_mean.x(), real.smoky_mean.z() + 0.05);  // warm veil
  EXPECT_LT(real.smoky_std, 0.75 * real.clean_std);
  // Near white, far above the warm veil's blue (frames at the ends of the arc miss the window).
  EXPECT_GT(real.airlight_min_channel, 0.9);
  EXPECT_GT(real.airlight_min_channel, real.smoky_mean.z() + 0.15);
  EXPECT_GT(real.dcp_psnr_gamma_half, real.dcp_psnr_gamma_one + 1.0);
  const LookMeasurement classic = MeasureLook("classic");
  EXPECT_GT(classic.dcp_psnr_gamma_one, classic.dcp_psnr_gamma_half);
}

// Real clean photographs (../shared: the SOTS-indoor references, the fox and workshop
// photographs): a black level near 0, a pooled std above 0.18, and a fifth or more of the
// pixels with a dark channel below 0.1. The realistic look's clean frames (printed by the
// test above) are lifted (black level 0.25), flatter (0.145) and have no dark patch at all,
// which is what makes gamma 0.5 win after the dark channel prior there (README, "How real
// the embedded clean frames are"); this test states the photographs' side.
TEST(SceneLook, RealCleanPhotographsHaveDarkPatches) {
  SMOKEGS_REQUIRE_SHARED("datasets");
  const std::filesystem::path shared = test::SharedDir() / "datasets";
  for (const char* folder : {"sots_indoor/gt", "fox_colmap/images", "workshop_colmap/dense/0/images"}) {
    const std::filesystem::path dir = shared / folder;
    if (!std::filesystem::exists(dir)) continue;
    std::vector<double> black, spread, dark;
    for (const std::filesystem::path& file : ListImageFiles(dir)) {
      if (black.size() == 12) break;
      const RgbImage image = ReadImage(file);
      black.push_back(BlackLevel(image));
      dark.push_back(DarkPatchFraction(image));
      double sum = 0, sum_sq = 0;
      for (float v : image.data) sum += v, sum_sq += double(v) * v;
      const double n = double(image.data.size()), mean = sum / n;
      spread.push_back(std::sqrt(std::max(0.0, sum_sq / n - mean * mean)));
    }
    ASSERT_FALSE(black.empty()) << dir;
    std::sort(black.begin(), black.end());
    std::sort(spread.begin(), spread.end());
    std::sort(dark.begin(), dark.end());
    const double median_black = black[black.size() / 2], median_std = spread[spread.size() / 2];
    const double median_dark = dark[dark.size() / 2];
    std::printf("[ real ] %-30s %zu photographs: black level %.3f, std %.3f, dark patches %.2f (medians)\n", folder,
                black.size(), median_black, median_std, median_dark);
    EXPECT_LT(median_black, 0.1) << folder;
    EXPECT_GT(median_std, 0.18) << folder;
    EXPECT_GT(median_dark, 0.15) << folder;
  }
}

}  // namespace
}  // namespace smokegs::synth
