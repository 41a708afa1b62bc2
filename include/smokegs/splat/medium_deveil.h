// Smoky frames de-veiled with a fitted 3D medium (a --Train.branch medium model folder):
// the frame's own pixels with the medium's in-scattered light taken off and its
// attenuation undone,
//
//   J = ((I^g - V) / max(T, floor))^(1/g),   V = S^g - C^g T,
//
// where C and S are the model's clean and re-smoked renders of the frame's camera, T its
// transmission there and g the medium's encoding exponent (--Medium.linearize; 1 for the
// surface form's default). V is the veil the medium adds, so J needs neither the airlight
// nor the exposure separately. Unlike the clean render, J keeps every detail of the frame;
// unlike the dark channel prior, T is one smoke fitted to all the views, not a per-frame
// guess that assumes each patch has a black pixel. These frames are the models' clean
// targets under --Pipeline.pseudo_clean medium (README, "De-veiled frames from the medium").
#pragma once

#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "smokegs/io/image.h"
#include "smokegs/io/view.h"
#include "smokegs/splat/medium.h"
#include "smokegs/splat/rasterizer.h"
#include "smokegs/splat/train_model.h"

namespace smokegs::splat {

// What `render` makes of a model with a medium, for one camera.
struct MediumRender {
  RgbImage clean, smoky;
  FloatImage depth, transmission;
};

// The clean render, the re-smoked render (the view's fitted drift and exposure, or none for
// a camera the medium was not fitted to) and the transmission, as the medium was trained
// (`options`: MediumCompositeOptions of the model folder).
void RenderWithMedium(const GaussianModel& model, const MediumFile& medium, const MediumOptions& options,
                      const View& view, const RenderOptions& render_options, MediumWorkspace& ws, RasterContext& ctx,
                      MediumRender* out);

struct DeveilOptions {
  // T below this is raised to it: where almost nothing of the surface gets through, 1 / T
  // would amplify the frame's noise without bound.
  float transmission_floor = 0.1f;
  float background[3] = {1.f, 1.f, 1.f};  // the renders' background: the model's training one
  // With detail_path (frames of the same names and sizes, e.g. the dark channel prior's):
  // J keeps its own content below detail_sigma px (Gaussian low pass) and takes that
  // frame's above it. The medium is too thin where the smoke is dense, so 1 / T restores
  // too little of the surfaces' texture; the per-frame prior's denser estimate restores
  // more of it (and more noise, which the views' fusion averages out).
  std::filesystem::path detail_path;
  float detail_sigma = 4.f;  // px; 0: no detail transfer
  // Frames whose short side is below this keep their own detail. The dark channel prior's
  // patch and guided-filter radius are fixed in pixels; measured, its detail pays at 640x480
  // and 1800x1200 and is a coin flip at 320x240 (README, "Detail from the dark channel prior").
  int detail_min_side = 480;
  void Check() const;  // throws smokegs::Error naming the option
};

// J of one frame (formula above), clamped to [0, 1]. Throws Error when the sizes differ.
RgbImage DeveilFrame(const RgbImage& frame, const MediumRender& render, float linearize, const DeveilOptions& options);

// detail + G_sigma * (frame - detail), clamped to [0, 1]: `frame` below sigma px, `detail`
// above. Throws Error when the sizes differ.
RgbImage TransferDetail(const RgbImage& frame, const RgbImage& detail, float sigma);

struct DeveilFrameRecord {
  std::string name;
  double mean_transmission = 0;
  bool detail = false;  // took the detail frame's detail
};

// Every view of `views` (image_path: its smoky frame): output_dir/<view name> (with
// options.detail_path, TransferDetail'ed with detail_path/<view name>), written in the
// frame's format (JPEG at quality 95, PNG 8-bit, ...), atomically; then
// output_dir/deveil.json (options, per-frame mean transmission). A frame whose size is not
// its camera's is an Error naming the file. `progress` (optional) gets one line per frame.
std::vector<DeveilFrameRecord> DeveilFrames(const std::filesystem::path& model_dir, const std::vector<View>& views,
                                            const std::filesystem::path& output_dir, const DeveilOptions& options,
                                            const std::function<void(const std::string&)>& progress = {});

}  // namespace smokegs::splat
