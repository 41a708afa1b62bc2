// Counter-based random numbers and procedural noise for the scene synthesizer.
// Every random quantity is a pure function of (seed, counters), never of a stateful
// generator shared between threads, so renders are byte-identical for any thread count.
#pragma once

#include <cmath>
#include <cstdint>

#include <Eigen/Core>

namespace smokegs::synth {

// SplitMix64 finaliser: a bijective 64-bit mix with full avalanche.
inline uint64_t Mix64(uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

// Hash of a seed and up to four counters.
inline uint64_t Hash(uint64_t seed, uint64_t a, uint64_t b = 0, uint64_t c = 0, uint64_t d = 0) {
  uint64_t h = Mix64(seed ^ 0x51A3C0FFEEull);
  h = Mix64(h ^ a);
  h = Mix64(h ^ (b + 0x632BE59BD9B4E019ull));
  h = Mix64(h ^ (c + 0x8CB92BA72F3D8DD7ull));
  return Mix64(h ^ (d + 0xAEF17502108EF2D9ull));
}

// Uniform in [0, 1) with 24 bits (exactly representable as float).
inline float HashToUnit(uint64_t h) { return float(h >> 40) * (1.0f / 16777216.0f); }
inline double HashToUnitDouble(uint64_t h) { return double(h >> 11) * (1.0 / 9007199254740992.0); }

// Standard normal from one hash (Box-Muller on its two 32-bit halves).
inline float HashToNormal(uint64_t h) {
  const float u1 = (float((h >> 40) & 0xFFFFFF) + 0.5f) * (1.0f / 16777216.0f);
  const float u2 = float((h >> 8) & 0xFFFFFF) * (1.0f / 16777216.0f);
  return std::sqrt(-2.f * std::log(u1)) * std::cos(6.2831853f * u2);
}

// A deterministic stream for scene layout: draw i of stream (seed, tag).
class RandomStream {
 public:
  RandomStream(uint64_t seed, uint64_t tag) : seed_(seed), tag_(tag) {}
  double Uniform() { return HashToUnitDouble(Hash(seed_, tag_, counter_++)); }
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform(); }
  int UniformInt(int lo, int hi_inclusive) {
    return lo + int(Hash(seed_, tag_, counter_++) % uint64_t(hi_inclusive - lo + 1));
  }
  double Normal() { return double(HashToNormal(Hash(seed_, tag_, counter_++))); }

 private:
  uint64_t seed_, tag_, counter_ = 0;
};

inline float Fade(float t) { return t * t * t * (t * (t * 6.f - 15.f) + 10.f); }
inline float Lerp(float a, float b, float t) { return a + (b - a) * t; }
inline int FloorInt(float x) {
  const int i = int(x);
  return x < float(i) ? i - 1 : i;
}
inline float Smoothstep(float e0, float e1, float x) {
  float t = (x - e0) / (e1 - e0);
  t = t < 0.f ? 0.f : (t > 1.f ? 1.f : t);
  return t * t * (3.f - 2.f * t);
}

// Cheap lattice hash for noise (one mix; texture noise evaluates millions of these).
inline float LatticeValue2(uint64_t seed, int x, int y) {
  const uint64_t h =
      Mix64(seed ^ (uint64_t(uint32_t(x)) * 0x9E3779B97F4A7C15ull) ^ (uint64_t(uint32_t(y)) * 0xC2B2AE3D27D4EB4Full));
  return HashToUnit(h) * 2.f - 1.f;
}

// Value noise in [-1, 1] on the unit lattice, quintic interpolation.
inline float ValueNoise2(uint64_t seed, float x, float y) {
  const int ix = FloorInt(x), iy = FloorInt(y);
  const float fx = Fade(x - float(ix)), fy = Fade(y - float(iy));
  const float a = LatticeValue2(seed, ix, iy), b = LatticeValue2(seed, ix + 1, iy);
  const float c = LatticeValue2(seed, ix, iy + 1), d = LatticeValue2(seed, ix + 1, iy + 1);
  return Lerp(Lerp(a, b, fx), Lerp(c, d, fx), fy);
}

// Fractal sum of `octaves` value noises, frequency doubling, amplitude `gain`^k;
// normalised so the result stays in [-1, 1].
inline float Fbm2(uint64_t seed, float x, float y, int octaves, float gain = 0.5f) {
  float sum = 0.f, amp = 1.f, norm = 0.f;
  for (int k = 0; k < octaves; ++k) {
    sum += amp * ValueNoise2(seed + uint64_t(k) * 1013, x, y);
    norm += amp;
    amp *= gain;
    // Rotate-ish offset between octaves so lattice lines do not align.
    const float nx = 2.03f * x + 1.7f * y * 0.1f + 17.3f;
    const float ny = 2.03f * y - 1.7f * x * 0.1f + 5.9f;
    x = nx;
    y = ny;
  }
  return sum / norm;
}

// Periodic 3D value noise: the lattice wraps every `period` cells on each axis, so a
// grid sampled from it tiles seamlessly (the smoke field drifts by wrapping around).
inline float PeriodicValueNoise3(uint64_t seed, float x, float y, float z, int px, int py, int pz) {
  const int ix = FloorInt(x), iy = FloorInt(y), iz = FloorInt(z);
  const float fx = Fade(x - float(ix)), fy = Fade(y - float(iy)), fz = Fade(z - float(iz));
  auto wrap = [](int i, int p) { return ((i % p) + p) % p; };
  float v[8];
  for (int k = 0; k < 8; ++k) {
    const int cx = wrap(ix + (k & 1), px), cy = wrap(iy + ((k >> 1) & 1), py), cz = wrap(iz + ((k >> 2) & 1), pz);
    v[k] = HashToUnit(Hash(seed, uint64_t(cx), uint64_t(cy), uint64_t(cz))) * 2.f - 1.f;
  }
  const float x00 = Lerp(v[0], v[1], fx), x10 = Lerp(v[2], v[3], fx);
  const float x01 = Lerp(v[4], v[5], fx), x11 = Lerp(v[6], v[7], fx);
  return Lerp(Lerp(x00, x10, fy), Lerp(x01, x11, fy), fz);
}

}  // namespace smokegs::synth
