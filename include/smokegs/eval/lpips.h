// LPIPS (Zhang et al. 2018, v0.1) through OpenCV DNN from an ONNX file.
//
// The ONNX model holds the learned parts; the fixed parts are computed here:
//   * input: one tensor N x 3 x H x W, already through LPIPS' ScalingLayer,
//     i.e. ((2 x - 1) - shift) / scale with shift (-.030, -.088, -.188) and
//     scale (.458, .448, .450), x the RGB image in [0,1] (done in C++);
//   * outputs "feat0".."featL-1": the backbone's feature maps (AlexNet: relu1..relu5);
//   * the linear heads: L convolutions 1x1, C_l -> 1, no bias, anywhere in the graph
//     (scripts/export_lpips_onnx.py emits them as extra outputs "lin0".."linL-1");
//     their weights are read from the network, in graph order.
// Distance = sum_l mean_{h,w} sum_c w_lc (f0n - f1n)^2, fn = f / (||f||_channels + 1e-10),
// the official lpips.LPIPS(net='alex', version='0.1') forward with normalize=True.
#pragma once

#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "smokegs/io/image.h"

namespace smokegs::eval {

class LpipsModel {
 public:
  // Throws Error naming the file when it cannot be read or lacks the outputs/heads.
  explicit LpipsModel(const std::filesystem::path& onnx_path);
  ~LpipsModel();
  LpipsModel(const LpipsModel&) = delete;
  LpipsModel& operator=(const LpipsModel&) = delete;

  // Same-sized images in [0,1]. Not thread-safe (one network).
  double Distance(const RgbImage& a, const RgbImage& b);

  int num_layers() const;
  const std::vector<int>& channels() const;  // per layer
  const std::filesystem::path& path() const { return path_; }

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::filesystem::path path_;
};

// The LPIPS ScalingLayer applied to an image in [0,1]: a 1 x 3 x H x W float blob.
// Exposed for tests and for building other front ends.
void LpipsInputBlob(const RgbImage& image, float* out_chw);

}  // namespace smokegs::eval
