// Adam (Kingma & Ba, with bias correction; torch.optim.Adam semantics) for one parameter
// group stored as a flat float array.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace smokegs::splat {

struct AdamConfig {
  float beta1 = 0.9f;
  float beta2 = 0.999f;
  float eps = 1e-15f;  // INRIA 3DGS
};

struct AdamState {
  std::vector<float> m, v;  // first / second moments, same length as the parameters
  int64_t step = 0;         // steps taken by this group
  void Resize(size_t n) {
    m.resize(n, 0.f);
    v.resize(n, 0.f);
  }
};

// One step: params -= lr * m_hat / (sqrt(v_hat) + eps). Resizes state to n if needed.
void AdamStep(float* params, const float* grads, size_t n, float lr, AdamState& state, const AdamConfig& config = {});

// The same update on an array of `rows` rows of `row_width` values where the first
// `head` values of each row use lr_head and the others lr_tail (SH DC vs higher SH: two
// torch parameter groups that always step together, so one step counter).
void AdamStepTwoRates(float* params, const float* grads, size_t rows, size_t row_width, size_t head, float lr_head,
                      float lr_tail, AdamState& state, const AdamConfig& config = {});

}  // namespace smokegs::splat
