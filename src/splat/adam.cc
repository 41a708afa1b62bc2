#include "smokegs/splat/adam.h"

#include <cmath>

namespace smokegs::splat {

void AdamStep(float* params, const float* grads, size_t n, float lr, AdamState& state, const AdamConfig& config) {
  AdamStepTwoRates(params, grads, 1, n, n, lr, lr, state, config);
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
  for (size_t r = 0; r < rows; ++r) {
    for (size_t j = 0; j < row_width; ++j) {
      const size_t i = r * row_width + j;
      const float g = grads[i];
      m[i] = b1 * m[i] + (1.f - b1) * g;
      v[i] = b2 * v[i] + (1.f - b2) * g * g;
      const float step_size = j < head ? step_head : step_tail;
      params[i] -= step_size * m[i] / (std::sqrt(v[i]) * inv_sqrt_bc2 + eps);
    }
  }
}

}  // namespace smokegs::splat
