#include "third_party_glue/flann/knn.h"

#include <algorithm>
#include <cmath>

#include <flann/flann.hpp>

namespace smokegs::glue {

std::vector<float> MeanNeighbourDistance(const std::vector<float>& xyz, int k) {
  const size_t n = xyz.size() / 3;
  std::vector<float> out(n, 0.f);
  if (n < 2 || k <= 0) return out;
  const int kk = static_cast<int>(std::min<size_t>(size_t(k) + 1, n));  // +1: the point itself
  std::vector<float> data = xyz;
  flann::Matrix<float> points(data.data(), n, 3);
  flann::Index<flann::L2_Simple<float>> index(points, flann::KDTreeSingleIndexParams(10));
  index.buildIndex();
  std::vector<size_t> indices(n * kk);
  std::vector<float> dists(n * kk);  // squared distances
  flann::Matrix<size_t> idx(indices.data(), n, kk);
  flann::Matrix<float> dst(dists.data(), n, kk);
  flann::SearchParams params(flann::FLANN_CHECKS_UNLIMITED);
  params.cores = 0;
  index.knnSearch(points, idx, dst, kk, params);
  for (size_t i = 0; i < n; ++i) {
    // Results are sorted by distance; the first is the point itself (distance 0; with
    // duplicates another zero, which is the same value).
    double sum = 0;
    for (int j = 1; j < kk; ++j) sum += dists[i * kk + j];
    out[i] = static_cast<float>(std::sqrt(sum / (kk - 1)));
  }
  return out;
}

}  // namespace smokegs::glue
