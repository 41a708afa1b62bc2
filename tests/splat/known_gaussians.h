// The trainer tests' ground truth: 20 known Gaussians (SH degree 0) in front of cameras
// looking down +z, drawn from `rng` (the donor tests go on drawing a backdrop from it).
#pragma once

#include <cmath>
#include <random>

#include "smokegs/splat/train_model.h"

namespace smokegs::splat {

inline GaussianModel KnownGaussians(std::mt19937_64& rng) {
  std::uniform_real_distribution<float> u(-1.f, 1.f);
  GaussianModel m;
  m.max_sh_degree = m.active_sh_degree = 0;
  m.Resize(20);
  for (size_t i = 0; i < 20; ++i) {
    m.means[i * 3 + 0] = 0.9f * u(rng);
    m.means[i * 3 + 1] = 0.7f * u(rng);
    m.means[i * 3 + 2] = 0.3f * u(rng);
    for (int c = 0; c < 3; ++c) m.log_scales[i * 3 + c] = std::log(0.12f + 0.08f * u(rng));
    m.quats[i * 4 + 0] = 1.f;
    m.quats[i * 4 + 1] = 0.3f * u(rng);
    m.quats[i * 4 + 2] = 0.3f * u(rng);
    m.quats[i * 4 + 3] = 0.3f * u(rng);
    m.opacity_logits[i] = 2.f;
    for (int c = 0; c < 3; ++c) m.sh[i * 3 + c] = 1.5f * u(rng);
  }
  return m;
}

// KnownGaussians (seed 11) in front of an opaque backdrop one unit behind them at z = 1,
// so that every pixel has a depth (smoke in front of an empty background has no depth to
// attenuate with): the smoke-aware trainers' tiny scene.
inline GaussianModel KnownGaussiansWithBackdrop() {
  std::mt19937_64 rng(11);
  GaussianModel m = KnownGaussians(rng);
  std::uniform_real_distribution<float> u(-1.f, 1.f);
  for (int gy = 0; gy < 11; ++gy) {
    for (int gx = 0; gx < 14; ++gx) {
      const size_t i = m.size();
      m.Resize(i + 1);
      m.means[i * 3 + 0] = -2.6f + 0.4f * gx;
      m.means[i * 3 + 1] = -2.0f + 0.4f * gy;
      m.means[i * 3 + 2] = 1.0f;
      m.log_scales[i * 3 + 0] = m.log_scales[i * 3 + 1] = std::log(0.3f);
      m.log_scales[i * 3 + 2] = std::log(0.02f);
      m.quats[i * 4 + 0] = 1.f;
      m.quats[i * 4 + 1] = m.quats[i * 4 + 2] = m.quats[i * 4 + 3] = 0.f;
      m.opacity_logits[i] = 4.f;
      for (int c = 0; c < 3; ++c) m.sh[i * 3 + c] = 0.6f * u(rng);
    }
  }
  return m;
}

}  // namespace smokegs::splat
