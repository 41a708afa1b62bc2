// Images in memory: float32, interleaved, row-major, values nominally in [0,1].
// RgbImage is the currency of every stage; FloatImage holds one channel (depth,
// transmission, masks). Readers accept 8-bit and 16-bit JPEG/PNG/TIFF; writers write
// atomically (temp file + rename).
#pragma once

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace smokegs::inline io {

struct RgbImage {
  int width = 0;
  int height = 0;
  std::vector<float> data;  // width * height * 3, RGB order

  RgbImage() = default;
  RgbImage(int w, int h, float fill = 0.f) : width(w), height(h), data(size_t(w) * h * 3, fill) {}

  bool empty() const { return width == 0 || height == 0; }
  size_t num_pixels() const { return size_t(width) * height; }
  float* pixel(int x, int y) { return data.data() + (size_t(y) * width + x) * 3; }
  const float* pixel(int x, int y) const { return data.data() + (size_t(y) * width + x) * 3; }
};

struct FloatImage {
  int width = 0;
  int height = 0;
  std::vector<float> data;  // width * height

  FloatImage() = default;
  FloatImage(int w, int h, float fill = 0.f) : width(w), height(h), data(size_t(w) * h, fill) {}

  bool empty() const { return width == 0 || height == 0; }
  float& at(int x, int y) { return data[size_t(y) * width + x]; }
  float at(int x, int y) const { return data[size_t(y) * width + x]; }
};

// How a read image was stored on disk (for messages and tests).
struct ImageFileInfo {
  int channels = 0;   // 1 grey, 3 RGB, 4 RGBA (alpha dropped on read)
  int bit_depth = 0;  // 8 or 16 (32 for float TIFF)
};

// Reads JPEG/PNG/TIFF/BMP into RGB float [0,1]. Grey-scale files are replicated to three
// channels, alpha is dropped, 16-bit files are scaled by 1/65535. Throws Error naming
// the file when it is missing, unreadable or empty.
RgbImage ReadImage(const std::filesystem::path& path, ImageFileInfo* info = nullptr);

// Reads only the size from the header when possible (falls back to a full decode).
void ReadImageSize(const std::filesystem::path& path, int* width, int* height);

struct JpegOptions {
  int quality = 95;              // 1..100
  int chroma_subsampling = 420;  // 444, 422 or 420
  bool progressive = false;      // baseline by default
};

// Quantises to 8 bit (round half up, clamp to [0,1]) and writes a JPEG with libjpeg-turbo.
void WriteJpeg(const std::filesystem::path& path, const RgbImage& image, const JpegOptions& options = {});
// PNG, 8 or 16 bit.
void WritePng(const std::filesystem::path& path, const RgbImage& image, int bit_depth = 8);
// By extension: .jpg/.jpeg -> WriteJpeg(default options), .png -> 8-bit PNG.
void WriteImage(const std::filesystem::path& path, const RgbImage& image);

// Single-channel float32 TIFF (depth maps, transmission); lossless round trip.
void WriteFloatTiff(const std::filesystem::path& path, const FloatImage& image);
FloatImage ReadFloatTiff(const std::filesystem::path& path);
// An 8-bit grey PNG of a [0,1] map (masks, previews).
void WriteGreyPng(const std::filesystem::path& path, const FloatImage& image);

// Conversions to OpenCV (CV_32FC3 in RGB channel order, CV_32FC1). The Mat copies.
cv::Mat ToMat(const RgbImage& image);
cv::Mat ToMat(const FloatImage& image);
RgbImage RgbFromMat(const cv::Mat& mat);      // CV_32FC3 RGB order
FloatImage FloatFromMat(const cv::Mat& mat);  // CV_32FC1

// 8-bit quantisation used by every 8-bit writer: round(clamp(v,0,1)*255).
inline uint8_t QuantizeTo8Bit(float v) {
  const float c = v < 0.f ? 0.f : (v > 1.f ? 1.f : v);
  return static_cast<uint8_t>(c * 255.f + 0.5f);
}

// PSNR in dB of a mean squared error of values in [0, max_value]: the one formula every
// metric, log line and scene statistic uses. A perfect match (mse 0) is +infinity.
inline double PsnrFromMse(double mse, double max_value = 1.0) {
  if (!(mse > 0.0)) return std::numeric_limits<double>::infinity();
  return 10.0 * std::log10(max_value * max_value / mse);
}

}  // namespace smokegs::inline io
