#include "smokegs/harmonize/harmonize.h"

#include <array>
#include <cmath>
#include <fstream>
#include <map>
#include <random>

#include <gtest/gtest.h>

#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "test_util.h"

namespace smokegs::harmonize {
namespace {

RgbImage RandomImage(int w, int h, uint32_t seed, float lo = 0.f, float hi = 1.f) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(lo, hi);
  RgbImage image(w, h);
  for (float& v : image.data) v = u(rng);
  return image;
}

// A smooth, colour-cast image (smoke-like: low contrast, bluish-grey veil).
RgbImage CastImage(int w, int h, float veil, float r, float g, float b, uint32_t seed) {
  RgbImage image = RandomImage(w, h, seed);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      float* p = image.pixel(x, y);
      const float base = 0.5f + 0.4f * std::sin(0.3f * x) * std::cos(0.2f * y);
      const float col[3] = {r, g, b};
      for (int c = 0; c < 3; ++c)
        p[c] = (1 - veil) * std::clamp(base * col[c] + 0.1f * (p[c] - 0.5f), 0.f, 1.f) + veil * 0.7f;
    }
  }
  return image;
}

// ---------------------------------------------------------------------------
// Reinhard
// ---------------------------------------------------------------------------
TEST(Reinhard, OutputHasReferenceStatisticsBeforeClipping) {
  const RgbImage source = CastImage(53, 41, 0.5f, 0.8f, 0.9f, 1.0f, 1);
  const RgbImage reference = CastImage(53, 41, 0.1f, 1.0f, 0.7f, 0.5f, 2);
  const LabImage src_lab = RgbToLab(source);
  const ChannelStats ref = ComputeChannelStats(RgbToLab(reference));
  const LabImage out = ReinhardTransferLab(src_lab, ref);
  const ChannelStats got = ComputeChannelStats(out);
  for (int c = 0; c < 3; ++c) {
    EXPECT_NEAR(got.mean[c], ref.mean[c], 1e-4) << "channel " << c;
    EXPECT_NEAR(got.stddev[c], ref.stddev[c], 1e-4) << "channel " << c;
  }
  // The source's statistics really were different (the test can fail).
  const ChannelStats src = ComputeChannelStats(src_lab);
  EXPECT_GT(std::abs(src.mean[1] - ref.mean[1]) + std::abs(src.stddev[0] - ref.stddev[0]), 1.0);
}

TEST(Reinhard, StatsArePopulationStd) {
  LabImage lab(4, 1);
  lab.data = {1, 0, 0, 2, 0, 0, 3, 0, 0, 4, 0, 0};
  const ChannelStats s = ComputeChannelStats(lab);
  EXPECT_DOUBLE_EQ(s.mean[0], 2.5);
  EXPECT_NEAR(s.stddev[0], std::sqrt(1.25), 1e-12);  // population, not sample (1.29)
}

TEST(Reinhard, AbOnlyKeepsLuminance) {
  const RgbImage source = CastImage(31, 29, 0.4f, 0.8f, 0.9f, 1.0f, 3);
  const RgbImage reference = CastImage(31, 29, 0.0f, 1.0f, 0.6f, 0.4f, 4);
  const LabImage src_lab = RgbToLab(source);
  const ChannelStats ref = ComputeChannelStats(RgbToLab(reference));
  ReinhardOptions o;
  o.ab_only = true;
  const LabImage out = ReinhardTransferLab(src_lab, ref, o);
  for (size_t i = 0; i < out.num_pixels(); ++i) ASSERT_EQ(out.data[3 * i], src_lab.data[3 * i]);
  const ChannelStats got = ComputeChannelStats(out);
  EXPECT_NEAR(got.mean[1], ref.mean[1], 1e-4);
  EXPECT_NEAR(got.stddev[2], ref.stddev[2], 1e-4);
}

TEST(Reinhard, AlphaBlendsWithSource) {
  const RgbImage source = CastImage(17, 13, 0.4f, 0.8f, 0.9f, 1.0f, 5);
  const RgbImage reference = CastImage(17, 13, 0.0f, 1.0f, 0.6f, 0.4f, 6);
  const LabImage src_lab = RgbToLab(source);
  const ChannelStats ref = ComputeChannelStats(RgbToLab(reference));
  const LabImage full = ReinhardTransferLab(src_lab, ref);
  ReinhardOptions half;
  half.alpha = 0.25;
  const LabImage blend = ReinhardTransferLab(src_lab, ref, half);
  for (size_t i = 0; i < blend.data.size(); ++i) {
    ASSERT_NEAR(blend.data[i], 0.25 * full.data[i] + 0.75 * src_lab.data[i], 1e-3);
  }
  half.alpha = 0.0;
  const LabImage none = ReinhardTransferLab(src_lab, ref, half);
  for (size_t i = 0; i < none.data.size(); ++i) ASSERT_NEAR(none.data[i], src_lab.data[i], 1e-4);
}

TEST(Reinhard, FlatChannelIsShiftedNotScaled) {
  LabImage lab(3, 1);
  lab.data = {50, 5, 1, 50, 5, 2, 50, 5, 3};  // L and a flat
  ChannelStats ref;
  ref.mean = {60, -3, 10};
  ref.stddev = {7, 2, 4};
  const LabImage out = ReinhardTransferLab(lab, ref);
  for (int i = 0; i < 3; ++i) {
    EXPECT_FLOAT_EQ(out.data[3 * i], 60.f);
    EXPECT_FLOAT_EQ(out.data[3 * i + 1], -3.f);
    EXPECT_TRUE(std::isfinite(out.data[3 * i + 2]));
  }
}

TEST(Reinhard, RgbOutputIsClipped) {
  const RgbImage source = RandomImage(20, 20, 8);
  RgbImage reference = RandomImage(20, 20, 9);
  for (float& v : reference.data) v = v > 0.5f ? 1.f : 0.f;  // maximal contrast
  const RgbImage out = ReinhardTransfer(source, reference);
  for (float v : out.data) {
    ASSERT_GE(v, 0.f);
    ASSERT_LE(v, 1.f);
  }
}

// ---------------------------------------------------------------------------
// Blur
// ---------------------------------------------------------------------------
TEST(Blur, ImpulseResponseIsGaussian) {
  RgbImage image(15, 15, 0.f);
  image.pixel(7, 7)[1] = 1.f;
  const double sigma = 0.35;
  const RgbImage out = GaussianBlur(image, sigma);
  // radius ceil(4 * 0.35) = 2; 1-D weights exp(-x^2 / 2 sigma^2), normalised.
  double w[5], sum = 0;
  for (int i = -2; i <= 2; ++i) sum += (w[i + 2] = std::exp(-i * i / (2 * sigma * sigma)));
  double total = 0;
  for (int dy = -2; dy <= 2; ++dy) {
    for (int dx = -2; dx <= 2; ++dx) {
      EXPECT_NEAR(out.pixel(7 + dx, 7 + dy)[1], w[dx + 2] * w[dy + 2] / (sum * sum), 1e-6);
    }
  }
  for (float v : out.data) total += v;
  EXPECT_NEAR(total, 1.0, 1e-5);
  EXPECT_EQ(out.pixel(7, 7)[0], 0.f);
  EXPECT_EQ(out.pixel(10, 7)[1], 0.f);
  // sigma 0 is off.
  const RgbImage same = GaussianBlur(image, 0.0);
  EXPECT_EQ(same.data, image.data);
}

TEST(Blur, ConstantImageAndBordersUnchanged) {
  RgbImage image(9, 6, 0.3f);
  const RgbImage out = GaussianBlur(image, 0.35);
  for (float v : out.data) ASSERT_NEAR(v, 0.3f, 1e-6);
}

// ---------------------------------------------------------------------------
// JPEG output: baseline, 4:2:0, quality 95 — read back from the markers.
// ---------------------------------------------------------------------------
struct JpegMarkers {
  bool sof0 = false, sof2 = false;
  std::vector<std::array<int, 3>> components;  // id, h, v
  std::map<int, std::array<int, 64>> tables;   // table id -> zig-zag order values
};

JpegMarkers ParseJpeg(const std::string& bytes) {
  JpegMarkers m;
  auto u8 = [&](size_t i) { return static_cast<int>(static_cast<unsigned char>(bytes.at(i))); };
  EXPECT_EQ(u8(0), 0xFF);
  EXPECT_EQ(u8(1), 0xD8);
  size_t i = 2;
  while (i + 4 <= bytes.size()) {
    EXPECT_EQ(u8(i), 0xFF);
    const int marker = u8(i + 1);
    const size_t len = size_t(u8(i + 2)) << 8 | size_t(u8(i + 3));
    const size_t body = i + 4;
    if (marker == 0xDB) {
      size_t p = body;
      while (p < i + 2 + len) {
        const int pq = u8(p) >> 4, tq = u8(p) & 15;
        EXPECT_EQ(pq, 0) << "8-bit tables expected";
        std::array<int, 64> t;
        for (int k = 0; k < 64; ++k) t[k] = u8(p + 1 + k);
        m.tables[tq] = t;
        p += 65;
      }
    } else if (marker == 0xC0 || marker == 0xC2) {
      (marker == 0xC0 ? m.sof0 : m.sof2) = true;
      const int n = u8(body + 5);
      for (int c = 0; c < n; ++c) {
        const size_t q = body + 6 + 3 * c;
        m.components.push_back({u8(q), u8(q + 1) >> 4, u8(q + 1) & 15});
      }
    } else if (marker == 0xDA) {
      break;  // entropy-coded data follows
    }
    i += 2 + len;
  }
  return m;
}

// IJG (Annex K) tables in natural order, and the zig-zag order DQT stores them in.
constexpr int kLuma[64] = {16, 11, 10, 16, 24,  40,  51,  61,  12, 12, 14, 19, 26,  58,  60,  55,
                           14, 13, 16, 24, 40,  57,  69,  56,  14, 17, 22, 29, 51,  87,  80,  62,
                           18, 22, 37, 56, 68,  109, 103, 77,  24, 35, 55, 64, 81,  104, 113, 92,
                           49, 64, 78, 87, 103, 121, 120, 101, 72, 92, 95, 98, 112, 100, 103, 99};
constexpr int kChroma[64] = {17, 18, 24, 47, 99, 99, 99, 99, 18, 21, 26, 66, 99, 99, 99, 99, 24, 26, 56, 99, 99, 99,
                             99, 99, 47, 66, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99,
                             99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99, 99};
constexpr int kZigZag[64] = {0,  1,  8,  16, 9,  2,  3,  10, 17, 24, 32, 25, 18, 11, 4,  5,  12, 19, 26, 33, 40, 48,
                             41, 34, 27, 20, 13, 6,  7,  14, 21, 28, 35, 42, 49, 56, 57, 50, 43, 36, 29, 22, 15, 23,
                             30, 37, 44, 51, 58, 59, 52, 45, 38, 31, 39, 46, 53, 60, 61, 54, 47, 55, 62, 63};

int IjgScaled(int base, int quality) {
  const int scale = quality < 50 ? 5000 / quality : 200 - 2 * quality;
  return std::clamp((base * scale + 50) / 100, 1, 255);
}

void WriteTinyFolder(const std::filesystem::path& dir, const std::vector<std::string>& names, uint32_t seed,
                     float veil) {
  EnsureDirectory(dir);
  for (size_t i = 0; i < names.size(); ++i) {
    WriteImage(dir / names[i], CastImage(24, 16, veil, 0.9f, 0.8f + 0.05f * i, 0.7f, seed + uint32_t(i)));
  }
}

TEST(HarmonizeFolders, JpegIsBaseline420Quality95) {
  test::TempDir tmp("harm_jpeg");
  WriteTinyFolder(tmp / "src", {"test_0031.JPG.png", "test_0032.JPG.png"}, 10, 0.5f);
  WriteTinyFolder(tmp / "d1", {"0031.png", "0032.png"}, 20, 0.1f);
  HarmonizeOptions o;
  const HarmonizeSummary s = HarmonizeFolders(tmp / "src", {tmp / "d1"}, tmp / "out", o);
  ASSERT_EQ(s.views.size(), 2u);
  EXPECT_EQ(s.views[0].name, "test_0031.jpg");
  ASSERT_EQ(s.views[0].donor_paths.size(), 1u);
  EXPECT_EQ(s.views[0].donor_paths[0].filename(), "0031.png");
  const std::string bytes = ReadFileToString(tmp / "out" / "test_0031.jpg");
  const JpegMarkers m = ParseJpeg(bytes);
  EXPECT_TRUE(m.sof0);
  EXPECT_FALSE(m.sof2);
  ASSERT_EQ(m.components.size(), 3u);
  EXPECT_EQ(m.components[0][1], 2);  // Y 2x2
  EXPECT_EQ(m.components[0][2], 2);
  for (int c = 1; c < 3; ++c) {
    EXPECT_EQ(m.components[c][1], 1);
    EXPECT_EQ(m.components[c][2], 1);
  }
  ASSERT_TRUE(m.tables.count(0) && m.tables.count(1));
  for (int k = 0; k < 64; ++k) {
    EXPECT_EQ(m.tables.at(0)[k], IjgScaled(kLuma[kZigZag[k]], 95)) << k;
    EXPECT_EQ(m.tables.at(1)[k], IjgScaled(kChroma[kZigZag[k]], 95)) << k;
    // And not, say, quality 90's tables.
  }
  EXPECT_NE(m.tables.at(0)[0], IjgScaled(kLuma[0], 90));
  // The decoded JPEG is close to the in-memory result.
  const RgbImage expected =
      HarmonizeView(ReadImage(tmp / "src" / "test_0031.JPG.png"), {ReadImage(tmp / "d1" / "0031.png")}, o);
  const RgbImage decoded = ReadImage(tmp / "out" / "test_0031.jpg");
  double mse = 0;
  for (size_t i = 0; i < decoded.data.size(); ++i) mse += std::pow(decoded.data[i] - expected.data[i], 2);
  EXPECT_LT(mse / decoded.data.size(), 1e-3);
}

TEST(HarmonizeFolders, PngIsLosslessAndDonorsMatter) {
  test::TempDir tmp("harm_png");
  WriteTinyFolder(tmp / "src", {"0001.png"}, 30, 0.5f);
  WriteTinyFolder(tmp / "d1", {"1.png"}, 40, 0.0f);
  WriteTinyFolder(tmp / "d2", {"test_0001.png"}, 50, 0.2f);
  HarmonizeOptions o;
  o.format = OutputFormat::kPng;
  HarmonizeFolders(tmp / "src", {tmp / "d1", tmp / "d2"}, tmp / "out", o);
  const RgbImage src = ReadImage(tmp / "src" / "0001.png");
  const RgbImage expected =
      HarmonizeView(src, {ReadImage(tmp / "d1" / "1.png"), ReadImage(tmp / "d2" / "test_0001.png")}, o);
  const RgbImage got = ReadImage(tmp / "out" / "0001.png");
  for (size_t i = 0; i < got.data.size(); ++i) ASSERT_NEAR(got.data[i], QuantizeTo8Bit(expected.data[i]) / 255.f, 1e-6);
  // Without donors (source only) the reference is the source: Reinhard is ~identity.
  HarmonizeOptions no_blur = o;
  no_blur.blur_sigma = 0;
  const RgbImage self = HarmonizeView(src, {}, no_blur);
  for (size_t i = 0; i < self.data.size(); ++i) ASSERT_NEAR(self.data[i], src.data[i], 1e-4);
  // With donors the result differs from the source.
  double diff = 0;
  for (size_t i = 0; i < got.data.size(); ++i) diff += std::abs(got.data[i] - src.data[i]);
  EXPECT_GT(diff / got.data.size(), 0.01);
}

TEST(HarmonizeFolders, Errors) {
  test::TempDir tmp("harm_err");
  WriteTinyFolder(tmp / "src", {"0001.png", "0002.png"}, 30, 0.5f);
  WriteTinyFolder(tmp / "d1", {"0001.png"}, 40, 0.0f);
  HarmonizeOptions o;
  EXPECT_THROW(HarmonizeFolders(tmp / "src", {tmp / "d1"}, tmp / "out", o), Error);
  EXPECT_FALSE(std::filesystem::exists(tmp / "out" / "0001.jpg"));  // nothing half-written
  const HarmonizeSummary s = HarmonizeFolders(tmp / "src", {tmp / "d1"}, tmp / "out", o, /*allow_missing=*/true);
  EXPECT_EQ(s.notes.size(), 1u);
  EXPECT_THROW(HarmonizeFolders(tmp / "src", {tmp / "d1"}, tmp / "src", o), Error);
  EXPECT_THROW(HarmonizeFolders(tmp / "src", {tmp / "d1"}, tmp / "d1" / "x", o), Error);
  EXPECT_EQ(test::ErrorMessage([] { ParseEnum(OutputFormats(), "tif", "--Harmonize.format"); }),
            "--Harmonize.format must be jpg or png, not 'tif'");
  // Size mismatch names the file.
  WritePng(tmp / "d1" / "0002.png", RgbImage(5, 5, 0.5f));
  HarmonizeOptions ok;
  EXPECT_ERROR_CONTAINS(HarmonizeFolders(tmp / "src", {tmp / "d1"}, tmp / "out2", ok), "0002.png");
}

// ---------------------------------------------------------------------------
// The veil test (min_donor_contrast)
// ---------------------------------------------------------------------------

// I = t J + (1 - t) A per pixel: the single-scattering veil of transmission t.
RgbImage Veiled(const RgbImage& clean, float t, std::array<float, 3> airlight) {
  RgbImage out = clean;
  for (size_t i = 0; i < out.data.size(); ++i) out.data[i] = t * clean.data[i] + (1 - t) * airlight[i % 3];
  return out;
}

TEST(VeilTest, ContrastRatioTracksTheTransmission) {
  const RgbImage clean = CastImage(48, 36, 0.f, 0.9f, 0.7f, 0.5f, 61);
  EXPECT_NEAR(DonorContrastRatio(clean, clean), 1.0, 1e-9);
  double previous = 1.0;
  for (float t : {0.8f, 0.6f, 0.4f}) {
    const double r = DonorContrastRatio(clean, Veiled(clean, t, {0.9f, 0.8f, 0.7f}));
    // L* is not linear in sRGB, so the ratio follows t only roughly; it must fall with t.
    EXPECT_LT(r, previous) << t;
    EXPECT_NEAR(r, t, 0.15) << t;
    previous = r;
  }
  EXPECT_THROW(DonorContrastRatio(clean, RgbImage(10, 10, 0.5f)), Error);
}

TEST(VeilTest, VeiledDonorsLeaveTheReference) {
  const RgbImage source = CastImage(48, 36, 0.f, 0.9f, 0.7f, 0.5f, 62);
  const RgbImage clean_donor = CastImage(48, 36, 0.f, 0.8f, 0.7f, 0.6f, 63);
  const RgbImage veiled_donor = Veiled(CastImage(48, 36, 0.f, 0.8f, 0.7f, 0.6f, 64), 0.5f, {0.9f, 0.8f, 0.7f});
  HarmonizeOptions paper;
  paper.blur_sigma = 0;
  paper.darkest_lightness = false;  // the veil test on its own, over the paper's transfer
  HarmonizeOptions tested = paper;
  tested.min_donor_contrast = 0.8;
  std::vector<bool> kept;
  const RgbImage got = HarmonizeView(source, {clean_donor, veiled_donor}, tested, &kept);
  EXPECT_EQ(kept, (std::vector<bool>{true, false}));
  const RgbImage without_veiled = HarmonizeView(source, {clean_donor}, paper);
  for (size_t i = 0; i < got.data.size(); ++i) ASSERT_FLOAT_EQ(got.data[i], without_veiled.data[i]) << i;
  // The paper's recipe (0) keeps it, and that changes the result.
  const RgbImage with_veiled = HarmonizeView(source, {clean_donor, veiled_donor}, paper, &kept);
  EXPECT_EQ(kept, (std::vector<bool>{true, true}));
  double diff = 0;
  for (size_t i = 0; i < got.data.size(); ++i) diff += std::abs(with_veiled.data[i] - got.data[i]);
  EXPECT_GT(diff / got.data.size(), 0.005);
  // Every donor veiled and the source not averaged in: the source alone (identity).
  tested.include_source = false;
  const RgbImage alone = HarmonizeView(source, {veiled_donor}, tested, &kept);
  EXPECT_EQ(kept, (std::vector<bool>{false}));
  for (size_t i = 0; i < alone.data.size(); ++i) ASSERT_NEAR(alone.data[i], source.data[i], 1e-4) << i;
}

TEST(VeilTest, OptionIsCheckedAndLeftOutDonorsAreNoted) {
  HarmonizeOptions o;
  o.min_donor_contrast = 1.5;
  EXPECT_ERROR_CONTAINS(o.Check(), "--Harmonize.min_donor_contrast");
  o.min_donor_contrast = -0.1;
  EXPECT_ERROR_CONTAINS(o.Check(), "--Harmonize.min_donor_contrast");
  test::TempDir tmp("harm_veil");
  std::filesystem::create_directories(tmp / "src");
  std::filesystem::create_directories(tmp / "veiled");
  const RgbImage source = CastImage(32, 24, 0.f, 0.9f, 0.7f, 0.5f, 65);
  WritePng(tmp / "src" / "0001.png", source);
  WritePng(tmp / "veiled" / "0001.png", Veiled(source, 0.4f, {0.9f, 0.8f, 0.7f}));
  o.min_donor_contrast = 0.8;
  const HarmonizeSummary s = HarmonizeFolders(tmp / "src", {tmp / "veiled"}, tmp / "out", o);
  ASSERT_EQ(s.notes.size(), 1u);
  EXPECT_NE(s.notes[0].find((tmp / "veiled").string()), std::string::npos) << s.notes[0];
  EXPECT_NE(s.notes[0].find("still veiled"), std::string::npos) << s.notes[0];
}

// ---------------------------------------------------------------------------
// Lightness from the darkest render (darkest_lightness)
// ---------------------------------------------------------------------------

TEST(DarkestLightness, TakesLFromTheDarkestRenderAndABFromTheReference) {
  // Smoke-like renders: the source lifted by a veil, one donor darker (closer to clean).
  const RgbImage source = CastImage(48, 36, 0.35f, 0.9f, 0.7f, 0.5f, 71);
  const RgbImage dark_donor = CastImage(48, 36, 0.05f, 0.8f, 0.7f, 0.6f, 72);
  const RgbImage bright_donor = CastImage(48, 36, 0.5f, 0.8f, 0.75f, 0.7f, 73);
  HarmonizeOptions o;
  o.blur_sigma = 0;
  o.format = OutputFormat::kPng;
  o.darkest_lightness = true;
  const RgbImage got = HarmonizeView(source, {dark_donor, bright_donor}, o);
  const ChannelStats out = ComputeChannelStats(RgbToLab(got));
  const ChannelStats dark = ComputeChannelStats(RgbToLab(dark_donor));
  const ChannelStats ref = ComputeChannelStats(RgbToLab(GeometricMean({&source, &dark_donor, &bright_donor})));
  ASSERT_LT(dark.mean[0], ComputeChannelStats(RgbToLab(source)).mean[0]);
  EXPECT_NEAR(out.mean[0], dark.mean[0], 0.3);  // L* from the darkest render
  EXPECT_NEAR(out.stddev[0], dark.stddev[0], 0.3);
  for (int c = 1; c < 3; ++c) {  // a*, b* from the geometric mean
    EXPECT_NEAR(out.mean[c], ref.mean[c], 0.3) << c;
    EXPECT_NEAR(out.stddev[c], ref.stddev[c], 0.3) << c;
  }
  // Off (the paper's recipe), L* follows the geometric mean, which the veil lifts.
  o.darkest_lightness = false;
  const ChannelStats paper = ComputeChannelStats(RgbToLab(HarmonizeView(source, {dark_donor, bright_donor}, o)));
  EXPECT_NEAR(paper.mean[0], ref.mean[0], 0.3);
  EXPECT_GT(paper.mean[0], out.mean[0] + 3.0);
  // The default is the paper's recipe: the plain transfer to the geometric mean.
  EXPECT_FALSE(HarmonizeOptions{}.darkest_lightness);
  HarmonizeOptions paper_recipe;
  paper_recipe.blur_sigma = 0;
  const RgbImage by_recipe = HarmonizeView(source, {dark_donor, bright_donor}, paper_recipe);
  const RgbImage by_hand = ReinhardTransfer(source, GeometricMean({&source, &dark_donor, &bright_donor}));
  for (size_t i = 0; i < by_recipe.data.size(); ++i) ASSERT_FLOAT_EQ(by_recipe.data[i], by_hand.data[i]) << i;
  // A lone render is its own darkest: the identity transfer.
  o.darkest_lightness = true;
  const RgbImage alone = HarmonizeView(source, {}, o);
  for (size_t i = 0; i < alone.data.size(); ++i) ASSERT_NEAR(alone.data[i], source.data[i], 1e-4) << i;
}

// ---------------------------------------------------------------------------
// CLI
// ---------------------------------------------------------------------------
TEST(HarmonizeCli, RunsOnTinyFolders) {
  if (!std::filesystem::exists(test::SmokegsBinary())) GTEST_SKIP() << "smokegs binary not built";
  test::TempDir tmp("harm_cli");
  WriteTinyFolder(tmp / "src", {"test_0031.JPG.png", "test_0040.JPG.png"}, 10, 0.5f);
  WriteTinyFolder(tmp / "d1", {"0031.JPG", "0040.JPG"}, 20, 0.1f);
  WriteTinyFolder(tmp / "d2", {"0031.png", "0040.png"}, 25, 0.2f);
  std::string out;
  const std::string cmd = test::SmokegsBinary() + " harmonize --source_path " + (tmp / "src").string() +
                          " --reference_paths " + (tmp / "d1").string() + "," + (tmp / "d2").string() +
                          " --output_path " + (tmp / "out").string();
  ASSERT_EQ(test::RunCommand(cmd, &out), 0) << out;
  EXPECT_NE(out.find("harmonized 2 view(s) against 3 render(s)"), std::string::npos) << out;
  EXPECT_TRUE(std::filesystem::exists(tmp / "out" / "test_0031.jpg"));
  EXPECT_TRUE(std::filesystem::exists(tmp / "out" / "test_0040.jpg"));
  ASSERT_EQ(test::RunCommand(cmd + " --Harmonize.format png --Harmonize.blur_sigma 0", &out), 0) << out;
  EXPECT_TRUE(std::filesystem::exists(tmp / "out" / "test_0031.png"));
  // Bad option value: one-line error, non-zero exit.
  EXPECT_NE(test::RunCommand(cmd + " --Harmonize.format gif", &out), 0);
  EXPECT_NE(out.find("--Harmonize.format"), std::string::npos) << out;
  EXPECT_NE(
      test::RunCommand(test::SmokegsBinary() + " harmonize --source_path " + (tmp / "src").string() +
                           " --reference_paths " + (tmp / "nope").string() + " --output_path " + (tmp / "o2").string(),
                       &out),
      0);
  EXPECT_NE(out.find("nope"), std::string::npos) << out;
  ASSERT_EQ(test::RunCommand(test::SmokegsBinary() + " harmonize -h", &out), 0);
  EXPECT_NE(out.find("Harmonize.blur_sigma"), std::string::npos);
}

}  // namespace
}  // namespace smokegs::harmonize
