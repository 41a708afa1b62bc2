// Real hazy/clear pairs: ../shared/datasets/sots_indoor (RESIDE SOTS-indoor, 30 pairs).
//  * quality: the method's DCP on the encoded values (linearize 1) with gamma = 1, mean
//    PSNR vs gt/ >= 19.5 dB (the He-Zhang reference scores 19.38 dB there, the hazy inputs
//    11.49 dB) -- SOTS was hazed in encoded values, so this is its matching model;
//  * the defaults (the DCP in radiance): >= 17.5 dB and well above the method's gamma 0.5;
//  * agreement: at the reference's parameters, PSNR vs reference_he_zhang/ >= 33 dB and
//    airlight within 0.03 of its airlight.json (BGR order) with the same estimator.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "dehaze/dehaze_test_util.h"
#include "smokegs/dehaze/dark_channel.h"
#include "smokegs/io/file_util.h"
#include "test_util.h"

namespace smokegs::dehaze {
namespace {

namespace fs = std::filesystem;
using test::Psnr;
using test::Quantized;

fs::path SotsDir() { return test::SharedDir() / "datasets/sots_indoor"; }

std::vector<fs::path> HazyFiles() { return ListImageFiles(SotsDir() / "hazy"); }

// PSNR of the dehazed (8-bit) frames against gt/: mean and worst, and the hazy inputs' mean.
struct SotsScore {
  double mean = 0, worst = 1e9, hazy = 0;
};
SotsScore Score(const std::vector<fs::path>& files, const DehazeOptions& o) {
  SotsScore score;
  for (const fs::path& f : files) {
    const RgbImage hazy = ReadImage(f);
    const RgbImage gt = ReadImage(SotsDir() / "gt" / f.filename());
    const double psnr = Psnr(Quantized(Dehaze(hazy, o).J), gt);
    score.mean += psnr / double(files.size());
    score.hazy += Psnr(hazy, gt) / double(files.size());
    score.worst = std::min(score.worst, psnr);
  }
  return score;
}

TEST(Sots, DefaultsWithGammaOneBeatTheReferenceScore) {
  SMOKEGS_REQUIRE_SHARED("datasets/sots_indoor");
  const auto files = HazyFiles();
  ASSERT_EQ(files.size(), 30u);
  DehazeOptions o;
  o.gamma = 1.0;
  o.linearize = 1.0;
  const SotsScore score = Score(files, o);
  std::printf("SOTS-indoor, encoded values with gamma 1: mean PSNR %.2f dB (worst %.2f), hazy %.2f dB\n", score.mean,
              score.worst, score.hazy);
  EXPECT_GE(score.mean, 19.5);
}

TEST(Sots, DefaultsInRadianceBeatTheMethodsGammaHalf) {
  SMOKEGS_REQUIRE_SHARED("datasets/sots_indoor");
  const auto files = HazyFiles();
  ASSERT_EQ(files.size(), 30u);
  DehazeOptions paper;
  paper.linearize = 1.0;
  paper.gamma = 0.5;
  const double defaults = Score(files, DehazeOptions()).mean, method = Score(files, paper).mean;
  // Measured 18.05 vs 14.71 dB.
  std::printf("SOTS-indoor: defaults (radiance) %.2f dB, the method's recipe (gamma 0.5) %.2f dB\n", defaults, method);
  EXPECT_GE(defaults, 17.5);
  EXPECT_GE(defaults, method + 2.0);
}

TEST(Sots, AgreesWithTheHeZhangReferenceAtItsParameters) {
  SMOKEGS_REQUIRE_SHARED("datasets/sots_indoor");
  const auto files = HazyFiles();
  ASSERT_EQ(files.size(), 30u);
  const nlohmann::json airlight =
      nlohmann::json::parse(ReadFileToString(SotsDir() / "reference_he_zhang/airlight.json"));
  DehazeOptions o;
  o.airlight_method = AirlightMethod::kMean;
  o.guided_window = 60;
  o.guided_eps = 1e-4;
  o.gamma = 1.0;
  o.linearize = 1.0;
  double sum = 0.0, worst = 1e9, worst_airlight = 0.0;
  for (const fs::path& f : files) {
    const std::string stem = f.stem().string();
    const auto& entry = airlight.at(stem);
    // The reference's own parameters, recorded next to its output.
    ASSERT_EQ(entry.at("patch").get<int>(), o.patch_size);
    ASSERT_DOUBLE_EQ(entry.at("omega").get<double>(), o.omega);
    ASSERT_EQ(entry.at("gf_window").get<int>(), o.guided_window);
    ASSERT_DOUBLE_EQ(entry.at("gf_eps").get<double>(), o.guided_eps);
    ASSERT_DOUBLE_EQ(entry.at("t0").get<double>(), o.t_min);
    const auto bgr = entry.at("A_bgr").get<std::vector<double>>();
    const RgbImage hazy = ReadImage(f);
    const RgbImage ref = ReadImage(SotsDir() / "reference_he_zhang" / f.filename());
    const DehazeResult r = Dehaze(hazy, o);
    const double psnr = Psnr(Quantized(r.J), ref);
    double airlight_err = 0.0;
    for (int c = 0; c < 3; ++c) {
      airlight_err = std::max(airlight_err, std::abs(double(r.A[c]) - bgr[2 - c]));
    }
    EXPECT_LE(airlight_err, 0.03) << stem;
    sum += psnr;
    worst = std::min(worst, psnr);
    worst_airlight = std::max(worst_airlight, airlight_err);
  }
  const double mean = sum / double(files.size());
  std::printf(
      "SOTS-indoor vs He-Zhang reference: mean PSNR %.2f dB (worst %.2f), max airlight "
      "error %.4f\n",
      mean, worst, worst_airlight);
  EXPECT_GE(mean, 33.0);
}

}  // namespace
}  // namespace smokegs::dehaze
