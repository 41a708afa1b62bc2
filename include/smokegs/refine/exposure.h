// Per-channel affine exposure: target ~ gain * source + bias, fitted with Ceres under a
// robust (Huber) loss. Used to align each donor render to the source render before the
// geometric mean (so a donor's global brightness cannot bias the reference), and as the
// exposure part of photometric view refinement.
#pragma once

#include <array>
#include <cstddef>
#include <filesystem>
#include <string>
#include <vector>

#include "smokegs/io/image.h"

namespace smokegs::refine {

struct Exposure {
  std::array<double, 3> gain{1, 1, 1};
  std::array<double, 3> bias{0, 0, 0};
  // gain * x + bias per channel, in place ([N][3] interleaved). No clamping.
  void Apply(float* rgb, size_t num_pixels) const;
  RgbImage Applied(const RgbImage& image) const;
};

struct ExposureFitOptions {
  std::string loss = "huber";  // huber, cauchy or none
  double loss_scale = 0.02;    // intensity units
  // Second pass with scale min(loss_scale, 1.345 sigma), sigma = 1.4826 MAD of the first
  // pass' residuals: Huber's pull by gross outliers is proportional to its scale.
  bool adaptive_scale = true;
  int max_iterations = 50;
  // Samples where either image is within clip_margin of 0 or 1 are left out: a clipped
  // value does not follow the affine model.
  double clip_margin = 0.004;
  size_t min_samples = 16;  // per channel, after clipping and masking
  void Check() const;
};

struct ExposureFit {
  Exposure exposure;
  double initial_cost = 0, final_cost = 0;  // Ceres robust cost: identity start / end
                                            // (final at the adaptive scale, if used)
  int iterations = 0;
  std::array<size_t, 3> num_samples{0, 0, 0};
};

// Fits target ~ gain * source + bias. `mask` (optional, source size) weights 0 = ignore.
// Throws smokegs::Error naming `what` when an image is empty, the sizes differ, a channel
// has fewer than min_samples usable samples, or the source is flat in a channel (the
// gain is then unobservable).
ExposureFit FitAffineExposure(const RgbImage& source, const RgbImage& target, const ExposureFitOptions& options = {},
                              const FloatImage* mask = nullptr, const std::string& what = "exposure fit");

// A donor render aligned to the source render: the fit of donor -> source and the donor
// with it applied.
struct DonorAlignment {
  ExposureFit fit;
  RgbImage aligned;
};
DonorAlignment AlignDonorExposure(const RgbImage& donor, const RgbImage& source, const ExposureFitOptions& options = {},
                                  const std::string& what = "donor");

// JSON table {"<name>": {"gain": [r,g,b], "bias": [r,g,b], ...}} written atomically.
struct NamedExposure {
  std::string name;
  Exposure exposure;
  double initial_cost = 0, final_cost = 0;
};
void WriteExposureTable(const std::filesystem::path& path, const std::vector<NamedExposure>& rows);
std::vector<NamedExposure> ReadExposureTable(const std::filesystem::path& path);

}  // namespace smokegs::refine
