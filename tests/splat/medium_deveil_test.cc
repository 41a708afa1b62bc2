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

}  // namespace
}  // namespace smokegs::splat
