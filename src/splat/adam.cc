#include "smokegs/splat/adam.h"

#include <algorithm>
#include <cmath>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

namespace smokegs::splat {

void AdamStep(float* params, const float* grads, size_t n, float lr, AdamState& state, const AdamConfig& config) {
  AdamStepTwoRates(params, grads, n, 1, 1, lr, lr, state, config);
}

void AdamStepTwoRates(float* params, const float* grads, size_t rows, size_t row_width, size_t head, float lr_head,
                      float lr_tail, AdamState& state, const AdamConfig& config) {
  const size_t n = rows * row_width;
  if (state.m.size() != n) state.Resize(n);
  ++state.step;
  const double bc1 = 1.0 - std::pow(double(config.beta1), double(state.step));
  const double bc2 = 1.0 - std::pow(double(config.beta2), double(state.step));
  const float step_head = static_cast<float>(lr_head / bc1);
  const float step_tail = static_cast<float>(lr_tail / bc1);
  const float inv_sqrt_bc2 = static_cast<float>(1.0 / std::sqrt(bc2));
  const float b1 = config.beta1, b2 = config.beta2, eps = config.eps;
  float* m = state.m.data();
  float* v = state.v.data();
  // One update per element: rows split across threads give the same bits for any thread
  // count. Head and tail are separate loops so that each vectorises (adam.cc is compiled
  // with -fno-math-errno: a vector sqrt).
  auto update = [=](size_t begin, size_t end, float step_size) {
    for (size_t i = begin; i < end; ++i) {
      const float g = grads[i];
      m[i] = b1 * m[i] + (1.f - b1) * g;
      v[i] = b2 * v[i] + (1.f - b2) * g * g;
      params[i] -= step_size * m[i] / (std::sqrt(v[i]) * inv_sqrt_bc2 + eps);
    }
  };
  const size_t grain = std::max<size_t>(1, 16384 / row_width);
  tbb::parallel_for(tbb::blocked_range<size_t>(0, rows, grain), [&](const tbb::blocked_range<size_t>& range) {
    if (head >= row_width) {  // one rate: the block is one contiguous run
      update(range.begin() * row_width, range.end() * row_width, step_head);
      return;
    }
    for (size_t r = range.begin(); r != range.end(); ++r) {
      update(r * row_width, r * row_width + head, step_head);
      update(r * row_width + head, (r + 1) * row_width, step_tail);
    }
  });
}

}  // namespace smokegs::splat
