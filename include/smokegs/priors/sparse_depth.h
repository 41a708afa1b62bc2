// Sparse depth from a COLMAP reconstruction: the 3D points an image observes (its
// points2D with a point3D id, i.e. visibility from the tracks) projected into it.
#pragma once

#include <cstdint>
#include <vector>

#include "smokegs/io/colmap_model.h"
#include "smokegs/io/image.h"
#include "smokegs/io/view.h"

namespace smokegs::priors {

struct DepthSample {
  float u = 0, v = 0;  // continuous image coordinates (pixel (x, y) spans [x, x+1))
  float z = 0;         // camera-space depth
  uint64_t point3D_id = kInvalidPoint3DId;
};

// Points observed by `image_id` projected with `view` (normally model.ViewOf(image_id));
// those behind the camera (z <= min_depth) or outside the image are dropped. Each
// point appears once even if observed twice. Throws Error on an unknown image id.
std::vector<DepthSample> ProjectTrackPoints(const Reconstruction& model, uint32_t image_id, const View& view,
                                            float min_depth = 1e-6f);

// Rasterises samples to a width x height map: pixel floor(u), floor(v) gets the nearest
// sample's z; 0 elsewhere.
FloatImage SparseDepthMap(const std::vector<DepthSample>& samples, int width, int height);

}  // namespace smokegs::priors
