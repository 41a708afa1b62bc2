// Heterogeneous smoke: extinction field sigma(x, time) = density * (haze + floor layer
// + plumes) * m(x - drift(time)), with m a log-normal fractal-noise modulation, and a
// spatially varying airlight (the radiance of lit smoke, linear RGB). The field drifts
// between captures (time = capture index), so every view sees a slightly different
// smoke state. Single-scattering emission-absorption model along camera rays:
//   L = T(d) J + integral_0^d T(s) sigma(s) A(s) ds,   T(s) = exp(-integral_0^s sigma).
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "smokegs/synth/room_scene.h"

namespace smokegs::synth {

struct SmokeParams {
  float density = 1.f;             // multiplier of every extinction term (0 = no smoke)
  float haze_extinction = 0.04f;   // 1/m everywhere
  float layer_extinction = 0.13f;  // 1/m at the floor
  float layer_height = 0.6f;       // e-folding height of the floor layer, m
  float noise_amount = 0.7f;       // std of log m (heterogeneity)
  float noise_scale = 1.2f;        // m, largest noise octave
  int num_plumes = 3;
  float plume_extinction = 0.25f;                   // 1/m on a plume's axis at the floor
  float plume_radius = 0.25f;                       // m at the floor; grows with height
  float drift_per_view = 0.06f;                     // m the field moves between consecutive captures
  Eigen::Vector3f airlight_a{0.78f, 0.76f, 0.72f};  // linear radiance of lit smoke
  Eigen::Vector3f airlight_b{0.55f, 0.62f, 0.78f};
  float airlight_variation = 1.f;  // 0 = uniform airlight (airlight_a/b average)
  float step = 0.12f;              // ray-marching step, m
  int max_steps = 128;

  void Check() const;  // throws Error on invalid values
  nlohmann::ordered_json ToJson() const;
};

// Cumulative transmittance and in-scattered radiance at the nodes s_k = k * ds of a
// marched ray (k = 0..K); Sample() interpolates at any distance in [0, K ds].
struct MarchedRay {
  float ds = 0.f;
  std::vector<float> transmittance;        // K + 1
  std::vector<Eigen::Vector3f> inscatter;  // K + 1, linear RGB

  void Sample(float t, float* T, Eigen::Vector3f* S) const;
};

// Extinction of one smoke state baked on a regular grid over the room (trilinear
// lookups): much cheaper per ray-march step than the analytic field when a view has
// many more march steps than the grid has voxels.
struct BakedExtinction {
  Eigen::Vector3f origin = Eigen::Vector3f::Zero();
  float spacing = 0.08f;
  int nx = 0, ny = 0, nz = 0;
  std::vector<float> values;

  float Sample(const Eigen::Vector3f& x) const;
  size_t num_voxels() const { return values.size(); }
};

class SmokeField {
 public:
  SmokeField(const SmokeParams& params, const RoomScene& scene, uint64_t seed);

  float Extinction(const Eigen::Vector3f& x, float time) const;  // 1/m
  Eigen::Vector3f Airlight(const Eigen::Vector3f& x) const;      // linear RGB

  // Marches the unit ray o + s d, s in [0, tmax], at capture `time`; `jitter` in [0,1)
  // offsets the samples inside each step (decorrelates banding between pixels).
  // With `baked` (from Bake(time)), extinction comes from the grid.
  void March(const Eigen::Vector3f& origin, const Eigen::Vector3f& direction, float tmax, float time, float jitter,
             MarchedRay* out, const BakedExtinction* baked = nullptr) const;

  // The extinction at `time` on a grid of `spacing` over the room (parallel, deterministic).
  BakedExtinction Bake(float time, float spacing = 0.08f) const;
  // The mean of Bake(t) over `times`: the static smoke a model without drift can recover.
  BakedExtinction MeanBake(const std::vector<float>& times, float spacing) const;

  const SmokeParams& params() const { return params_; }
  nlohmann::ordered_json ToJson() const;  // params + plumes + wind

 private:
  float Noise(const Eigen::Vector3f& x) const;  // periodic fBm, zero mean, unit std

  struct Plume {
    Eigen::Vector2f source;
    float strength;  // relative
    float phase;
    float sway;  // m
  };
  SmokeParams params_;
  float room_height_;
  Eigen::Vector3f room_min_, room_max_;
  Eigen::Vector3f wind_;  // unit-ish drift direction per capture (scaled by drift_per_view)
  std::vector<Plume> plumes_;
  // Periodic noise grid.
  int nx_ = 128, ny_ = 128, nz_ = 64;
  float spacing_ = 0.075f;
  std::vector<float> grid_;
};

}  // namespace smokegs::synth
