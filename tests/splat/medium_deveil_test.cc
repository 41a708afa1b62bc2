// De-veiling a frame with a fitted medium: the medium's own image formation inverted
// exactly (encoded and in radiance), the transmission floor, and the errors.
#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "smokegs/io/error.h"
#include "smokegs/splat/medium_deveil.h"

namespace smokegs::splat {
namespace {

constexpr int kWidth = 7, kHeight = 5;
const float kAirlight[3] = {0.82f, 0.74f, 0.61f};

// A scene J seen through transmission t with airlight A, in the encoding with exponent g:
// (J^g t + A (1 - t))^(1/g).
float Smoky(float j, float t, float a, float g) { return std::pow(std::pow(j, g) * t + a * (1 - t), 1 / g); }

struct Case {
  RgbImage truth, frame;
  MediumRender render;
};

// The frame sees the true scene; the model's clean render is a different image (the
// Gaussians need not be right for the frame's pixels to be recovered).
Case MakeCase(float g, float t_lo, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> value(0.05f, 0.95f), trans(t_lo, 1.f);
  Case c{RgbImage(kWidth, kHeight), RgbImage(kWidth, kHeight), {}};
  c.render.clean = RgbImage(kWidth, kHeight);
  c.render.smoky = RgbImage(kWidth, kHeight);
  c.render.transmission = FloatImage(kWidth, kHeight);
  for (size_t p = 0; p < c.truth.num_pixels(); ++p) {
    const float t = trans(rng);
    c.render.transmission.data[p] = t;
    for (int k = 0; k < 3; ++k) {
      const size_t i = p * 3 + k;
      c.truth.data[i] = value(rng);
      c.render.clean.data[i] = value(rng);
      c.frame.data[i] = Smoky(c.truth.data[i], t, kAirlight[k], g);
      c.render.smoky.data[i] = Smoky(c.render.clean.data[i], t, kAirlight[k], g);
    }
  }
  return c;
}

TEST(DeveilFrame, InvertsTheMediumsImageFormation) {
  for (float g : {1.f, 2.2f}) {
    const Case c = MakeCase(g, 0.15f, 3);
    const RgbImage J = DeveilFrame(c.frame, c.render, g, DeveilOptions{});
    ASSERT_EQ(J.width, kWidth);
    ASSERT_EQ(J.height, kHeight);
    double worst = 0;
    for (size_t i = 0; i < J.data.size(); ++i) worst = std::max(worst, double(std::abs(J.data[i] - c.truth.data[i])));
    EXPECT_LT(worst, g == 1.f ? 2e-5 : 2e-4) << "linearize " << g;
    // Not the clean render: the frame's own pixels are recovered.
    double off = 0;
    for (size_t i = 0; i < J.data.size(); ++i) off += std::abs(J.data[i] - c.render.clean.data[i]);
    EXPECT_GT(off / J.data.size(), 0.1);
  }
}

TEST(DeveilFrame, TheFloorBoundsTheGainAndTheResultIsClamped) {
  Case c = MakeCase(1.f, 0.15f, 5);
  for (float& t : c.render.transmission.data) t = 0.02f;  // below the floor everywhere
  DeveilOptions o;
  o.transmission_floor = 0.25f;
  const RgbImage J = DeveilFrame(c.frame, c.render, 1.f, o);
  for (size_t i = 0; i < J.data.size(); ++i) {
    const float veil = c.render.smoky.data[i] - c.render.clean.data[i] * 0.02f;
    const float expected = std::clamp((c.frame.data[i] - veil) / 0.25f, 0.f, 1.f);
    ASSERT_NEAR(J.data[i], expected, 1e-6f) << i;
    ASSERT_GE(J.data[i], 0.f);
    ASSERT_LE(J.data[i], 1.f);
  }
}

TEST(DeveilFrame, BadInputIsRefused) {
  const Case c = MakeCase(1.f, 0.2f, 7);
  RgbImage small(kWidth - 1, kHeight);
  EXPECT_THROW(DeveilFrame(small, c.render, 1.f, DeveilOptions{}), Error);
  for (float floor : {0.f, -0.1f, 1.5f, std::nanf("")}) {
    DeveilOptions o;
    o.transmission_floor = floor;
    EXPECT_THROW(o.Check(), Error) << floor;
  }
  EXPECT_THROW(DeveilFrames("/nonexistent/model", {}, "/tmp/unused", DeveilOptions{}), Error);
}

// Below sigma the frame, above it the detail frame: the blend of a smooth frame and a
// frame of fine texture keeps the one's gradient and the other's texture.
TEST(TransferDetail, KeepsTheFramesLowFrequenciesAndTheDetailFramesHighOnes) {
  const int w = 64, h = 48;
  RgbImage smooth(w, h), textured(w, h);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const float ramp = 0.2f + 0.5f * float(x) / float(w - 1);
      const float checker = ((x + y) % 2 == 0) ? 0.1f : -0.1f;  // the finest texture there is
      for (int c = 0; c < 3; ++c) {
        smooth.pixel(x, y)[c] = ramp;
        textured.pixel(x, y)[c] = 0.5f + checker;  // another mean, the texture on top
      }
    }
  }
  const RgbImage out = TransferDetail(smooth, textured, 3.f);
  double texture = 0, offset = 0;
  int n = 0;
  for (int y = 10; y < h - 10; ++y) {
    for (int x = 10; x < w - 10; ++x, ++n) {
      const float ramp = smooth.pixel(x, y)[0];
      const float checker = textured.pixel(x, y)[0] - 0.5f;
      texture += (out.pixel(x, y)[0] - ramp) * checker / (0.01 * 1.0);  // 1 where the checker is fully kept
      offset += std::abs(out.pixel(x, y)[0] - ramp - checker);
    }
  }
  EXPECT_NEAR(texture / n, 1.0, 0.02);
  EXPECT_LT(offset / n, 0.01);
  // A constant difference passes unchanged: the frame itself comes back.
  RgbImage shifted = smooth;
  for (float& v : shifted.data) v += 0.1f;
  const RgbImage same = TransferDetail(smooth, shifted, 3.f);
  for (size_t i = 0; i < same.data.size(); ++i) ASSERT_NEAR(same.data[i], smooth.data[i], 1e-5f) << i;
  EXPECT_THROW(TransferDetail(smooth, RgbImage(w, h - 1), 3.f), Error);
  DeveilOptions o;
  o.detail_sigma = -1.f;
  EXPECT_THROW(o.Check(), Error);
  o.detail_sigma = 0.f;
  o.detail_path = "/some/frames";
  EXPECT_THROW(o.Check(), Error);  // a detail folder without a scale is a mistake, not a no-op
  o.detail_sigma = 2.f;
  EXPECT_NO_THROW(o.Check());
}

}  // namespace
}  // namespace smokegs::splat
