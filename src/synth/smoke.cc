#include "smokegs/synth/smoke.h"

#include <algorithm>
#include <cmath>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "smokegs/io/error.h"
#include "smokegs/synth/procedural.h"

namespace smokegs::synth {

using Eigen::Vector3f;

void SmokeParams::Check() const {
  auto require = [](bool ok, const char* what) {
    if (!ok) throw Error(std::string("invalid smoke parameter: ") + what);
  };
  require(std::isfinite(density) && density >= 0.f, "density must be >= 0");
  require(haze_extinction >= 0.f && layer_extinction >= 0.f && plume_extinction >= 0.f,
          "extinction coefficients must be >= 0");
  require(layer_height > 0.f, "layer_height must be > 0");
  require(noise_amount >= 0.f && noise_amount <= 3.f, "noise_amount must be in [0, 3]");
  require(noise_scale >= 0.15f && noise_scale <= 9.6f, "noise_scale must be in [0.15, 9.6] m");
  require(num_plumes >= 0 && num_plumes <= 16, "num_plumes must be in [0, 16]");
  require(plume_radius > 0.f, "plume_radius must be > 0");
  require(std::isfinite(drift_per_view) && drift_per_view >= 0.f, "drift_per_view must be >= 0");
  require(airlight_a.minCoeff() >= 0.f && airlight_b.minCoeff() >= 0.f, "airlight must be >= 0");
  require(airlight_variation >= 0.f, "airlight_variation must be >= 0");
  require(step > 0.005f, "step must be > 0.005 m");
  require(max_steps >= 4 && max_steps <= 4096, "max_steps must be in [4, 4096]");
}

nlohmann::ordered_json SmokeParams::ToJson() const {
  auto vec = [](const Vector3f& v) { return nlohmann::ordered_json{v.x(), v.y(), v.z()}; };
  return {{"density", density},
          {"haze_extinction", haze_extinction},
          {"layer_extinction", layer_extinction},
          {"layer_height", layer_height},
          {"noise_amount", noise_amount},
          {"noise_scale", noise_scale},
          {"num_plumes", num_plumes},
          {"plume_extinction", plume_extinction},
          {"plume_radius", plume_radius},
          {"drift_per_view", drift_per_view},
          {"airlight_a", vec(airlight_a)},
          {"airlight_b", vec(airlight_b)},
          {"airlight_variation", airlight_variation},
          {"step", step},
          {"max_steps", max_steps}};
}

void MarchedRay::Sample(float t, float* T, Vector3f* S) const {
  const int K = int(transmittance.size()) - 1;
  if (K <= 0 || ds <= 0.f) {
    *T = 1.f;
    *S = Vector3f::Zero();
    return;
  }
  float f = t / ds;
  f = std::clamp(f, 0.f, float(K));
  int k = std::min(int(f), K - 1);
  const float w = f - float(k);
  *T = transmittance[k] + w * (transmittance[k + 1] - transmittance[k]);
  *S = inscatter[k] + w * (inscatter[k + 1] - inscatter[k]);
}

SmokeField::SmokeField(const SmokeParams& params, const RoomScene& scene, uint64_t seed)
    : params_(params), room_height_(scene.room_max.z()), room_min_(scene.room_min), room_max_(scene.room_max) {
  params_.Check();
  RandomStream rng(seed, 2);
  const float wind_angle = float(rng.Uniform(-3.14159, 3.14159));
  wind_ = Vector3f(std::cos(wind_angle), std::sin(wind_angle), float(rng.Uniform(0.1, 0.35)));
  for (int k = 0; k < params_.num_plumes; ++k) {
    Plume p;
    // Plumes rise somewhere in the middle of the room, often near the table.
    p.source = {float(rng.Uniform(-2.2, 2.2)), float(rng.Uniform(-1.0, 2.5))};
    p.strength = float(rng.Uniform(0.6, 1.4));
    p.phase = float(rng.Uniform(0, 6.2832));
    p.sway = float(rng.Uniform(0.1, 0.35));
    plumes_.push_back(p);
  }
  // Periodic fBm on the grid: octave k has a lattice of base * 2^k cells per period.
  const uint64_t noise_seed = Mix64(seed ^ 0x5A0CEull);
  const int base_xy = std::max(1, int(std::lround(float(nx_) * spacing_ / params_.noise_scale)));
  const int base_z = std::max(1, int(std::lround(float(nz_) * spacing_ / params_.noise_scale)));
  const int octaves = 4;
  grid_.assign(size_t(nx_) * ny_ * nz_, 0.f);
  float amp = 1.f;
  for (int k = 0; k < octaves; ++k, amp *= 0.55f) {
    // Lattice values of this octave, then quintic interpolation onto the grid (the same
    // values PeriodicValueNoise3 would give, without re-hashing per voxel).
    const int pxy = base_xy << k, pz = base_z << k;
    std::vector<float> lattice(size_t(pxy) * pxy * pz);
    for (int z = 0; z < pz; ++z) {
      for (int y = 0; y < pxy; ++y) {
        for (int x = 0; x < pxy; ++x) {
          lattice[(size_t(z) * pxy + y) * pxy + x] =
              HashToUnit(Hash(noise_seed + uint64_t(k), uint64_t(x), uint64_t(y), uint64_t(z))) * 2.f - 1.f;
        }
      }
    }
    auto axis = [](int i, int period, int n, int* i0, int* i1, float* w) {
      const float g = float(i) * float(period) / float(n);
      const int f = FloorInt(g);
      *i0 = f % period;
      *i1 = (f + 1) % period;
      *w = Fade(g - float(f));
    };
    tbb::parallel_for(tbb::blocked_range<int>(0, nz_), [&](const tbb::blocked_range<int>& r) {
      for (int iz = r.begin(); iz != r.end(); ++iz) {
        int z0, z1;
        float wz;
        axis(iz, pz, nz_, &z0, &z1, &wz);
        for (int iy = 0; iy < ny_; ++iy) {
          int y0, y1;
          float wy;
          axis(iy, pxy, ny_, &y0, &y1, &wy);
          for (int ix = 0; ix < nx_; ++ix) {
            int x0, x1;
            float wx;
            axis(ix, pxy, nx_, &x0, &x1, &wx);
            auto at = [&](int X, int Y, int Z) { return lattice[(size_t(Z) * pxy + Y) * pxy + X]; };
            const float c00 = Lerp(at(x0, y0, z0), at(x1, y0, z0), wx);
            const float c10 = Lerp(at(x0, y1, z0), at(x1, y1, z0), wx);
            const float c01 = Lerp(at(x0, y0, z1), at(x1, y0, z1), wx);
            const float c11 = Lerp(at(x0, y1, z1), at(x1, y1, z1), wx);
            grid_[(size_t(iz) * ny_ + iy) * nx_ + ix] += amp * Lerp(Lerp(c00, c10, wy), Lerp(c01, c11, wy), wz);
          }
        }
      }
    });
  }
  double mean = 0, sq = 0;
  for (float v : grid_) mean += v;
  mean /= double(grid_.size());
  for (float v : grid_) sq += (v - mean) * (v - mean);
  const double stddev = std::sqrt(sq / double(grid_.size()));
  const float inv = stddev > 0 ? float(1.0 / stddev) : 1.f;
  for (float& v : grid_) v = (v - float(mean)) * inv;
}

float SmokeField::Noise(const Vector3f& x) const {
  const float gx = x.x() / spacing_, gy = x.y() / spacing_, gz = x.z() / spacing_;
  const int ix = FloorInt(gx), iy = FloorInt(gy), iz = FloorInt(gz);
  const float fx = gx - float(ix), fy = gy - float(iy), fz = gz - float(iz);
  // Grid sizes are powers of two: wrap with masks.
  const int x0 = ix & (nx_ - 1), x1 = (ix + 1) & (nx_ - 1);
  const int y0 = iy & (ny_ - 1), y1 = (iy + 1) & (ny_ - 1);
  const int z0 = iz & (nz_ - 1), z1 = (iz + 1) & (nz_ - 1);
  auto at = [&](int X, int Y, int Z) { return grid_[(size_t(Z) * ny_ + Y) * nx_ + X]; };
  const float c00 = Lerp(at(x0, y0, z0), at(x1, y0, z0), fx);
  const float c10 = Lerp(at(x0, y1, z0), at(x1, y1, z0), fx);
  const float c01 = Lerp(at(x0, y0, z1), at(x1, y0, z1), fx);
  const float c11 = Lerp(at(x0, y1, z1), at(x1, y1, z1), fx);
  return Lerp(Lerp(c00, c10, fy), Lerp(c01, c11, fy), fz);
}

float SmokeField::Extinction(const Vector3f& x, float time) const {
  if (params_.density <= 0.f) return 0.f;
  const float z = std::max(0.f, x.z());
  float sigma = params_.haze_extinction + params_.layer_extinction * std::exp(-z / params_.layer_height);
  const float spread = 1.f + 0.9f * z;
  for (const Plume& p : plumes_) {
    const float sway = p.sway * z;
    const float cx = p.source.x() + sway * std::sin(1.3f * z + p.phase + 0.35f * time);
    const float cy = p.source.y() + sway * std::cos(1.1f * z + 0.7f * p.phase + 0.3f * time);
    const float r = params_.plume_radius * spread;
    const float d2 = (x.x() - cx) * (x.x() - cx) + (x.y() - cy) * (x.y() - cy);
    if (d2 > 16.f * r * r) continue;  // exp(-16): negligible
    sigma += params_.plume_extinction * p.strength * std::exp(-d2 / (r * r)) / spread;
  }
  const Vector3f drifted = x - wind_ * (params_.drift_per_view * time);
  const float a = params_.noise_amount;
  const float m = std::exp(a * Noise(drifted) - 0.5f * a * a);
  return params_.density * sigma * m;
}

Vector3f SmokeField::Airlight(const Vector3f& x) const {
  const Vector3f q = 0.31f * x + Vector3f(3.7f, 1.9f, 0.6f);
  const float t = std::clamp(0.5f + 0.35f * params_.airlight_variation * Noise(q), 0.f, 1.f);
  const float lift = 0.88f + 0.18f * std::clamp(x.z() / room_height_, 0.f, 1.f);
  const float w = params_.airlight_variation > 0.f ? t : 0.5f;
  return (params_.airlight_a + (params_.airlight_b - params_.airlight_a) * w) * lift;
}

float BakedExtinction::Sample(const Vector3f& x) const {
  const Vector3f g = (x - origin) / spacing;
  const float gx = std::clamp(g.x(), 0.f, float(nx - 1) - 1e-3f);
  const float gy = std::clamp(g.y(), 0.f, float(ny - 1) - 1e-3f);
  const float gz = std::clamp(g.z(), 0.f, float(nz - 1) - 1e-3f);
  const int ix = int(gx), iy = int(gy), iz = int(gz);
  const float fx = gx - float(ix), fy = gy - float(iy), fz = gz - float(iz);
  const size_t sx = 1, sy = size_t(nx), sz = size_t(nx) * ny;
  const float* p = values.data() + size_t(iz) * sz + size_t(iy) * sy + size_t(ix);
  const float c00 = Lerp(p[0], p[sx], fx), c10 = Lerp(p[sy], p[sy + sx], fx);
  const float c01 = Lerp(p[sz], p[sz + sx], fx), c11 = Lerp(p[sz + sy], p[sz + sy + sx], fx);
  return Lerp(Lerp(c00, c10, fy), Lerp(c01, c11, fy), fz);
}

BakedExtinction SmokeField::Bake(float time, float spacing) const {
  BakedExtinction b;
  b.spacing = spacing;
  b.origin = room_min_ - Vector3f::Constant(spacing);
  const Vector3f extent = room_max_ - room_min_ + Vector3f::Constant(2.f * spacing);
  b.nx = int(std::ceil(extent.x() / spacing)) + 1;
  b.ny = int(std::ceil(extent.y() / spacing)) + 1;
  b.nz = int(std::ceil(extent.z() / spacing)) + 1;
  b.values.resize(size_t(b.nx) * b.ny * b.nz);
  tbb::parallel_for(tbb::blocked_range<int>(0, b.nz), [&](const tbb::blocked_range<int>& r) {
    for (int iz = r.begin(); iz != r.end(); ++iz) {
      for (int iy = 0; iy < b.ny; ++iy) {
        for (int ix = 0; ix < b.nx; ++ix) {
          const Vector3f x = b.origin + spacing * Vector3f(float(ix), float(iy), float(iz));
          b.values[(size_t(iz) * b.ny + iy) * b.nx + ix] = Extinction(x, time);
        }
      }
    }
  });
  return b;
}

BakedExtinction SmokeField::MeanBake(const std::vector<float>& times, float spacing) const {
  if (times.empty()) throw Error("MeanBake needs at least one time");
  BakedExtinction mean = Bake(times[0], spacing);
  for (size_t k = 1; k < times.size(); ++k) {
    const BakedExtinction b = Bake(times[k], spacing);
    for (size_t i = 0; i < mean.values.size(); ++i) mean.values[i] += b.values[i];
  }
  const float inv = 1.f / float(times.size());
  for (float& v : mean.values) v *= inv;
  return mean;
}

void SmokeField::March(const Vector3f& origin, const Vector3f& direction, float tmax, float time, float jitter,
                       MarchedRay* out, const BakedExtinction* baked) const {
  const int K = std::clamp(int(std::ceil(tmax / params_.step)), 1, params_.max_steps);
  out->ds = tmax > 0.f ? tmax / float(K) : 0.f;
  out->transmittance.resize(size_t(K) + 1);
  out->inscatter.resize(size_t(K) + 1);
  float T = 1.f;
  Vector3f S = Vector3f::Zero();
  out->transmittance[0] = T;
  out->inscatter[0] = S;
  for (int k = 0; k < K; ++k) {
    const Vector3f x = origin + ((float(k) + jitter) * out->ds) * direction;
    const float sigma = baked ? baked->Sample(x) : Extinction(x, time);
    const float step_T = std::exp(-sigma * out->ds);
    if (sigma > 0.f) S += (T * (1.f - step_T)) * Airlight(x);
    T *= step_T;
    out->transmittance[size_t(k) + 1] = T;
    out->inscatter[size_t(k) + 1] = S;
  }
}

nlohmann::ordered_json SmokeField::ToJson() const {
  nlohmann::ordered_json j = params_.ToJson();
  j["wind_per_capture"] = {wind_.x() * params_.drift_per_view, wind_.y() * params_.drift_per_view,
                           wind_.z() * params_.drift_per_view};
  j["plumes"] = nlohmann::ordered_json::array();
  for (const Plume& p : plumes_) {
    j["plumes"].push_back(
        {{"source", {p.source.x(), p.source.y()}}, {"strength", p.strength}, {"phase", p.phase}, {"sway", p.sway}});
  }
  j["noise_grid"] = {{"size", {nx_, ny_, nz_}}, {"spacing", spacing_}, {"octaves", 4}};
  j["model"] = "single scattering, emission-absorption: L = T J + sum T_k (1 - exp(-sigma_k ds)) A_k";
  return j;
}

}  // namespace smokegs::synth
