// Coarse-to-fine training (issue 18): the early steps fit downsampled targets, where a step
// costs a fraction of a full-resolution one (the blend, the loss and SSIM scale with the
// pixels), and the run ends at full resolution. A schedule is a list of stages
// "factor:until", e.g. "4:0.3,2:0.6": steps before 30 % of the run at 1/4 of the size,
// before 60 % at 1/2, the rest at full size. A stage is skipped (the next finer one used)
// where its image would have a short side under `min_side` pixels: small scenes (640x480
// and below at the default 256) train at full resolution throughout.
//
// Downsampling is a box filter over factor x factor blocks (the last partial row/column
// of blocks is dropped), and the camera is scaled with it: continuous image coordinates
// map as u' = u / factor, so a coarse pixel is exactly the union of its fine pixels.
#pragma once

#include <string>
#include <vector>

#include "smokegs/splat/rasterizer.h"

namespace smokegs::splat {

struct TrainView;

struct ResolutionStage {
  int factor = 1;   // image size divisor (2, 4, 8 ...)
  float until = 0;  // fraction of the run (0, 1] at whose step this stage ends
};

struct ResolutionSchedule {
  std::vector<ResolutionStage> stages;  // coarsest first, `until` increasing; empty: full size
  int min_side = 256;                   // a stage is used only while short side / factor >= this
  void Check() const;                   // throws smokegs::Error naming --Train.resolution_schedule
};

// "4:0.3,2:0.6" -> stages; "" or "full" -> none. Throws smokegs::Error on a bad list.
std::vector<ResolutionStage> ParseResolutionStages(const std::string& text);
std::string FormatResolutionStages(const std::vector<ResolutionStage>& stages);

// The size divisor of 1-based `iteration` of `iterations` for an image of width x height
// (1 = full size).
int DownscaleFactorAt(const ResolutionSchedule& schedule, int iteration, int iterations, int width, int height);

// The factors the schedule can use for this image size (for building the pyramids).
std::vector<int> UsedDownscaleFactors(const ResolutionSchedule& schedule, int width, int height);

// The camera of the same view at 1/factor of its size.
Camera DownscaleCamera(const Camera& camera, int factor);

// The view at 1/factor of its size: image and pseudo-clean frame box-filtered, depth maps
// averaged over their valid (positive, finite) pixels, 0 where a block has none.
TrainView DownscaleTrainView(const TrainView& view, int factor);

}  // namespace smokegs::splat
