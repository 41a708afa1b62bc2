#include "smokegs/io/image.h"

#include <cmath>
#include <csetjmp>
#include <cstdio>
#include <cstring>

#include <jpeglib.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"

namespace smokegs::inline io {
namespace {

struct JpegErrorManager {
  jpeg_error_mgr base;
  std::jmp_buf jump;
  char message[JMSG_LENGTH_MAX];
};

void JpegErrorExit(j_common_ptr cinfo) {
  auto* err = reinterpret_cast<JpegErrorManager*>(cinfo->err);
  (*cinfo->err->format_message)(cinfo, err->message);
  std::longjmp(err->jump, 1);
}

// Encodes interleaved 8-bit RGB into JPEG bytes. Kept free of C++ objects with
// destructors between setjmp and longjmp.
bool EncodeJpeg(const uint8_t* rgb, int width, int height, const JpegOptions& options, unsigned char** out,
                unsigned long* out_size, char* message) {
  jpeg_compress_struct cinfo;
  JpegErrorManager err;
  cinfo.err = jpeg_std_error(&err.base);
  err.base.error_exit = JpegErrorExit;
  if (setjmp(err.jump)) {
    std::strncpy(message, err.message, JMSG_LENGTH_MAX);
    jpeg_destroy_compress(&cinfo);
    return false;
  }
  jpeg_create_compress(&cinfo);
  jpeg_mem_dest(&cinfo, out, out_size);
  cinfo.image_width = width;
  cinfo.image_height = height;
  cinfo.input_components = 3;
  cinfo.in_color_space = JCS_RGB;
  jpeg_set_defaults(&cinfo);
  jpeg_set_quality(&cinfo, options.quality, TRUE);
  // Luma sampling factors set the chroma subsampling (chroma components stay 1x1).
  const int h = options.chroma_subsampling == 444 ? 1 : 2;
  const int v = options.chroma_subsampling == 420 ? 2 : 1;
  cinfo.comp_info[0].h_samp_factor = h;
  cinfo.comp_info[0].v_samp_factor = v;
  for (int c = 1; c < 3; ++c) {
    cinfo.comp_info[c].h_samp_factor = 1;
    cinfo.comp_info[c].v_samp_factor = 1;
  }
  if (options.progressive) jpeg_simple_progression(&cinfo);
  cinfo.optimize_coding = TRUE;
  jpeg_start_compress(&cinfo, TRUE);
  while (cinfo.next_scanline < cinfo.image_height) {
    JSAMPROW row = const_cast<JSAMPROW>(rgb + size_t(cinfo.next_scanline) * width * 3);
    jpeg_write_scanlines(&cinfo, &row, 1);
  }
  jpeg_finish_compress(&cinfo);
  jpeg_destroy_compress(&cinfo);
  return true;
}

std::vector<uint8_t> To8BitRgb(const RgbImage& image) {
  std::vector<uint8_t> bytes(image.data.size());
  for (size_t i = 0; i < bytes.size(); ++i) bytes[i] = QuantizeTo8Bit(image.data[i]);
  return bytes;
}

void CheckWritable(const std::filesystem::path& path, int width, int height) {
  if (width <= 0 || height <= 0) throw FileError(path, "refusing to write an empty image");
}

void WriteEncoded(const std::filesystem::path& path, const std::string& ext, const cv::Mat& mat,
                  const std::vector<int>& params) {
  std::vector<uchar> buffer;
  bool ok = false;
  try {
    ok = cv::imencode(ext, mat, buffer, params);
  } catch (const cv::Exception& e) {
    throw FileError(path, std::string("encoding failed: ") + e.what());
  }
  if (!ok) throw FileError(path, "encoding failed");
  WriteFileAtomic(path, std::string_view(reinterpret_cast<const char*>(buffer.data()), buffer.size()));
}

}  // namespace

RgbImage ReadImage(const std::filesystem::path& path, ImageFileInfo* info) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) throw FileError(path, "image file does not exist");
  cv::Mat raw;
  try {
    raw = cv::imread(path.string(), cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    throw FileError(path, std::string("cannot decode image: ") + e.what());
  }
  if (raw.empty()) throw FileError(path, "cannot decode image (corrupt or unsupported format)");
  const int depth = raw.depth();
  double scale = 1.0;
  int bits = 8;
  if (depth == CV_8U)
    scale = 1.0 / 255.0;
  else if (depth == CV_16U) {
    scale = 1.0 / 65535.0;
    bits = 16;
  } else if (depth == CV_32F) {
    scale = 1.0;
    bits = 32;
  } else
    throw FileError(path, "unsupported pixel depth (expected 8-bit, 16-bit or float)");
  cv::Mat rgb;
  switch (raw.channels()) {
    case 1: cv::cvtColor(raw, rgb, cv::COLOR_GRAY2RGB); break;
    case 3: cv::cvtColor(raw, rgb, cv::COLOR_BGR2RGB); break;
    case 4: cv::cvtColor(raw, rgb, cv::COLOR_BGRA2RGB); break;
    default: throw FileError(path, "unsupported channel count " + std::to_string(raw.channels()));
  }
  cv::Mat f;
  rgb.convertTo(f, CV_32FC3, scale);
  if (info) {
    info->channels = raw.channels();
    info->bit_depth = bits;
  }
  RgbImage image = RgbFromMat(f);
  for (float& v : image.data) {
    if (!std::isfinite(v)) throw FileError(path, "image contains NaN or Inf values");
  }
  return image;
}

void ReadImageSize(const std::filesystem::path& path, int* width, int* height) {
  // OpenCV 4.6 has no header-only query; decode at reduced size for JPEG would change
  // the size, so decode fully. Callers use this rarely (validation only).
  const RgbImage image = ReadImage(path);
  *width = image.width;
  *height = image.height;
}

void WriteJpeg(const std::filesystem::path& path, const RgbImage& image, const JpegOptions& options) {
  CheckWritable(path, image.width, image.height);
  if (options.quality < 1 || options.quality > 100) throw FileError(path, "JPEG quality must be 1..100");
  if (options.chroma_subsampling != 444 && options.chroma_subsampling != 422 && options.chroma_subsampling != 420) {
    throw FileError(path, "JPEG chroma subsampling must be 444, 422 or 420");
  }
  const std::vector<uint8_t> rgb = To8BitRgb(image);
  unsigned char* out = nullptr;
  unsigned long out_size = 0;
  char message[JMSG_LENGTH_MAX] = {0};
  if (!EncodeJpeg(rgb.data(), image.width, image.height, options, &out, &out_size, message)) {
    std::free(out);
    throw FileError(path, std::string("JPEG encoding failed: ") + message);
  }
  try {
    WriteFileAtomic(path, std::string_view(reinterpret_cast<const char*>(out), out_size));
  } catch (...) {
    std::free(out);
    throw;
  }
  std::free(out);
}

void WritePng(const std::filesystem::path& path, const RgbImage& image, int bit_depth) {
  CheckWritable(path, image.width, image.height);
  if (bit_depth != 8 && bit_depth != 16) throw FileError(path, "PNG bit depth must be 8 or 16");
  cv::Mat bgr;
  if (bit_depth == 8) {
    const std::vector<uint8_t> rgb = To8BitRgb(image);
    cv::Mat m(image.height, image.width, CV_8UC3, const_cast<uint8_t*>(rgb.data()));
    cv::cvtColor(m, bgr, cv::COLOR_RGB2BGR);
  } else {
    cv::Mat m(image.height, image.width, CV_16UC3);
    for (size_t i = 0; i < image.data.size(); ++i) {
      const float v = std::clamp(image.data[i], 0.f, 1.f);
      m.ptr<uint16_t>()[i] = static_cast<uint16_t>(v * 65535.f + 0.5f);
    }
    cv::cvtColor(m, bgr, cv::COLOR_RGB2BGR);
  }
  WriteEncoded(path, ".png", bgr, {cv::IMWRITE_PNG_COMPRESSION, 3});
}

void WriteImage(const std::filesystem::path& path, const RgbImage& image) {
  const std::string ext = LowerExtension(path);
  if (ext == ".jpg" || ext == ".jpeg")
    WriteJpeg(path, image);
  else if (ext == ".png")
    WritePng(path, image);
  else
    throw FileError(path, "unsupported output image extension '" + ext + "' (use .png or .jpg)");
}

void WriteFloatTiff(const std::filesystem::path& path, const FloatImage& image) {
  CheckWritable(path, image.width, image.height);
  cv::Mat m(image.height, image.width, CV_32FC1, const_cast<float*>(image.data.data()));
  WriteEncoded(path, ".tiff", m, {cv::IMWRITE_TIFF_COMPRESSION, 1});
}

FloatImage ReadFloatTiff(const std::filesystem::path& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) throw FileError(path, "file does not exist");
  cv::Mat raw = cv::imread(path.string(), cv::IMREAD_UNCHANGED);
  if (raw.empty()) throw FileError(path, "cannot decode TIFF");
  if (raw.channels() != 1) throw FileError(path, "expected a single-channel image");
  cv::Mat f;
  raw.convertTo(f, CV_32FC1);
  return FloatFromMat(f);
}

void WriteGreyPng(const std::filesystem::path& path, const FloatImage& image) {
  CheckWritable(path, image.width, image.height);
  cv::Mat m(image.height, image.width, CV_8UC1);
  for (size_t i = 0; i < image.data.size(); ++i) m.data[i] = QuantizeTo8Bit(image.data[i]);
  WriteEncoded(path, ".png", m, {cv::IMWRITE_PNG_COMPRESSION, 3});
}

cv::Mat ToMat(const RgbImage& image) {
  cv::Mat m(image.height, image.width, CV_32FC3);
  std::memcpy(m.data, image.data.data(), image.data.size() * sizeof(float));
  return m;
}

cv::Mat ToMat(const FloatImage& image) {
  cv::Mat m(image.height, image.width, CV_32FC1);
  std::memcpy(m.data, image.data.data(), image.data.size() * sizeof(float));
  return m;
}

RgbImage RgbFromMat(const cv::Mat& mat) {
  if (mat.type() != CV_32FC3) throw Error("RgbFromMat: expected CV_32FC3");
  RgbImage image(mat.cols, mat.rows);
  for (int y = 0; y < mat.rows; ++y) {
    std::memcpy(image.pixel(0, y), mat.ptr<float>(y), size_t(mat.cols) * 3 * sizeof(float));
  }
  return image;
}

FloatImage FloatFromMat(const cv::Mat& mat) {
  if (mat.type() != CV_32FC1) throw Error("FloatFromMat: expected CV_32FC1");
  FloatImage image(mat.cols, mat.rows);
  for (int y = 0; y < mat.rows; ++y) {
    std::memcpy(&image.at(0, y), mat.ptr<float>(y), size_t(mat.cols) * sizeof(float));
  }
  return image;
}

}  // namespace smokegs::inline io
