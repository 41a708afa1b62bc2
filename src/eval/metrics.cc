#include "smokegs/eval/metrics.h"

#include <cmath>
#include <limits>
#include <sstream>

#include <opencv2/imgproc.hpp>

#include "smokegs/io/error.h"

namespace smokegs::eval {

void CheckSameSize(const RgbImage& a, const RgbImage& b, const std::string& what) {
  if (a.width != b.width || a.height != b.height) {
    throw Error(what + ": sizes differ (" + std::to_string(a.width) + "x" + std::to_string(a.height) + " vs " +
                std::to_string(b.width) + "x" + std::to_string(b.height) + ")");
  }
  if (a.empty()) throw Error(what + ": empty image");
}

double MeanSquaredError(const RgbImage& a, const RgbImage& b) {
  CheckSameSize(a, b, "MSE");
  double sum = 0;
  for (size_t i = 0; i < a.data.size(); ++i) {
    const double d = double(a.data[i]) - double(b.data[i]);
    sum += d * d;
  }
  return sum / double(a.data.size());
}

double Psnr(const RgbImage& prediction, const RgbImage& reference, double max_value) {
  return PsnrFromMse(MeanSquaredError(prediction, reference), max_value);
}

double Psnr8Bit(const RgbImage& prediction, const RgbImage& reference) {
  CheckSameSize(prediction, reference, "PSNR");
  uint64_t sum = 0;
  for (size_t i = 0; i < prediction.data.size(); ++i) {
    const int d = int(QuantizeTo8Bit(prediction.data[i])) - int(QuantizeTo8Bit(reference.data[i]));
    sum += uint64_t(d * d);
  }
  return PsnrFromMse(double(sum) / double(prediction.data.size()), 255.0);
}

SsimOptions SsimOptions::Inria() { return SsimOptions{}; }

SsimOptions SsimOptions::Skimage() {
  SsimOptions o;
  o.window = Window::kUniform;
  o.window_size = 7;
  o.border = Border::kReflect;
  o.crop_border = true;
  o.sample_covariance = true;
  return o;
}

SsimOptions SsimOptions::Torchmetrics() {
  SsimOptions o;
  o.border = Border::kReflect101;
  o.crop_border = true;
  return o;
}

std::string SsimOptions::CanonicalName(const std::string& name) {
  if (name == "gaussian") return "inria";
  if (name == "uniform") return "skimage";
  return name;
}

SsimOptions SsimOptions::FromName(const std::string& name) {
  const std::string canonical = CanonicalName(name);
  if (canonical == "torchmetrics") return Torchmetrics();
  if (canonical == "inria") return Inria();
  if (canonical == "skimage") return Skimage();
  throw Error(
      "--Eval.ssim_window must be torchmetrics (11x11 Gaussian, border cropped: the RealX3D / NTIRE scorer), "
      "inria (11x11 Gaussian, zero padding, whole map: 3DGS papers) or skimage (7x7 uniform), got '" +
      name + "'");
}

std::string SsimOptions::Describe() const {
  std::ostringstream s;
  if (window == Window::kGaussian)
    s << "gaussian " << window_size << "x" << window_size << " sigma " << gaussian_sigma;
  else
    s << "uniform " << window_size << "x" << window_size;
  s << ", "
    << (border == Border::kZero      ? "zero"
        : border == Border::kReflect ? "reflect"
                                     : "reflect101")
    << " border" << (crop_border ? ", cropped" : "") << (sample_covariance ? ", sample covariance" : "");
  return s.str();
}

void SsimOptions::Check() const {
  if (window_size < 1 || window_size % 2 == 0) throw Error("SSIM window size must be odd and >= 1");
  if (window == Window::kGaussian && !(gaussian_sigma > 0)) throw Error("SSIM Gaussian sigma must be > 0");
  if (!(data_range > 0)) throw Error("SSIM data range must be > 0");
  if (sample_covariance && window_size < 2) throw Error("SSIM sample covariance needs a window > 1");
}

namespace {

int CvBorder(SsimOptions::Border b) {
  switch (b) {
    case SsimOptions::Border::kZero: return cv::BORDER_CONSTANT;
    case SsimOptions::Border::kReflect: return cv::BORDER_REFLECT;
    case SsimOptions::Border::kReflect101: return cv::BORDER_REFLECT_101;
  }
  return cv::BORDER_CONSTANT;
}

}  // namespace

double Ssim(const RgbImage& prediction, const RgbImage& reference, const SsimOptions& o) {
  o.Check();
  CheckSameSize(prediction, reference, "SSIM");
  const int pad = (o.window_size - 1) / 2;
  if (o.crop_border && (prediction.width <= 2 * pad || prediction.height <= 2 * pad)) {
    throw Error("SSIM: image smaller than the window");
  }
  cv::Mat kernel;
  if (o.window == SsimOptions::Window::kGaussian) {
    // Same weights as exp(-(x - c)^2 / (2 sigma^2)) normalised (3DGS' gaussian()).
    kernel = cv::getGaussianKernel(o.window_size, o.gaussian_sigma, CV_64F);
  } else {
    kernel = cv::Mat(o.window_size, 1, CV_64F, cv::Scalar(1.0 / o.window_size));
  }
  const int border = CvBorder(o.border);
  auto filter = [&](const cv::Mat& in) {
    cv::Mat out;
    cv::sepFilter2D(in, out, CV_64F, kernel, kernel, cv::Point(-1, -1), 0.0, border);
    return out;
  };
  const double c1 = (o.k1 * o.data_range) * (o.k1 * o.data_range);
  const double c2 = (o.k2 * o.data_range) * (o.k2 * o.data_range);
  const double n = double(o.window_size) * o.window_size;
  const double cov_norm = o.sample_covariance ? n / (n - 1.0) : 1.0;

  cv::Mat x3, y3;
  ToMat(prediction).convertTo(x3, CV_64FC3);
  ToMat(reference).convertTo(y3, CV_64FC3);
  std::vector<cv::Mat> xs, ys;
  cv::split(x3, xs);
  cv::split(y3, ys);
  double total = 0;
  for (int c = 0; c < 3; ++c) {
    const cv::Mat& x = xs[c];
    const cv::Mat& y = ys[c];
    const cv::Mat ux = filter(x), uy = filter(y);
    const cv::Mat uxx = filter(x.mul(x)), uyy = filter(y.mul(y)), uxy = filter(x.mul(y));
    cv::Rect roi(0, 0, x.cols, x.rows);
    if (o.crop_border) roi = cv::Rect(pad, pad, x.cols - 2 * pad, x.rows - 2 * pad);
    double sum = 0;
    for (int r = roi.y; r < roi.y + roi.height; ++r) {
      const double* pux = ux.ptr<double>(r);
      const double* puy = uy.ptr<double>(r);
      const double* puxx = uxx.ptr<double>(r);
      const double* puyy = uyy.ptr<double>(r);
      const double* puxy = uxy.ptr<double>(r);
      for (int q = roi.x; q < roi.x + roi.width; ++q) {
        const double mx = pux[q], my = puy[q];
        const double vx = cov_norm * (puxx[q] - mx * mx);
        const double vy = cov_norm * (puyy[q] - my * my);
        const double vxy = cov_norm * (puxy[q] - mx * my);
        sum += ((2 * mx * my + c1) * (2 * vxy + c2)) / ((mx * mx + my * my + c1) * (vx + vy + c2));
      }
    }
    total += sum / (double(roi.width) * roi.height);
  }
  return total / 3.0;
}

}  // namespace smokegs::eval
