#include "smokegs/eval/lpips.h"

#include <cmath>

#include <opencv2/dnn.hpp>

#include "smokegs/eval/metrics.h"
#include "smokegs/io/error.h"

namespace smokegs::eval {

namespace {
constexpr float kShift[3] = {-0.030f, -0.088f, -0.188f};
constexpr float kScale[3] = {0.458f, 0.448f, 0.450f};
constexpr double kNormEps = 1e-10;  // lpips.normalize_tensor
}  // namespace

void LpipsInputBlob(const RgbImage& image, float* out) {
  const size_t plane = image.num_pixels();
  for (size_t i = 0; i < plane; ++i) {
    for (int c = 0; c < 3; ++c) {
      out[c * plane + i] = ((2.f * image.data[3 * i + c] - 1.f) - kShift[c]) / kScale[c];
    }
  }
}

struct LpipsModel::Impl {
  cv::dnn::Net net;
  std::vector<std::string> feature_names;
  std::vector<std::vector<float>> lin;  // per layer, C weights
  std::vector<int> channels;
};

LpipsModel::LpipsModel(const std::filesystem::path& onnx_path) : impl_(std::make_unique<Impl>()), path_(onnx_path) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(onnx_path, ec)) throw FileError(onnx_path, "LPIPS model file does not exist");
  try {
    impl_->net = cv::dnn::readNetFromONNX(onnx_path.string());
  } catch (const cv::Exception& e) {
    throw FileError(onnx_path, std::string("cannot load the ONNX model: ") + e.what());
  }
  if (impl_->net.empty()) throw FileError(onnx_path, "cannot load the ONNX model");
  impl_->net.setPreferableBackend(cv::dnn::DNN_BACKEND_OPENCV);
  impl_->net.setPreferableTarget(cv::dnn::DNN_TARGET_CPU);

  // Features: outputs feat0, feat1, ... (contiguous from 0).
  std::vector<std::string> outs = impl_->net.getUnconnectedOutLayersNames();
  for (int l = 0;; ++l) {
    const std::string name = "feat" + std::to_string(l);
    if (std::find(outs.begin(), outs.end(), name) == outs.end()) break;
    impl_->feature_names.push_back(name);
  }
  if (impl_->feature_names.empty()) {
    throw FileError(onnx_path, "has no outputs named feat0, feat1, ... (export it with scripts/export_lpips_onnx.py)");
  }
  // Linear heads: 1x1 convolutions with one output channel, in graph order.
  for (const std::string& name : impl_->net.getLayerNames()) {
    cv::Ptr<cv::dnn::Layer> layer = impl_->net.getLayer(impl_->net.getLayerId(name));
    if (layer->type != "Convolution" || layer->blobs.empty()) continue;
    const cv::Mat& w = layer->blobs[0];
    if (w.dims != 4 || w.size[0] != 1 || w.size[2] != 1 || w.size[3] != 1) continue;
    if (layer->blobs.size() > 1) {
      const cv::Mat& b = layer->blobs[1];
      for (size_t i = 0; i < b.total(); ++i) {
        if (b.ptr<float>()[i] != 0.f) throw FileError(onnx_path, "LPIPS linear head '" + name + "' has a bias");
      }
    }
    std::vector<float> weights(w.ptr<float>(), w.ptr<float>() + w.size[1]);
    impl_->lin.push_back(std::move(weights));
  }
  if (impl_->lin.size() != impl_->feature_names.size()) {
    throw FileError(onnx_path, "has " + std::to_string(impl_->feature_names.size()) + " feature outputs but " +
                                   std::to_string(impl_->lin.size()) + " linear heads (1x1 conv, 1 output channel)");
  }
  for (const auto& w : impl_->lin) impl_->channels.push_back(int(w.size()));
}

LpipsModel::~LpipsModel() = default;

int LpipsModel::num_layers() const { return int(impl_->lin.size()); }
const std::vector<int>& LpipsModel::channels() const { return impl_->channels; }

double LpipsModel::Distance(const RgbImage& a, const RgbImage& b) {
  CheckSameSize(a, b, "LPIPS");
  // Both images in one batch: one forward pass.
  const int sizes[4] = {2, 3, a.height, a.width};
  cv::Mat blob(4, sizes, CV_32F);
  const size_t image_floats = size_t(3) * a.num_pixels();
  LpipsInputBlob(a, blob.ptr<float>());
  LpipsInputBlob(b, blob.ptr<float>() + image_floats);
  std::vector<cv::Mat> feats;
  try {
    impl_->net.setInput(blob);
    impl_->net.forward(feats, impl_->feature_names);
  } catch (const cv::Exception& e) {
    throw FileError(path_, std::string("LPIPS forward pass failed: ") + e.what());
  }
  double total = 0;
  for (size_t l = 0; l < feats.size(); ++l) {
    const cv::Mat& f = feats[l];
    if (f.dims != 4 || f.size[0] != 2 || f.size[1] != int(impl_->lin[l].size())) {
      throw FileError(path_, "feature output " + impl_->feature_names[l] + " has " +
                                 std::to_string(f.dims == 4 ? f.size[1] : -1) + " channels but its linear head " +
                                 std::to_string(impl_->lin[l].size()));
    }
    const int channels = f.size[1];
    const size_t plane = size_t(f.size[2]) * f.size[3];
    const float* f0 = f.ptr<float>(0);
    const float* f1 = f.ptr<float>(1);
    const std::vector<float>& w = impl_->lin[l];
    double layer_sum = 0;
    for (size_t p = 0; p < plane; ++p) {
      double n0 = 0, n1 = 0;
      for (int c = 0; c < channels; ++c) {
        const double v0 = f0[c * plane + p], v1 = f1[c * plane + p];
        n0 += v0 * v0;
        n1 += v1 * v1;
      }
      const double inv0 = 1.0 / (std::sqrt(n0) + kNormEps), inv1 = 1.0 / (std::sqrt(n1) + kNormEps);
      double s = 0;
      for (int c = 0; c < channels; ++c) {
        const double d = f0[c * plane + p] * inv0 - f1[c * plane + p] * inv1;
        s += w[c] * d * d;
      }
      layer_sum += s;
    }
    total += layer_sum / double(plane);
  }
  return total;
}

}  // namespace smokegs::eval
