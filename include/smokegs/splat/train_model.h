// The trainable 3D Gaussian model: plain float arrays (the layouts of splat::GaussianParams)
// plus the SH degree bookkeeping, and its initialisation from SfM points or at random.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "smokegs/splat/rasterizer.h"

namespace smokegs::splat {

// Keeps, in order, the rows of `width` values whose `keep` flag is set: the model's arrays
// and the trainer's per-Gaussian state (Adam moments) are pruned with it alike.
template <typename T>
void CompactRows(std::vector<T>& v, const std::vector<uint8_t>& keep, size_t width) {
  size_t out = 0;
  for (size_t i = 0; i < keep.size(); ++i) {
    if (!keep[i]) continue;
    if (out != i) std::copy_n(v.begin() + i * width, width, v.begin() + out * width);
    ++out;
  }
  v.resize(out * width);
}

inline constexpr float kShC0 = 0.28209479177387814f;  // SH band-0 constant

struct GaussianModel {
  std::vector<float> means;           // [N][3]
  std::vector<float> log_scales;      // [N][3]
  std::vector<float> quats;           // [N][4] (w, x, y, z), not necessarily normalised
  std::vector<float> opacity_logits;  // [N]
  std::vector<float> sh;              // [N][sh_stride][3], sh_stride = (max_sh_degree+1)^2
  int max_sh_degree = 3;              // storage (and PLY f_rest count)
  int active_sh_degree = 0;           // degree the renderer uses (grows during training)

  size_t size() const { return opacity_logits.size(); }
  int sh_stride() const { return (max_sh_degree + 1) * (max_sh_degree + 1); }
  GaussianParams Params() const;
  void Resize(size_t n);
  // Throws smokegs::Error when array sizes disagree or a value is not finite.
  void Check() const;
  bool AllFinite() const;  // every parameter value is finite
  // Keeps the Gaussians with keep[i] != 0, in order.
  void Compact(const std::vector<uint8_t>& keep);
  // Appends Gaussian `src` of `from` (same max_sh_degree) to this model.
  void AppendFrom(const GaussianModel& from, size_t src);
};

float Sigmoid(float x);
float InverseSigmoid(float y);

// One Gaussian per point: SH DC from the colour ((c - 0.5) / C0), isotropic log scale
// log(neighbour_distance[i]) (clamped to >= 1e-7 before the log), opacity 0.1, identity
// rotation, higher SH zero. xyz / rgb are [N][3].
GaussianModel ModelFromPoints(const std::vector<float>& xyz, const std::vector<float>& rgb,
                              const std::vector<float>& neighbour_distance, int max_sh_degree);

// Root mean squared distance to the k nearest other points, brute force O(N^2): for
// tests and tiny point sets (the CLI uses the FLANN glue for real scenes).
std::vector<float> MeanNeighbourDistanceBruteForce(const std::vector<float>& xyz, int k = 3);

// `count` Gaussians uniformly in the axis-aligned box [lo, hi], random colours, isotropic
// scale from the mean spacing (volume / count)^(1/3), opacity 0.1. Deterministic in seed.
GaussianModel RandomModel(size_t count, const float lo[3], const float hi[3], int max_sh_degree, uint64_t seed);

}  // namespace smokegs::splat
