// The dehaze pipeline on synthetic haze with known A and t, its options, and bad input.
#include "smokegs/dehaze/dark_channel.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "dehaze/dehaze_test_util.h"
#include "smokegs/io/error.h"
#include "test_util.h"

namespace smokegs::dehaze {
namespace {

using test::MakeSyntheticHaze;
using test::Psnr;

bool AllFinite(const DehazeResult& r) {
  for (float v : r.J.data) {
    if (!std::isfinite(v)) return false;
  }
  for (float v : r.t.data) {
    if (!std::isfinite(v)) return false;
  }
  for (float a : r.A) {
    if (!std::isfinite(a)) return false;
  }
  return true;
}

TEST(DehazeOptions, DefaultsAreTheMethodsInRadiance) {
  // The method's DCP parameters, run on decoded values without the enhancement gamma (the
  // paper's recipe is linearize 1, gamma 0.5, airlight per frame; datasets/README.md says why).
  const DehazeOptions o;
  EXPECT_EQ(o.patch_size, 15);
  EXPECT_DOUBLE_EQ(o.omega, 0.95);
  EXPECT_DOUBLE_EQ(o.airlight_fraction, 0.001);
  EXPECT_EQ(o.guided_radius, 61);
  EXPECT_DOUBLE_EQ(o.guided_eps, 1e-3);
  EXPECT_DOUBLE_EQ(o.t_min, 0.1);
  EXPECT_DOUBLE_EQ(o.gamma, 1.0);
  EXPECT_DOUBLE_EQ(o.linearize, 2.2);
  EXPECT_NO_THROW(o.Check());
  EXPECT_EQ(o.GuidedWindow().size(), 123);
}

TEST(DehazeOptions, CheckNamesTheBadOption) {
  auto message = [](auto mutate) {
    DehazeOptions o;
    mutate(o);
    return test::ErrorMessage([&] { o.Check(); });
  };
  EXPECT_NE(message([](DehazeOptions& o) { o.patch_size = 0; }).find("Dehaze.patch_size"), std::string::npos);
  EXPECT_NE(message([](DehazeOptions& o) { o.omega = 1.5; }).find("Dehaze.omega"), std::string::npos);
  EXPECT_NE(message([](DehazeOptions& o) { o.airlight_fraction = 0; }).find("Dehaze.airlight_fraction"),
            std::string::npos);
  EXPECT_NE(message([](DehazeOptions& o) { o.guided_radius = -1; }).find("Dehaze.guided_radius"), std::string::npos);
  EXPECT_NE(message([](DehazeOptions& o) { o.guided_window = -2; }).find("Dehaze.guided_window"), std::string::npos);
  EXPECT_NE(message([](DehazeOptions& o) { o.guided_eps = 0; }).find("Dehaze.guided_eps"), std::string::npos);
  EXPECT_NE(message([](DehazeOptions& o) { o.t_min = 0; }).find("Dehaze.t_min"), std::string::npos);
  EXPECT_NE(message([](DehazeOptions& o) { o.gamma = -1; }).find("Dehaze.gamma"), std::string::npos);
  EXPECT_NE(message([](DehazeOptions& o) { o.omega = std::nan(""); }).find("Dehaze.omega"), std::string::npos);
}

TEST(DarkChannel, HazeFreeSceneHasZeroDarkChannelAndHazeLiftsIt) {
  const auto s = MakeSyntheticHaze(96, 72, {0.8f, 0.85f, 0.9f});
  const FloatImage clean_dark = DarkChannel(s.clean, 15);
  for (float v : clean_dark.data) ASSERT_EQ(v, 0.f);
  // Hazed: min_c I^c >= min_c A^c (1 - t) > 0 everywhere.
  const FloatImage hazy_dark = DarkChannel(s.hazy, 15);
  for (float v : hazy_dark.data) ASSERT_GT(v, 0.f);
}

TEST(Airlight, BrightestAndMeanPickTheHaziestRegion) {
  const Airlight A = {0.80f, 0.86f, 0.93f};
  const auto s = MakeSyntheticHaze(240, 180, A);
  for (const char* method : {"brightest", "mean"}) {
    DehazeOptions o;
    o.airlight_method = ParseEnum(AirlightMethods(), method, "method");
    const Airlight est = EstimateAirlight(s.hazy, DarkChannel(s.hazy, o.patch_size), o);
    std::printf("airlight %-9s est (%.4f %.4f %.4f) true (%.4f %.4f %.4f)\n", method, est[0], est[1], est[2], A[0],
                A[1], A[2]);
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(est[c], A[c], 0.02) << method << " channel " << c;
  }
}

TEST(Airlight, ClippedEmittersAreNotTakenForTheAirlight) {
  // A warm veil (known A) with a clipped white "window": the plain estimate takes the
  // window; with airlight_clip the veil's own colour is found again.
  const Airlight A = {0.86f, 0.78f, 0.66f};
  auto s = MakeSyntheticHaze(240, 180, A);
  for (int y = 10; y < 50; ++y) {
    for (int x = 150; x < 200; ++x) {
      float* p = s.hazy.pixel(x, y);
      p[0] = p[1] = p[2] = 1.f;
    }
  }
  DehazeOptions o;
  const FloatImage dark = DarkChannel(s.hazy, o.patch_size);
  const Airlight plain = EstimateAirlight(s.hazy, dark, o);
  for (int c = 0; c < 3; ++c) EXPECT_FLOAT_EQ(plain[c], 1.f);  // fooled by the window
  o.airlight_clip = 0.97;
  const Airlight robust = EstimateAirlight(s.hazy, dark, o);
  for (int c = 0; c < 3; ++c) EXPECT_NEAR(robust[c], A[c], 0.03) << "channel " << c;
  // Everything clipped: all pixels are candidates again (no empty set).
  RgbImage white(20, 20, 1.f);
  const Airlight w = EstimateAirlight(white, DarkChannel(white, o.patch_size), o);
  for (int c = 0; c < 3; ++c) EXPECT_FLOAT_EQ(w[c], 1.f);
  o.airlight_clip = 0;
  EXPECT_THROW(o.Check(), Error);
  o.airlight_clip = 1;
  EXPECT_EQ(test::ErrorMessage([] { ParseEnum(AirlightScopes(), "room", "--Dehaze.airlight_scope"); }),
            "--Dehaze.airlight_scope must be frame, scene, haze_lines or auto, not 'room'");
}

TEST(Airlight, MedianOfFramesAndGivenAirlight) {
  const Airlight m = MedianAirlight({{0.9f, 0.1f, 0.5f}, {0.7f, 0.3f, 0.4f}, {0.8f, 0.2f, 0.9f}});
  EXPECT_FLOAT_EQ(m[0], 0.8f);
  EXPECT_FLOAT_EQ(m[1], 0.2f);
  EXPECT_FLOAT_EQ(m[2], 0.5f);
  const Airlight even = MedianAirlight({{0.2f, 0.2f, 0.2f}, {0.4f, 0.6f, 0.8f}});
  EXPECT_FLOAT_EQ(even[1], 0.4f);
  EXPECT_THROW(MedianAirlight({}), Error);
  // A given airlight is used as is: the same as estimating when it is the estimate.
  const auto s = MakeSyntheticHaze(120, 90, {0.8f, 0.85f, 0.9f});
  DehazeOptions o;
  DehazeResult estimated, given;
  DehazeWorkspace ws;
  DehazeInto(s.hazy, o, &estimated, &ws);
  DehazeInto(s.hazy, o, &given, &ws, &estimated.A);
  EXPECT_EQ(given.J.data, estimated.J.data);
  const Airlight other = {0.5f, 0.5f, 0.5f};
  DehazeInto(s.hazy, o, &given, &ws, &other);
  EXPECT_EQ(given.A, other);
  EXPECT_NE(given.J.data, estimated.J.data);
}

TEST(Airlight, BrightestTakesTheBrightestCandidateAndMeanAveragesThem) {
  // 100x100 = 10000 pixels, 0.1 % -> 10 candidates. A flat dark image with an 8x8 bright
  // block (dark channel 0.6 over 64 > 10 pixels of its inner part) with one extra-bright
  // pixel: "brightest" must return exactly that pixel; "mean" a value in between.
  RgbImage image(100, 100, 0.05f);
  for (int y = 40; y < 48; ++y) {
    for (int x = 40; x < 48; ++x) {
      float* p = image.pixel(x, y);
      p[0] = 0.6f;
      p[1] = 0.7f;
      p[2] = 0.8f;
    }
  }
  // Candidates are the 10 lowest-index pixels among the 36 tied inner ones (row 41 first).
  float* peak = image.pixel(43, 41);
  peak[0] = 0.65f;
  peak[1] = 0.9f;
  peak[2] = 0.95f;
  DehazeOptions o;
  o.patch_size = 3;
  const FloatImage dark = DarkChannel(image, o.patch_size);
  const Airlight brightest = EstimateAirlight(image, dark, o);
  EXPECT_FLOAT_EQ(brightest[0], 0.65f);
  EXPECT_FLOAT_EQ(brightest[1], 0.9f);
  EXPECT_FLOAT_EQ(brightest[2], 0.95f);
  o.airlight_method = AirlightMethod::kMean;
  const Airlight mean = EstimateAirlight(image, dark, o);
  EXPECT_GE(mean[1], 0.7f);
  EXPECT_LT(mean[1], 0.9f);
}

struct SyntheticScore {
  Airlight A{};
  double airlight_error = 0.0;  // max over channels
  double psnr = 0.0;            // where the true t >= 0.3
  double hazy_psnr = 0.0;
  double t_error = 0.0;  // mean |t - t_true| where t_true >= 0.3
};

// Runs the pipeline at the method's defaults except omega = 1 (remove all the haze;
// omega < 1 deliberately keeps some) and gamma = 1 (compare radiance with radiance), on
// a frame of the method's working size (1800x1200, the benchmark frame): the guided
// filter's radius 61 is meant for frames of that size.
SyntheticScore ScoreSynthetic(test::HazeLayout layout, const char* name) {
  const Airlight A = {0.80f, 0.86f, 0.93f};
  const auto s = MakeSyntheticHaze(1800, 1200, A, layout);
  DehazeOptions o;
  o.omega = 1.0;
  o.gamma = 1.0;
  o.linearize = 1.0;  // this haze is composited in the values themselves
  const DehazeResult r = Dehaze(s.hazy, o);
  EXPECT_TRUE(AllFinite(r));
  SyntheticScore score;
  score.A = r.A;
  for (int c = 0; c < 3; ++c) {
    score.airlight_error = std::max(score.airlight_error, double(std::abs(r.A[c] - A[c])));
  }
  std::vector<uint8_t> mask(s.t.data.size());
  size_t n = 0;
  for (size_t i = 0; i < mask.size(); ++i) {
    mask[i] = s.t.data[i] >= 0.3f;
    if (mask[i]) {
      score.t_error += std::abs(r.t.data[i] - s.t.data[i]);
      ++n;
    }
  }
  score.t_error /= double(n);
  score.psnr = Psnr(r.J, s.clean, &mask);
  score.hazy_psnr = Psnr(s.hazy, s.clean, &mask);
  std::printf(
      "synthetic %-6s: A (%.4f %.4f %.4f) vs (%.2f %.2f %.2f), max error %.4f; where "
      "t >= 0.3: mean |t err| %.4f, PSNR %.2f dB (hazy %.2f dB)\n",
      name, r.A[0], r.A[1], r.A[2], A[0], A[1], A[2], score.airlight_error, score.t_error, score.psnr, score.hazy_psnr);
  return score;
}

TEST(Dehaze, RecoversSyntheticHazeOverASmoothFloor) {
  const SyntheticScore s = ScoreSynthetic(test::HazeLayout::kFloor, "floor");
  EXPECT_LE(s.airlight_error, 0.02);
  EXPECT_GE(s.psnr, 30.0);
}

TEST(Dehaze, RecoversSyntheticHazeOverAWavyWall) {
  const SyntheticScore s = ScoreSynthetic(test::HazeLayout::kWave, "wave");
  EXPECT_LE(s.airlight_error, 0.02);
  EXPECT_GE(s.psnr, 30.0);
}

TEST(Dehaze, SyntheticHazeWithSharpDepthEdgesIsMuchImproved) {
  // Sharp depth edges: the known DCP limitation (patch halo, guided-filter texture
  // copying within a radius of the edge). Measured 28.4 dB; asserted: clearly restored.
  const SyntheticScore s = ScoreSynthetic(test::HazeLayout::kBoxes, "boxes");
  EXPECT_LE(s.airlight_error, 0.02);
  EXPECT_GE(s.psnr, 26.0);
  EXPECT_GE(s.psnr, s.hazy_psnr + 10.0);
}

TEST(Dehaze, GammaIsAppliedAfterRecovery) {
  const auto s = MakeSyntheticHaze(64, 48, {0.8f, 0.85f, 0.9f});
  DehazeOptions o;
  o.gamma = 1.0;
  const DehazeResult linear = Dehaze(s.hazy, o);
  o.gamma = 0.5;
  const DehazeResult enhanced = Dehaze(s.hazy, o);
  o.gamma = 0.7;
  const DehazeResult other = Dehaze(s.hazy, o);
  RgbImage separate = linear.J;
  ApplyGamma(&separate, 0.7);
  for (size_t i = 0; i < linear.J.data.size(); ++i) {
    ASSERT_NEAR(separate.data[i], other.J.data[i], 1e-6);
    ASSERT_NEAR(enhanced.J.data[i], std::sqrt(linear.J.data[i]), 1e-6);
    ASSERT_NEAR(other.J.data[i], std::pow(linear.J.data[i], 0.7f), 1e-6);
  }
}

TEST(Dehaze, LinearizeRunsThePhysicsOnDecodedValues) {
  // Haze composited in radiance, then encoded like a camera (x^(1/2.2)): linearize 2.2
  // undoes the encoding, so it recovers the clean frame as well as the DCP does on linear
  // data; the same frames dehazed in their encoded values (the method) are far off
  // (measured in radiance: 34.4 vs 19.5 dB).
  const auto s = MakeSyntheticHaze(480, 360, {0.8f, 0.85f, 0.9f});
  auto encode = [](RgbImage image) {
    for (float& v : image.data) v = std::pow(v, 1.f / 2.2f);
    return image;
  };
  const RgbImage hazy = encode(s.hazy), clean = encode(s.clean);
  DehazeOptions o;
  o.gamma = 1;
  o.omega = 1;           // as ScoreSynthetic: remove all of the haze
  o.guided_radius = 16;  // the method's 61 at 1800x1200, scaled to this frame
  o.linearize = 2.2;
  const DehazeResult lin = Dehaze(hazy, o);
  // The same as decoding, dehazing the linear frame and encoding its result.
  DehazeOptions plain = o;
  plain.linearize = 1;
  const DehazeResult on_linear = Dehaze(s.hazy, plain);
  ASSERT_EQ(lin.J.data.size(), on_linear.J.data.size());
  for (size_t i = 0; i < lin.J.data.size(); ++i) {
    ASSERT_NEAR(lin.J.data[i], std::pow(on_linear.J.data[i], 1.f / 2.2f), 2e-4) << i;
  }
  for (int c = 0; c < 3; ++c) EXPECT_NEAR(lin.A[c], std::pow(on_linear.A[c], 1.f / 2.2f), 1e-4);
  std::vector<uint8_t> seen(s.t.data.size());  // where the scene shows through (t >= 0.3)
  for (size_t i = 0; i < seen.size(); ++i) seen[i] = s.t.data[i] >= 0.3f;
  // Scored in radiance (decoded): this clean scene has a channel at 0 in every pixel, where
  // the encoding's infinite slope would let a 1e-4 radiance error dominate an encoded PSNR.
  auto decode = [](RgbImage image) {
    for (float& v : image.data) v = std::pow(v, 2.2f);
    return image;
  };
  const double psnr_linearized = Psnr(decode(lin.J), s.clean, &seen);
  const double psnr_encoded = Psnr(decode(Dehaze(hazy, plain).J), s.clean, &seen);
  std::printf("encoded haze, radiance PSNR: linearize 2.2 %.2f dB, encoded values %.2f dB, hazy %.2f dB\n",
              psnr_linearized, psnr_encoded, Psnr(s.hazy, s.clean, &seen));
  EXPECT_GE(psnr_linearized, 28.0);
  EXPECT_GE(psnr_linearized, psnr_encoded + 3.0);
  // A given airlight is in the frames' encoding and is reported as given.
  DehazeResult given;
  DehazeWorkspace ws;
  const Airlight encoded_a = lin.A;
  DehazeInto(hazy, o, &given, &ws, &encoded_a);
  EXPECT_EQ(given.A, encoded_a);
  for (size_t i = 0; i < given.J.data.size(); ++i) ASSERT_NEAR(given.J.data[i], lin.J.data[i], 1e-5);
  o.linearize = 0.5;
  EXPECT_NE(test::ErrorMessage([&] { o.Check(); }).find("Dehaze.linearize"), std::string::npos);
}

TEST(Dehaze, DehazeIntoReusesBuffersAndMatchesDehaze) {
  DehazeResult result;
  DehazeWorkspace workspace;
  // Different sizes in a row: the reused buffers must follow.
  for (auto [w, h] : {std::pair{80, 60}, std::pair{33, 71}, std::pair{80, 60}}) {
    const auto s = MakeSyntheticHaze(w, h, {0.8f, 0.85f, 0.9f});
    const DehazeResult fresh = Dehaze(s.hazy);
    DehazeInto(s.hazy, DehazeOptions(), &result, &workspace);
    EXPECT_EQ(result.J.width, w);
    EXPECT_EQ(result.t.height, h);
    EXPECT_EQ(result.A, fresh.A);
    EXPECT_EQ(result.J.data, fresh.J.data);
    EXPECT_EQ(result.t.data, fresh.t.data);
  }
}

TEST(Dehaze, OutputIsInRangeAndTransmissionAtLeastTMin) {
  const auto s = MakeSyntheticHaze(80, 60, {0.9f, 0.9f, 0.9f});
  const DehazeResult r = Dehaze(s.hazy);
  ASSERT_TRUE(AllFinite(r));
  for (float v : r.J.data) {
    ASSERT_GE(v, 0.f);
    ASSERT_LE(v, 1.f);
  }
  for (float v : r.t.data) ASSERT_GE(v, 0.1f);
}

// ---- bad input: each case is either an Error or the behaviour documented in
// dark_channel.h, and never NaN.

TEST(DehazeBadInput, EmptyOrMalformedImageIsAnError) {
  EXPECT_THROW(Dehaze(RgbImage()), Error);
  RgbImage broken(4, 4);
  broken.data.resize(5);
  EXPECT_THROW(Dehaze(broken), Error);
}

TEST(DehazeBadInput, NonFiniteValuesAreAnError) {
  RgbImage image(8, 8, 0.5f);
  image.data[10] = std::nanf("");
  EXPECT_THROW(Dehaze(image), Error);
  image.data[10] = INFINITY;
  EXPECT_THROW(Dehaze(image), Error);
}

TEST(DehazeBadInput, OnePixelImageIsProcessed) {
  RgbImage image(1, 1);
  image.data = {0.3f, 0.5f, 0.7f};
  const DehazeResult r = Dehaze(image);
  ASSERT_TRUE(AllFinite(r));
  ASSERT_EQ(r.J.width, 1);
  ASSERT_EQ(r.J.height, 1);
  // The only pixel is the airlight; J = A (decoded and encoded back), no enhancement gamma;
  // the method's gamma 0.5 on the encoded values gives sqrt(A).
  for (int c = 0; c < 3; ++c) {
    EXPECT_NEAR(r.A[c], image.data[c], 1e-6);
    EXPECT_NEAR(r.J.data[c], image.data[c], 1e-6);
  }
  DehazeOptions paper;
  paper.linearize = 1;
  paper.gamma = 0.5;
  const DehazeResult p = Dehaze(image, paper);
  for (int c = 0; c < 3; ++c) {
    EXPECT_FLOAT_EQ(p.A[c], image.data[c]);
    EXPECT_NEAR(p.J.data[c], std::sqrt(image.data[c]), 1e-6);
  }
}

TEST(DehazeBadInput, TinyImagesSmallerThanEveryWindowAreProcessed) {
  for (auto [w, h] : {std::pair{2, 1}, std::pair{1, 5}, std::pair{3, 3}}) {
    RgbImage image(w, h);
    for (size_t i = 0; i < image.data.size(); ++i) image.data[i] = 0.1f + 0.05f * float(i % 11);
    const DehazeResult r = Dehaze(image);
    EXPECT_TRUE(AllFinite(r)) << w << "x" << h;
  }
}

TEST(DehazeBadInput, AllBlackFrameGivesBlackOutput) {
  const RgbImage black(50, 40, 0.f);
  const DehazeResult r = Dehaze(black);
  ASSERT_TRUE(AllFinite(r));
  // The documented clamp, in radiance: reported in the frames' encoding.
  for (float a : r.A) EXPECT_FLOAT_EQ(a, std::pow(1.f / 1024.f, 1.f / 2.2f));
  for (float v : r.J.data) ASSERT_EQ(v, 0.f);
  for (float v : r.t.data) ASSERT_NEAR(v, 1.f, 1e-6);
}

TEST(DehazeBadInput, FrameWithAnEmptyColourChannelStaysFinite) {
  // Blue is 0 everywhere: A^b = 0 would divide by zero without the clamp.
  auto s = MakeSyntheticHaze(64, 48, {0.8f, 0.85f, 0.9f});
  for (size_t i = 0; i < s.hazy.num_pixels(); ++i) s.hazy.data[3 * i + 2] = 0.f;
  const DehazeResult r = Dehaze(s.hazy);
  EXPECT_TRUE(AllFinite(r));
}

TEST(DehazeBadInput, GreyScaleFileIsProcessedAsEqualChannels) {
  test::TempDir dir("dehaze_grey");
  cv::Mat grey(30, 40, CV_8UC1);
  for (int y = 0; y < 30; ++y) {
    for (int x = 0; x < 40; ++x) grey.at<uint8_t>(y, x) = uint8_t(100 + (x * 7 + y * 3) % 120);
  }
  const auto path = dir / "grey.png";
  ASSERT_TRUE(cv::imwrite(path.string(), grey));
  ImageFileInfo info;
  const RgbImage image = ReadImage(path, &info);
  EXPECT_EQ(info.channels, 1);
  const DehazeResult r = Dehaze(image);
  ASSERT_TRUE(AllFinite(r));
  EXPECT_EQ(r.A[0], r.A[1]);
  EXPECT_EQ(r.A[1], r.A[2]);
  for (size_t i = 0; i < r.J.num_pixels(); ++i) {
    ASSERT_EQ(r.J.data[3 * i], r.J.data[3 * i + 1]);
    ASSERT_EQ(r.J.data[3 * i + 1], r.J.data[3 * i + 2]);
  }
}

TEST(DehazeBadInput, UnreadableImageIsAnErrorNamingTheFile) {
  test::TempDir dir("dehaze_bad");
  const auto path = dir / "broken.png";
  {
    std::FILE* f = std::fopen(path.c_str(), "wb");
    std::fputs("not a png", f);
    std::fclose(f);
  }
  EXPECT_ERROR_CONTAINS(ReadImage(path), "broken.png");
}

}  // namespace
}  // namespace smokegs::dehaze
