// Full-reference image metrics with the conventions of the scripts people compare to:
//  * PSNR on float [0,1] (3DGS' metrics.py) and on 8-bit quantised images (what
//    challenge scorers that load JPEG/PNG files compute); identical images give +inf.
//  * SSIM with selectable conventions:
//      Inria()   — 11x11 Gaussian window, sigma 1.5, zero padding, mean over the whole
//                  map (gaussian-splatting's utils/loss_utils.ssim, used by most 3DGS papers);
//      Skimage() — 7x7 uniform window, sample covariance (N/(N-1)), scipy "reflect"
//                  borders, (7-1)/2 pixels cropped before the mean: skimage.metrics.
//                  structural_similarity(..., channel_axis=-1, data_range=1) defaults;
//      Torchmetrics() — 11x11 Gaussian window, sigma 1.5, torch "reflect" (= reflect-101)
//                  padding by 5, then those 5 pixels cropped before the mean: torchmetrics'
//                  structural_similarity_index_measure(data_range=1), what the RealX3D /
//                  NTIRE 3DRR scorer computes. The crop removes every window that touched
//                  the padding, so it is the mean over the windows inside the image.
//    Colour images: the mean over the three channels' SSIM.
#pragma once

#include <string>

#include "smokegs/io/image.h"

namespace smokegs::eval {

// mean squared error over all pixels and channels (double accumulation)
double MeanSquaredError(const RgbImage& a, const RgbImage& b);

// 10 log10(max_value^2 / MSE) on the float values. +inf when identical.
double Psnr(const RgbImage& prediction, const RgbImage& reference, double max_value = 1.0);
// Both images quantised with QuantizeTo8Bit first, then 10 log10(255^2 / MSE).
double Psnr8Bit(const RgbImage& prediction, const RgbImage& reference);

struct SsimOptions {
  enum class Window { kGaussian, kUniform };
  enum class Border { kZero, kReflect, kReflect101 };  // kReflect = scipy's "reflect" (abba)
  Window window = Window::kGaussian;
  int window_size = 11;
  double gaussian_sigma = 1.5;
  Border border = Border::kZero;
  bool crop_border = false;        // drop (window_size - 1) / 2 pixels per side before the mean
  bool sample_covariance = false;  // scale variances by N / (N - 1), N = window_size^2
  double k1 = 0.01;
  double k2 = 0.03;
  double data_range = 1.0;

  static SsimOptions Inria();
  static SsimOptions Skimage();
  static SsimOptions Torchmetrics();
  // "torchmetrics", "inria" (or "gaussian"), "skimage" (or "uniform"); throws Error otherwise.
  static SsimOptions FromName(const std::string& name);
  // The convention's own name for any name FromName accepts ("gaussian" -> "inria").
  static std::string CanonicalName(const std::string& name);
  std::string Describe() const;  // one line for reports
  void Check() const;
};

double Ssim(const RgbImage& prediction, const RgbImage& reference, const SsimOptions& options = SsimOptions::Inria());

// Throws Error when sizes differ, naming `what` (e.g. the file pair).
void CheckSameSize(const RgbImage& a, const RgbImage& b, const std::string& what);

}  // namespace smokegs::eval
