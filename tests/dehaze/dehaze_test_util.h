// Helpers shared by the dehaze tests: PSNR and a synthetic hazy scene with known A and t.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <random>
#include <vector>

#include "smokegs/dehaze/dark_channel.h"
#include "smokegs/io/image.h"

namespace smokegs::test {

// PSNR (peak 1) over the pixels where mask != 0 (all pixels when mask is null), all
// three channels.
inline double Psnr(const RgbImage& a, const RgbImage& b, const std::vector<uint8_t>* mask = nullptr) {
  double sum = 0.0;
  size_t n = 0;
  for (size_t i = 0; i < a.num_pixels(); ++i) {
    if (mask && !(*mask)[i]) continue;
    for (int c = 0; c < 3; ++c) {
      const double d = double(a.data[3 * i + c]) - double(b.data[3 * i + c]);
      sum += d * d;
    }
    n += 3;
  }
  if (n == 0) return std::numeric_limits<double>::quiet_NaN();
  const double mse = sum / double(n);
  return mse <= 0.0 ? std::numeric_limits<double>::infinity() : 10.0 * std::log10(1.0 / mse);
}

// The image after 8-bit quantisation (what a PNG holds), to compare like with like.
inline RgbImage Quantized(const RgbImage& image) {
  RgbImage q = image;
  for (float& v : q.data) v = QuantizeTo8Bit(v) / 255.f;
  return q;
}

// A clean scene that obeys the dark channel prior (every pixel has one colour channel at
// zero: saturated hues over 6x6 blocks of random hue and brightness), hazed with airlight
// A and a known transmission t(x, y) (= exp(-beta depth)).
struct SyntheticHaze {
  RgbImage clean;
  RgbImage hazy;
  FloatImage t;
  dehaze::Airlight A{};
};

// Depth layouts (v = y / height, u = x / width). All have a far background band at the
// top (t = 0.005, where the airlight shows):
//  kFloor: the band blends smoothly (cosine, over a sixth of the height) into a floor
//          whose t rises linearly from 0.4 to 0.8 towards the camera (bottom).
//  kWave:  the band blends into a wall at t = 0.6 modulated by a gentle +-0.1 wave.
//  kBoxes: piecewise constant with sharp depth edges: wall t = 0.45 and two boxes in
//          front of it (t = 0.8, 0.6) -- the case where the DCP patch halo and the guided
//          filter's texture copying at depth edges cost accuracy.
enum class HazeLayout { kFloor, kWave, kBoxes };

inline float SyntheticTransmission(HazeLayout layout, int x, int y, int width, int height) {
  const float u = float(x) / float(width), v = float(y) / float(height);
  if (v < 1.f / 6.f) return 0.005f;
  const float blend_u = std::min(1.f, (v - 1.f / 6.f) * 6.f);
  const float blend = 0.5f - 0.5f * std::cos(float(M_PI) * blend_u);
  switch (layout) {
    case HazeLayout::kFloor: {
      if (v < 1.f / 3.f) return 0.005f + (0.4f - 0.005f) * blend;
      return 0.4f + 0.6f * (v - 1.f / 3.f);
    }
    case HazeLayout::kWave: {
      if (v < 1.f / 3.f) return 0.005f + (0.6f - 0.005f) * blend;
      return 0.6f + 0.1f * std::sin(2.f * float(M_PI) * u) * std::sin(float(M_PI) * (v - 1.f / 3.f) * 1.5f);
    }
    case HazeLayout::kBoxes:
    default: {
      if (u >= 0.10f && u < 0.40f && v >= 0.45f && v < 0.85f) return 0.8f;
      if (u >= 0.55f && u < 0.90f && v >= 0.35f && v < 0.75f) return 0.6f;
      return 0.45f;
    }
  }
}

template <typename TransmissionFn>
inline SyntheticHaze MakeSyntheticHazeWith(int width, int height, const dehaze::Airlight& A,
                                           TransmissionFn&& transmission, unsigned seed = 7) {
  SyntheticHaze s;
  s.A = A;
  s.clean = RgbImage(width, height);
  s.hazy = RgbImage(width, height);
  s.t = FloatImage(width, height);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> uniform(0.f, 1.f);
  constexpr int kBlock = 6;
  const int bw = (width + kBlock - 1) / kBlock, bh = (height + kBlock - 1) / kBlock;
  std::vector<float> hue(size_t(bw) * bh), value(size_t(bw) * bh);
  for (size_t i = 0; i < hue.size(); ++i) {
    hue[i] = uniform(rng);
    value[i] = 0.25f + 0.7f * uniform(rng);
  }
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      const float ty = transmission(x, y);
      const size_t b = size_t(y / kBlock) * bw + x / kBlock;
      // Saturated colour of hue h: one channel 0, one 1, the third in between.
      const float h6 = hue[b] * 6.f;
      const int sector = std::min(5, int(h6));
      const float f = h6 - float(sector);
      float rgb[3];
      switch (sector) {
        case 0:
          rgb[0] = 1;
          rgb[1] = f;
          rgb[2] = 0;
          break;
        case 1:
          rgb[0] = 1 - f;
          rgb[1] = 1;
          rgb[2] = 0;
          break;
        case 2:
          rgb[0] = 0;
          rgb[1] = 1;
          rgb[2] = f;
          break;
        case 3:
          rgb[0] = 0;
          rgb[1] = 1 - f;
          rgb[2] = 1;
          break;
        case 4:
          rgb[0] = f;
          rgb[1] = 0;
          rgb[2] = 1;
          break;
        default:
          rgb[0] = 1;
          rgb[1] = 0;
          rgb[2] = 1 - f;
          break;
      }
      float* J = s.clean.pixel(x, y);
      float* I = s.hazy.pixel(x, y);
      for (int c = 0; c < 3; ++c) {
        J[c] = value[b] * rgb[c];
        I[c] = J[c] * ty + A[c] * (1.f - ty);
      }
      s.t.at(x, y) = ty;
    }
  }
  return s;
}

inline SyntheticHaze MakeSyntheticHaze(int width, int height, const dehaze::Airlight& A,
                                       HazeLayout layout = HazeLayout::kFloor, unsigned seed = 7) {
  return MakeSyntheticHazeWith(
      width, height, A, [&](int x, int y) { return SyntheticTransmission(layout, x, y, width, height); }, seed);
}

}  // namespace smokegs::test
