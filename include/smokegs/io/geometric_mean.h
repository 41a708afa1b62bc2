// Per-pixel geometric mean of same-sized images: the harmonization reference (source +
// donor renders) and the depth_ensemble donor's clean prior (several dark-channel-prior
// variants) both average this way, so a pixel one image renders dark pulls the mean
// down multiplicatively instead of being washed out.
#pragma once

#include <vector>

#include "smokegs/io/image.h"

namespace smokegs::inline io {

// The floor applied before the log. It only matters for pixels at (or next to) exactly
// 0; the method's harmonization floor, kept for both uses because a small floor keeps a
// black pixel near black when averaged with a bright one (1e-4 lifted it to ~0.01).
inline constexpr float kGeometricMeanFloor = 1e-7f;

// exp(mean_k log(max(I_k, epsilon))) per pixel and channel. Throws Error when the list
// is empty, epsilon is not > 0, or the sizes differ.
RgbImage GeometricMean(const std::vector<const RgbImage*>& images, float epsilon = kGeometricMeanFloor);

}  // namespace smokegs::inline io
