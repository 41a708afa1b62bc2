#include "smokegs/io/geometric_mean.h"

#include <algorithm>
#include <cmath>
#include <string>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "smokegs/io/error.h"

namespace smokegs::inline io {

RgbImage GeometricMean(const std::vector<const RgbImage*>& images, float epsilon) {
  if (images.empty()) throw Error("GeometricMean: no images");
  if (!(epsilon > 0.f)) throw Error("GeometricMean: epsilon must be > 0");
  const RgbImage& first = *images.front();
  for (const RgbImage* image : images) {
    if (image->width != first.width || image->height != first.height) {
      throw Error("GeometricMean: images differ in size (" + std::to_string(first.width) + "x" +
                  std::to_string(first.height) + " vs " + std::to_string(image->width) + "x" +
                  std::to_string(image->height) + ")");
    }
  }
  RgbImage out(first.width, first.height);
  const float inv_k = 1.f / static_cast<float>(images.size());
  const size_t n = out.data.size();
  tbb::parallel_for(tbb::blocked_range<size_t>(0, n, 16384), [&](const tbb::blocked_range<size_t>& r) {
    for (size_t i = r.begin(); i < r.end(); ++i) {
      float sum = 0.f;
      for (const RgbImage* image : images) sum += std::log(std::max(image->data[i], epsilon));
      out.data[i] = std::exp(sum * inv_k);
    }
  });
  return out;
}

}  // namespace smokegs::inline io
