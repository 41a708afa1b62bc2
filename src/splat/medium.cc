#include "smokegs/splat/medium.h"

#include <tbb/parallel_for.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <type_traits>

#include "smokegs/io/binary_io.h"
#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/image.h"

namespace smokegs::splat {
namespace {

// Running sums for a Pearson correlation.
struct PearsonSums {
  size_t count = 0;
  double sx = 0, sy = 0, sxx = 0, syy = 0, sxy = 0;
  void Add(double x, double y) {
    ++count;
    sx += x;
    sy += y;
    sxx += x * x;
    syy += y * y;
    sxy += x * y;
  }
  double MeanX() const { return count ? sx / double(count) : 0.0; }
  double MeanY() const { return count ? sy / double(count) : 0.0; }
  // 0 when either side is constant.
  double Correlation() const {
    if (count == 0) return 0.0;
    const double n = double(count), mx = sx / n, my = sy / n;
    const double vx = sxx / n - mx * mx, vy = syy / n - my * my;
    return vx > 0 && vy > 0 ? (sxy / n - mx * my) / std::sqrt(vx * vy) : 0.0;
  }
};

// Version 1: one airlight. Version 2 (written only with an airlight field) appends the
// field's size and values after the density grid.
constexpr char kMagic[8] = {'S', 'G', 'S', 'M', 'E', 'D', 'M', '1'};
constexpr char kMagicField[8] = {'S', 'G', 'S', 'M', 'E', 'D', 'M', '2'};
// The backward's d_sigma scatter runs in at most this many bands of lattice rows (one G^3
// buffer each, reduced in order): the split depends on the image size only, so the sums do
// not depend on the thread count, and the buffers stay few at any resolution.
constexpr int kMaxBands = 16;

float Softplus(float x) { return x > 20.f ? x : std::log1p(std::exp(x)); }
float Sigmoid(float x) { return 1.f / (1.f + std::exp(-x)); }

// The pixel lattice of marched rays: ray (a, b) passes through pixel (a s, b s)'s centre;
// one more ray than needed per side, so every pixel has four around it.
struct Lattice {
  int stride = 1, nx = 0, ny = 0, samples = 1;
  float z_far = 1, dz = 1;
  size_t num_rays() const { return size_t(nx) * ny; }
  int row() const { return samples + 1; }
};

struct Ray {
  float origin[3];
  float dir[3];  // world direction of unit camera z
  float length;  // |dir|
};

void CameraCentre(const Camera& c, float out[3]) {
  for (int i = 0; i < 3; ++i) out[i] = -(c.R[0 + i] * c.t[0] + c.R[3 + i] * c.t[1] + c.R[6 + i] * c.t[2]);
}

Ray PixelRay(const Camera& c, float u, float v) {
  Ray r;
  CameraCentre(c, r.origin);
  const float dc[3] = {(u - c.cx) / c.fx, (v - c.cy) / c.fy, 1.f};
  for (int i = 0; i < 3; ++i) r.dir[i] = c.R[0 + i] * dc[0] + c.R[3 + i] * dc[1] + c.R[6 + i] * dc[2];
  r.length = std::sqrt(r.dir[0] * r.dir[0] + r.dir[1] * r.dir[1] + r.dir[2] * r.dir[2]);
  return r;
}

Lattice MakeLattice(const Camera& c, const MediumGrid& g, const MediumOptions& o) {
  Lattice l;
  l.stride = o.lattice_stride;
  l.nx = (c.width - 1) / l.stride + 2;
  l.ny = (c.height - 1) / l.stride + 2;
  l.samples = o.ray_samples;
  // March to the box's far side in camera z (nothing beyond it is smoke).
  float z_far = 0;
  for (int corner = 0; corner < 8; ++corner) {
    float x[3];
    for (int i = 0; i < 3; ++i) x[i] = g.origin[i] + ((corner >> i) & 1 ? g.extent[i] : 0.f);
    z_far = std::max(z_far, c.R[6] * x[0] + c.R[7] * x[1] + c.R[8] * x[2] + c.t[2]);
  }
  l.z_far = std::max(z_far, 1e-6f);
  l.dz = l.z_far / l.samples;
  return l;
}

// A ray in the density grid's node coordinates (node i at coordinate i along each axis):
// the point at camera depth z is base + z * slope, so marching adds instead of divides.
struct GridRay {
  float base[3], slope[3];
};
GridRay ToGrid(const MediumGrid& g, const Ray& r) {
  GridRay q;
  for (int a = 0; a < 3; ++a) {
    const float scale = float(g.size - 1) / g.extent[a];
    q.base[a] = (r.origin[a] - g.origin[a]) * scale;
    q.slope[a] = r.dir[a] * scale;
  }
  return q;
}

// Trilinear lookup of the node field at grid coordinate p: corner indices and weights.
// Returns false outside the box.
__attribute__((always_inline)) inline bool Corners(const MediumGrid& g, const float p[3], int idx[8], float w[8]) {
  const int n = g.size;
  int i0[3];
  float f[3];
  for (int a = 0; a < 3; ++a) {
    if (!(p[a] >= 0.f && p[a] <= float(n - 1))) return false;
    i0[a] = std::min(int(p[a]), n - 2);
    f[a] = p[a] - float(i0[a]);
  }
  const int base = (i0[2] * n + i0[1]) * n + i0[0];
  const float wx[2] = {1 - f[0], f[0]}, wy[2] = {1 - f[1], f[1]}, wz[2] = {1 - f[2], f[2]};
  for (int k = 0; k < 8; ++k) {
    const int dx = k & 1, dy = (k >> 1) & 1, dz = (k >> 2) & 1;
    idx[k] = base + (dz * n + dy) * n + dx;
    w[k] = wx[dx] * wy[dy] * wz[dz];
  }
  return true;
}

// The airlight field at the midpoint of a pixel's ray to depth z (clamped into the box; no
// gradient across the clamp): its 8 nodes, their weights and (kSlope) the weights'
// derivatives in z.
struct FieldLookup {
  int idx[8];
  float w[8], dw_dz[8];
};
template <bool kSlope = false>
FieldLookup FieldAt(const MediumGrid& g, const Ray& r, float z) {
  FieldLookup q;
  const int n = g.airlight_field_size;
  int i0[3];
  float f[3], df[3];
  for (int a = 0; a < 3; ++a) {
    const float scale = float(n - 1) / g.extent[a];
    const float p = (r.origin[a] + 0.5f * z * r.dir[a] - g.origin[a]) * scale;
    const float clamped = std::min(std::max(0.f, p), float(n - 1));  // NaN (0 * inf of a degenerate box) -> 0
    i0[a] = std::min(int(clamped), n - 2);
    f[a] = clamped - float(i0[a]);
    if (kSlope) df[a] = p > 0.f && p < float(n - 1) ? 0.5f * r.dir[a] * scale : 0.f;
  }
  for (int k = 0; k < 8; ++k) {
    const int d[3] = {k & 1, (k >> 1) & 1, (k >> 2) & 1};
    float w[3];
    for (int a = 0; a < 3; ++a) w[a] = d[a] ? f[a] : 1 - f[a];
    q.idx[k] = ((i0[2] + d[2]) * n + (i0[1] + d[1])) * n + (i0[0] + d[0]);
    q.w[k] = w[0] * w[1] * w[2];
    if (kSlope) {
      float dw[3];
      for (int a = 0; a < 3; ++a) dw[a] = d[a] ? df[a] : -df[a];
      q.dw_dz[k] = dw[0] * w[1] * w[2] + w[0] * dw[1] * w[2] + w[0] * w[1] * dw[2];
    }
  }
  return q;
}

// The airlight's multipliers exp(f) at a field lookup.
void FieldMultipliers(const MediumGrid& g, const FieldLookup& q, float m[3]) {
  float f[3] = {0, 0, 0};
  for (int k = 0; k < 8; ++k) {
    const float* node = &g.airlight_field[size_t(q.idx[k]) * 3];
    for (int c = 0; c < 3; ++c) f[c] += q.w[k] * node[c];
  }
  for (int c = 0; c < 3; ++c) m[c] = std::exp(f[c]);
}

// Cumulative optical depth at z = k dz for k = 0..samples (midpoint rule), marched for the
// first `needed` samples only; the entries past them repeat the last (no pixel reads them
// with a nonzero weight).
void MarchRay(const Ray& r, const Lattice& l, const MediumGrid& g, const float* sigma, int needed, float* table) {
  double cum = 0;
  table[0] = 0;
  const float step = l.dz * r.length;
  const GridRay q = ToGrid(g, r);
  for (int k = 0; k < needed; ++k) {
    const float s = (float(k) + 0.5f) * l.dz;
    const float p[3] = {q.base[0] + s * q.slope[0], q.base[1] + s * q.slope[1], q.base[2] + s * q.slope[2]};
    int idx[8];
    float w[8];
    float value = 0;
    if (Corners(g, p, idx, w)) {
      for (int c = 0; c < 8; ++c) value += w[c] * sigma[idx[c]];
    }
    cum += double(value) * step;
    table[k + 1] = float(cum);
  }
  for (int k = needed; k < l.samples; ++k) table[k + 1] = table[needed];
}

Ray LatticeRay(const Camera& c, const Lattice& l, int a, int b) {
  return PixelRay(c, float(a * l.stride) + 0.5f, float(b * l.stride) + 0.5f);
}

// A pixel's place in the lattice and the depth table.
struct PixelLookup {
  size_t rays[4];
  float w[4];
  int k = 0;
  float f = 0;
  bool inside = false;  // z < z_far: the optical depth still grows with z
};

// Depth z's segment of a table: entries k, k + 1 and the fraction f between them.
void DepthSegment(const Lattice& l, float z, int& k, float& f) {
  const float q = std::min(z, l.z_far) / l.dz;
  k = std::min(int(q), l.samples - 1);
  f = q - float(k);
}

// The four rays around lattice cell (a, b) at fractions (fa, fb), and depth z's table segment.
void FillLookup(const Lattice& l, int a, int b, float fa, float fb, float z, PixelLookup& p) {
  p.rays[0] = size_t(b) * l.nx + a;
  p.rays[1] = p.rays[0] + 1;
  p.rays[2] = p.rays[0] + l.nx;
  p.rays[3] = p.rays[2] + 1;
  p.w[0] = (1 - fa) * (1 - fb);
  p.w[1] = fa * (1 - fb);
  p.w[2] = (1 - fa) * fb;
  p.w[3] = fa * fb;
  DepthSegment(l, z, p.k, p.f);
  p.inside = z < l.z_far;
}

__attribute__((always_inline)) inline PixelLookup Lookup(const Lattice& l, int x, int y, float z) {
  PixelLookup p;
  const int a = x / l.stride, b = y / l.stride;
  FillLookup(l, a, b, float(x - a * l.stride) / l.stride, float(y - b * l.stride) / l.stride, z, p);
  return p;
}

// The optical depth at a lookup (bilinear across its rays, linear in depth), and the
// table's slope there (per depth step: divide by dz).
float OpticalDepthAt(const Lattice& l, const PixelLookup& p, const std::vector<float>& table) {
  float od = 0;
  for (int r = 0; r < 4; ++r) {
    const float* t = &table[p.rays[r] * l.row()];
    od += p.w[r] * (t[p.k] + p.f * (t[p.k + 1] - t[p.k]));
  }
  return od;
}
float TableSlope(const Lattice& l, const PixelLookup& p, const std::vector<float>& table) {
  float slope = 0;
  for (int r = 0; r < 4; ++r) {
    const float* t = &table[p.rays[r] * l.row()];
    slope += p.w[r] * (t[p.k + 1] - t[p.k]);
  }
  return slope;
}

bool HitDepth(float z) { return z > 0 && std::isfinite(z); }

// Samples each ray's table needs: up to the deepest pixel that reads it with a nonzero
// weight (most rays end at a surface well before the box's far side). The per-pixel need
// is computed once, then each ray takes the maximum over the pixels around it.
void SamplesNeeded(const Lattice& l, const float* depth, int width, int height, std::vector<int>& pixel_needed,
                   std::vector<int>& needed) {
  pixel_needed.resize(size_t(width) * height);
  tbb::parallel_for(0, height, [&](int y) {
    for (int x = 0; x < width; ++x) {
      const size_t i = size_t(y) * width + x;
      int k = -1;
      float f;
      if (HitDepth(depth[i])) DepthSegment(l, depth[i], k, f);
      pixel_needed[i] = k + 1;
    }
  });
  needed.resize(l.num_rays());
  const int s = l.stride;
  tbb::parallel_for(0, l.ny, [&](int b) {
    for (int a = 0; a < l.nx; ++a) {
      int most = 0;
      for (int y = std::max(0, (b - 1) * s + 1); y <= std::min(height - 1, (b + 1) * s - 1); ++y) {
        const int* row = &pixel_needed[size_t(y) * width];
        for (int x = std::max(0, (a - 1) * s + 1); x <= std::min(width - 1, (a + 1) * s - 1); ++x) {
          most = std::max(most, row[x]);
        }
      }
      needed[size_t(b) * l.nx + a] = most;
    }
  });
}

// Per-axis upsampling of the drift grid (D nodes) to the density grid's G nodes.
struct AxisMap {
  std::vector<int> i0;
  std::vector<float> f;
};
AxisMap UpsampleAxis(int g, int d) {
  AxisMap m;
  for (int i = 0; i < g; ++i) {
    const float p = d > 1 ? float(i) * float(d - 1) / float(g - 1) : 0.f;
    const int i0 = d > 1 ? std::min(int(p), d - 2) : 0;
    m.i0.push_back(i0);
    m.f.push_back(d > 1 ? p - float(i0) : 0.f);
  }
  return m;
}

// Calls visit(node, drift index, weight) for the (up to) 8 drift nodes of each density node.
template <typename Visit>
void ForEachDriftWeight(int g, int d, Visit&& visit) {
  const AxisMap m = UpsampleAxis(g, d);
  const int step = d > 1 ? 1 : 0;
  for (int z = 0; z < g; ++z) {
    for (int y = 0; y < g; ++y) {
      for (int x = 0; x < g; ++x) {
        const size_t node = (size_t(z) * g + y) * g + x;
        for (int k = 0; k < 8; ++k) {
          const int dx = k & 1, dy = (k >> 1) & 1, dz = (k >> 2) & 1;
          const float w = (dx ? m.f[x] : 1 - m.f[x]) * (dy ? m.f[y] : 1 - m.f[y]) * (dz ? m.f[z] : 1 - m.f[z]);
          if (w == 0.f) continue;
          const size_t j = (size_t(m.i0[z] + dz * step) * d + (m.i0[y] + dy * step)) * d + (m.i0[x] + dx * step);
          visit(node, j, w);
        }
      }
    }
  }
}

float Exposure(const MediumView& v) { return std::exp(v.log_exposure); }

// The composite in radiance (MediumOptions::linearize = g): the clean render's values are
// decoded (x^g, 0 below 0), the smoke added, and the sum encoded back (^(1/g)); below
// kMinRadiance the encoding is held flat (its slope is infinite at 0).
constexpr float kMinRadiance = 1e-6f;
float Decode(float encoded, float g) { return encoded > 0.f ? std::pow(encoded, g) : 0.f; }
float DecodeSlope(float encoded, float g) { return encoded > 0.f ? g * std::pow(encoded, g - 1.f) : 0.f; }

// A point's place in the lattice (continuous image coordinates u, v: the per-Gaussian form
// reads each Gaussian's projected centre) with the weights' derivatives. Outside the
// lattice the point is clamped to its border (no gradient across the clamp).
struct PointLookup : PixelLookup {
  float dw_du[4], dw_dv[4];
};

PointLookup LookupPoint(const Lattice& l, float u, float v, float z) {
  PointLookup p;
  const float s = float(l.stride);
  float qa = (u - 0.5f) / s, qb = (v - 0.5f) / s;
  const float ga = (qa > 0.f && qa < float(l.nx - 1)) ? 1.f / s : 0.f;
  const float gb = (qb > 0.f && qb < float(l.ny - 1)) ? 1.f / s : 0.f;
  qa = std::clamp(qa, 0.f, float(l.nx - 1));
  qb = std::clamp(qb, 0.f, float(l.ny - 1));
  const int a = std::min(int(qa), l.nx - 2), b = std::min(int(qb), l.ny - 2);
  const float fa = qa - float(a), fb = qb - float(b);
  FillLookup(l, a, b, fa, fb, std::max(z, 0.f), p);
  p.dw_du[0] = -(1 - fb) * ga, p.dw_du[1] = (1 - fb) * ga, p.dw_du[2] = -fb * ga, p.dw_du[3] = fb * ga;
  p.dw_dv[0] = -(1 - fa) * gb, p.dw_dv[1] = -fa * gb, p.dw_dv[2] = (1 - fa) * gb, p.dw_dv[3] = fa * gb;
  return p;
}

// The optical depth at a point lookup, and its derivatives in u, v and z.
struct PointOpticalDepth {
  float od = 0, d_u = 0, d_v = 0, d_z = 0;
};
PointOpticalDepth InterpolatePoint(const Lattice& l, const PointLookup& p, const std::vector<float>& table) {
  PointOpticalDepth r;
  r.od = OpticalDepthAt(l, p, table);
  for (int q = 0; q < 4; ++q) {
    const float* t = &table[p.rays[q] * l.row()];
    const float value = t[p.k] + p.f * (t[p.k + 1] - t[p.k]);
    r.d_u += p.dw_du[q] * value;
    r.d_v += p.dw_dv[q] * value;
  }
  r.d_z = p.inside ? TableSlope(l, p, table) / l.dz : 0.f;
  return r;
}

// A pixel's optical depth to the box's far side (the last table entry of its four rays).
float FarOpticalDepth(const Lattice& l, int x, int y, const std::vector<float>& table) {
  const PixelLookup p = Lookup(l, x, y, 0.f);
  float od = 0;
  for (int r = 0; r < 4; ++r) od += p.w[r] * table[p.rays[r] * l.row() + l.samples];
  return od;
}

void MarchTables(const Camera& camera, const Lattice& l, const MediumGrid& g, const float* depth, MediumWorkspace& ws) {
  ws.table.resize(l.num_rays() * l.row());
  if (depth) SamplesNeeded(l, depth, camera.width, camera.height, ws.pixel_needed, ws.ray_needed);
  tbb::parallel_for(0, l.ny, [&](int b) {
    for (int a = 0; a < l.nx; ++a) {
      const size_t ray = size_t(b) * l.nx + a;
      const int needed = depth ? ws.ray_needed[ray] : l.samples;
      MarchRay(LatticeRay(camera, l, a, b), l, g, ws.sigma.data(), needed, &ws.table[ray * l.row()]);
    }
  });
}

// dL/d table from the pixels (overwrites d_table): each lattice ray gathers from the pixels
// around it (fixed order) their dL/d(optical depth at their depth) and, if given, dL/d(optical
// depth to the far side). A pixel's weight for a ray is its bilinear weight (FillLookup's);
// its depth segment is computed once per pixel.
void GatherPixelTableGrads(const Camera& camera, const Lattice& l, const float* depth, const std::vector<float>& d_od,
                           const float* d_far_od, MediumWorkspace& ws) {
  const int width = camera.width, height = camera.height, s = l.stride;
  ws.pixel_segment.resize(size_t(width) * height);
  tbb::parallel_for(0, height, [&](int y) {
    for (int x = 0; x < width; ++x) {
      const size_t i = size_t(y) * width + x;
      MediumWorkspace::PixelSegment& seg = ws.pixel_segment[i];
      seg = {0, 0.f};
      if (d_od[i] != 0.f) DepthSegment(l, depth[i], seg.k, seg.f);
    }
  });
  // The weight of pixel coordinate x for the ray at a * s (zero outside its window).
  const auto axis_weight = [s](int x, int a) {
    const int cell = x / s;
    const float f = float(x - cell * s) / s;
    return cell == a ? 1 - f : f;
  };
  ws.d_table.resize(l.num_rays() * l.row());
  tbb::parallel_for(0, l.ny, [&](int b) {
    for (int a = 0; a < l.nx; ++a) {
      const size_t ray = size_t(b) * l.nx + a;
      float* dt = &ws.d_table[ray * l.row()];
      std::fill(dt, dt + l.row(), 0.f);
      for (int y = std::max(0, (b - 1) * s + 1); y <= std::min(height - 1, (b + 1) * s - 1); ++y) {
        const float wy = axis_weight(y, b);
        for (int x = std::max(0, (a - 1) * s + 1); x <= std::min(width - 1, (a + 1) * s - 1); ++x) {
          const size_t i = size_t(y) * width + x;
          const float g_far = d_far_od ? d_far_od[i] : 0.f;
          if (d_od[i] == 0.f && g_far == 0.f) continue;
          const float w = axis_weight(x, a) * wy;
          if (d_od[i] != 0.f) {
            const MediumWorkspace::PixelSegment& seg = ws.pixel_segment[i];
            const float g_r = d_od[i] * w;
            dt[seg.k] += g_r * (1 - seg.f);
            dt[seg.k + 1] += g_r * seg.f;
          }
          dt[l.samples] += g_far * w;
        }
      }
    }
  });
}

// dL/d table -> through each ray's cumulative sum to its samples, then to the node
// densities (fixed bands of lattice rows), the softplus arguments, raw and drift.
void TableToMediumGrads(const Camera& camera, const Lattice& l, const MediumGrid& g, const MediumView& v,
                        MediumWorkspace& ws, MediumGrads& grads) {
  const size_t nodes = g.num_nodes();
  const int bands = std::min(kMaxBands, l.ny);
  const int band_rows = (l.ny + bands - 1) / bands;
  ws.d_sigma_bands.resize(size_t(bands) * nodes);
  tbb::parallel_for(0, bands, [&](int band) {
    double* d_sigma = &ws.d_sigma_bands[size_t(band) * nodes];
    std::fill(d_sigma, d_sigma + nodes, 0.0);
    for (int b = band * band_rows; b < std::min(l.ny, (band + 1) * band_rows); ++b) {
      for (int a = 0; a < l.nx; ++a) {
        const float* dt = &ws.d_table[(size_t(b) * l.nx + a) * l.row()];
        const Ray r = LatticeRay(camera, l, a, b);
        const GridRay q = ToGrid(g, r);
        const double step = double(l.dz) * r.length;
        double tail = 0;  // sum of dt[k + 1 ..]: every later table entry includes sample k
        for (int k = l.samples - 1; k >= 0; --k) {
          tail += dt[k + 1];
          if (tail == 0) continue;
          const float sk = (float(k) + 0.5f) * l.dz;
          const float p[3] = {q.base[0] + sk * q.slope[0], q.base[1] + sk * q.slope[1], q.base[2] + sk * q.slope[2]};
          int idx[8];
          float w[8];
          if (!Corners(g, p, idx, w)) continue;
          const double d_sample = tail * step;
          for (int c = 0; c < 8; ++c) d_sigma[idx[c]] += d_sample * w[c];
        }
      }
    }
  });
  grads.raw.assign(nodes, 0.0);
  tbb::parallel_for(size_t(0), nodes, [&](size_t n) {
    double sum = 0;
    for (int band = 0; band < bands; ++band) sum += ws.d_sigma_bands[size_t(band) * nodes + n];
    grads.raw[n] = sum * g.scale * Sigmoid(ws.pre[n]);
  });
  grads.drift.assign(v.drift.size(), 0.0);
  if (!v.drift.empty()) {
    ForEachDriftWeight(g.size, v.drift_size,
                       [&](size_t node, size_t j, float w) { grads.drift[j] += grads.raw[node] * w; });
  }
}

// weight * mean(values^2); adds its gradient to d_values.
double MeanSquarePenalty(const std::vector<float>& values, float weight, std::vector<double>& d_values) {
  if (weight <= 0 || values.empty()) return 0;
  const double scale = weight / double(values.size());
  double sum = 0;
  for (size_t i = 0; i < values.size(); ++i) {
    sum += double(values[i]) * values[i];
    d_values[i] += 2 * scale * values[i];
  }
  return sum * scale;
}

// The per-Gaussian form's blended colour c tau + A e (1 - tau), written into the splats.
void SetSmokyColours(const MediumWorkspace& ws, const float air[3], RasterContext& ctx) {
  tbb::parallel_for(size_t(0), ctx.num_visible, [&](size_t r) {
    const uint32_t i = ctx.sorted[r];
    const float tau = ws.tau[i];
    const float* c = &ws.clean_colours[size_t(i) * 3];
    Splat& s = ctx.splats[i];
    s.r = c[0] * tau + air[0] * (1 - tau);
    s.g = c[1] * tau + air[1] * (1 - tau);
    s.b = c[2] * tau + air[2] * (1 - tau);
  });
}
void SetCleanColours(const MediumWorkspace& ws, RasterContext& ctx) {
  tbb::parallel_for(size_t(0), ctx.num_visible, [&](size_t r) {
    const uint32_t i = ctx.sorted[r];
    const float* c = &ws.clean_colours[size_t(i) * 3];
    Splat& s = ctx.splats[i];
    s.r = c[0], s.g = c[1], s.b = c[2];
  });
}

}  // namespace

void MediumOptions::Check() const {
  if (grid_size < 2 || grid_size > 256) throw Error("--Medium.grid_size must be in [2, 256]");
  if (drift_size < 0 || drift_size > 32) throw Error("--Medium.drift_size must be in [0, 32]");
  if (ray_samples < 1 || ray_samples > 4096) throw Error("--Medium.ray_samples must be in [1, 4096]");
  if (lattice_stride < 1 || lattice_stride > 64) throw Error("--Medium.lattice_stride must be in [1, 64]");
  if (!(init_optical_depth > 0 && init_optical_depth < 50))
    throw Error("--Medium.init_optical_depth must be in (0, 50)");
  if (!(init_airlight >= 0 && init_airlight <= 1)) throw Error("--Medium.init_airlight must be in [0, 1]");
  if (!(linearize >= 1 && linearize <= 4)) {
    throw Error("--Medium.linearize must be in [1, 4] (1: composite the encoded values, 2.2: sRGB-like)");
  }
  if (per_gaussian && linearize != 1.f) {
    throw Error("--Medium.per_gaussian 1 composites in the encoded values: it needs --Medium.linearize 1");
  }
  if (!(box_padding >= 0 && box_padding <= 10)) throw Error("--Medium.box_padding must be in [0, 10]");
  for (float lr : {lr_density, lr_drift, lr_airlight, lr_exposure}) {
    if (!(lr >= 0 && std::isfinite(lr))) throw Error("--Medium.lr_* must be >= 0");
  }
  if (!(opacity_entropy_weight >= 0)) throw Error("--Medium.opacity_entropy_weight must be >= 0");
  if (!(clean_prior_weight >= 0)) throw Error("--Medium.clean_prior_weight must be >= 0");
  if (!(prior_smoke_power >= 0 && prior_smoke_power <= 8)) throw Error("--Medium.prior_smoke_power must be in [0, 8]");
  if (dark_channel_tile < 1 || dark_channel_tile > 256) throw Error("--Medium.dark_channel_tile must be in [1, 256]");
  if (airlight_field_size != 0 && (airlight_field_size < 2 || airlight_field_size > 32)) {
    throw Error("--Medium.airlight_field_size must be 0 (one airlight) or in [2, 32]");
  }
  if (per_gaussian && airlight_field_size != 0) {
    throw Error("--Medium.airlight_field_size needs the surface form (--Medium.per_gaussian 0)");
  }
  if (!(airlight_field_weight >= 0) || !(lr_airlight_field >= 0 && std::isfinite(lr_airlight_field))) {
    throw Error("--Medium.airlight_field_weight and --Medium.lr_airlight_field must be >= 0");
  }
  if (!(smoothness_weight >= 0) || !(drift_weight >= 0) || !(exposure_weight >= 0) || !(dark_channel_weight >= 0)) {
    throw Error("--Medium.smoothness_weight / drift_weight / exposure_weight / dark_channel_weight must be >= 0");
  }
}

void MediumGrid::Check() const {
  // (A size beyond --Medium.grid_size's range could make size^3 wrap around to the count.)
  if (size < 2 || size > 256 || raw.size() != num_nodes()) throw Error("medium grid: size and node count disagree");
  for (int i = 0; i < 3; ++i) {
    if (!(extent[i] > 0 && std::isfinite(extent[i]) && std::isfinite(origin[i]))) {
      throw Error("medium grid: the box is not a finite, positive volume");
    }
    if (!(airlight[i] >= 0 && airlight[i] <= 1)) throw Error("medium grid: airlight outside [0, 1]");
  }
  if (!(scale > 0 && std::isfinite(scale))) throw Error("medium grid: density scale must be positive");
  if (!std::all_of(raw.begin(), raw.end(), [](float x) { return std::isfinite(x); })) {
    throw Error("medium grid: a density is not finite");
  }
  if (airlight_field_size < 0 || airlight_field_size == 1 || airlight_field_size > 32 ||
      airlight_field.size() != num_field_values()) {
    throw Error("medium grid: airlight field size and value count disagree");
  }
  if (!std::all_of(airlight_field.begin(), airlight_field.end(), [](float x) { return std::isfinite(x); })) {
    throw Error("medium grid: an airlight field value is not finite");
  }
}

void MediumBox(const std::vector<Camera>& cameras, const std::vector<float>& points, float padding, float origin[3],
               float extent[3]) {
  const size_t n = points.size() / 3;
  for (int a = 0; a < 3; ++a) {
    float lo = INFINITY, hi = -INFINITY;
    if (n > 0) {
      std::vector<float> axis(n);
      for (size_t i = 0; i < n; ++i) axis[i] = points[3 * i + a];
      std::sort(axis.begin(), axis.end());
      lo = axis[size_t(0.01 * double(n - 1))];
      hi = axis[size_t(0.99 * double(n - 1))];
    }
    for (const Camera& c : cameras) {
      float centre[3];
      CameraCentre(c, centre);
      lo = std::min(lo, centre[a]);
      hi = std::max(hi, centre[a]);
    }
    if (!(hi > lo)) {  // one camera and no points: a unit box around it
      lo -= 0.5f;
      hi += 0.5f;
    }
    const float pad = padding * (hi - lo);
    origin[a] = lo - pad;
    extent[a] = hi - lo + 2 * pad;
  }
}

MediumGrid InitialMedium(const std::vector<Camera>& cameras, const std::vector<float>& points, const MediumOptions& o) {
  o.Check();
  MediumGrid g;
  g.size = o.grid_size;
  MediumBox(cameras, points, o.box_padding, g.origin, g.extent);
  g.raw.assign(g.num_nodes(), 0.f);
  g.airlight_field_size = o.airlight_field_size;
  g.airlight_field.assign(g.num_field_values(), 0.f);
  // init_airlight is in the frames' encoding; with linearize the airlight is a radiance.
  std::fill(std::begin(g.airlight), std::end(g.airlight), std::pow(o.init_airlight, o.linearize));
  // Median camera-to-point distance (subsampled): the depth the initial optical depth refers to.
  std::vector<float> distances;
  const size_t n = points.size() / 3, stride = std::max<size_t>(1, n * cameras.size() / 200000);
  size_t counter = 0;
  for (const Camera& c : cameras) {
    float centre[3];
    CameraCentre(c, centre);
    for (size_t i = 0; i < n; ++i) {
      if (counter++ % stride != 0) continue;
      const float dx = points[3 * i] - centre[0], dy = points[3 * i + 1] - centre[1],
                  dz = points[3 * i + 2] - centre[2];
      distances.push_back(std::sqrt(dx * dx + dy * dy + dz * dz));
    }
  }
  float median = 0;
  if (!distances.empty()) {
    std::nth_element(distances.begin(), distances.begin() + distances.size() / 2, distances.end());
    median = distances[distances.size() / 2];
  }
  if (!(median > 0))
    median = 0.5f * std::sqrt(g.extent[0] * g.extent[0] + g.extent[1] * g.extent[1] + g.extent[2] * g.extent[2]);
  g.scale = o.init_optical_depth / (median * Softplus(0.f));
  return g;
}

MediumView InitialMediumView(const MediumOptions& o) {
  MediumView v;
  if (o.drift_size > 0) {
    v.drift_size = o.drift_size;
    v.drift.assign(size_t(o.drift_size) * o.drift_size * o.drift_size, 0.f);
  }
  return v;
}

void MediumNodeDensities(const MediumGrid& g, const MediumView& v, std::vector<float>& sigma, std::vector<float>* pre) {
  std::vector<float> u(g.raw);
  if (!v.drift.empty()) {
    ForEachDriftWeight(g.size, v.drift_size, [&](size_t node, size_t j, float w) { u[node] += w * v.drift[j]; });
  }
  sigma.resize(u.size());
  for (size_t i = 0; i < u.size(); ++i) sigma[i] = g.scale * Softplus(u[i]);
  if (pre) *pre = std::move(u);
}

void MediumCompositeForward(const float* clean, const float* depth, const Camera& camera, const MediumGrid& g,
                            const MediumView& v, const MediumOptions& o, MediumWorkspace& ws, float* composite,
                            float* transmission) {
  const Lattice l = MakeLattice(camera, g, o);
  MediumNodeDensities(g, v, ws.sigma, &ws.pre);
  MarchTables(camera, l, g, depth, ws);
  const int width = camera.width;
  ws.optical_depth.resize(size_t(width) * camera.height);
  const bool linear = o.linearize != 1.f;
  const float e = Exposure(v);
  const float air[3] = {g.airlight[0] * e, g.airlight[1] * e, g.airlight[2] * e};
  // kField: the airlight field is on (without it the loop is the one-airlight code).
  const auto pixel_row = [&](auto field_tag, int y) {
    constexpr bool kField = decltype(field_tag)::value;
    for (int x = 0; x < width; ++x) {
      const size_t i = size_t(y) * width + x;
      const bool hit = HitDepth(depth[i]);
      const float od = hit ? OpticalDepthAt(l, Lookup(l, x, y, depth[i]), ws.table) : 0.f;
      ws.optical_depth[i] = od;
      const float t = std::exp(-od);
      transmission[i] = t;
      float air_px[3] = {air[0], air[1], air[2]};
      if constexpr (kField) {
        float m[3] = {1.f, 1.f, 1.f};
        if (hit) FieldMultipliers(g, FieldAt(g, PixelRay(camera, x + 0.5f, y + 0.5f), depth[i]), m);
        for (int c = 0; c < 3; ++c) {
          ws.airlight_multiplier[i * 3 + c] = m[c];
          air_px[c] *= m[c];
        }
      }
      if (linear) {
        for (int c = 0; c < 3; ++c) {
          const float radiance = Decode(clean[i * 3 + c], o.linearize) * t + air_px[c] * (1 - t);
          composite[i * 3 + c] = std::pow(std::max(radiance, kMinRadiance), 1.f / o.linearize);
        }
      } else {
        for (int c = 0; c < 3; ++c) composite[i * 3 + c] = clean[i * 3 + c] * t + air_px[c] * (1 - t);
      }
    }
  };
  if (!g.airlight_field.empty()) {
    ws.airlight_multiplier.resize(size_t(width) * camera.height * 3);
    tbb::parallel_for(0, camera.height, [&](int y) { pixel_row(std::true_type{}, y); });
  } else {
    tbb::parallel_for(0, camera.height, [&](int y) { pixel_row(std::false_type{}, y); });
  }
}

void MediumCompositeBackward(const float* clean, const float* depth, const Camera& camera, const MediumGrid& g,
                             const MediumView& v, const MediumOptions& o, MediumWorkspace& ws,
                             const float* transmission, const float* d_composite, const float* d_transmission,
                             float* d_clean, float* d_depth, MediumGrads& grads) {
  const Lattice l = MakeLattice(camera, g, o);
  const int width = camera.width, height = camera.height;
  const size_t npix = size_t(width) * height;
  const bool linear = o.linearize != 1.f;
  const float e = Exposure(v);
  const float air[3] = {g.airlight[0] * e, g.airlight[1] * e, g.airlight[2] * e};

  // 1. Pixels: d clean, d airlight / exposure (row sums, reduced in row order), d OD, d z,
  // and with a field d field (fixed bands of rows, one buffer each, reduced in band order).
  std::vector<double> row_sums(size_t(height) * 4, 0.0);
  std::vector<float>& d_od = ws.d_optical_depth;
  d_od.resize(npix);
  const bool field = !g.airlight_field.empty();
  const size_t field_values = g.num_field_values();
  const int bands = std::min(kMaxBands, height);
  const int band_rows = (height + bands - 1) / bands;
  // Rows [y0, y1); kField: the airlight field is on (without it the loop is the one-airlight code).
  const auto pixel_rows = [&](auto field_tag, int y0, int y1, double* d_field) {
    constexpr bool kField = decltype(field_tag)::value;
    for (int y = y0; y < y1; ++y) {
      double* sums = &row_sums[size_t(y) * 4];
      for (int x = 0; x < width; ++x) {
        const size_t i = size_t(y) * width + x;
        const float t = transmission[i];
        d_od[i] = 0.f;
        double d_t = d_transmission ? d_transmission[i] : 0.0;
        const bool hit = HitDepth(depth[i]);
        float air_px[3] = {air[0], air[1], air[2]};
        float d_log_multiplier[3] = {0, 0, 0};
        if constexpr (kField) {
          for (int c = 0; c < 3; ++c) air_px[c] *= ws.airlight_multiplier[i * 3 + c];
        }
        for (int c = 0; c < 3; ++c) {
          float dc = d_composite[i * 3 + c];
          float value = clean[i * 3 + c], d_value = 1.f;  // the clean value in the composite's space, its slope
          if (linear) {
            // composite = radiance^(1/g), radiance = Decode(clean) T + A m e (1 - T)
            value = Decode(clean[i * 3 + c], o.linearize);
            d_value = DecodeSlope(clean[i * 3 + c], o.linearize);
            const float radiance = value * t + air_px[c] * (1 - t);
            dc = radiance > kMinRadiance ? dc * std::pow(radiance, 1.f / o.linearize - 1.f) / o.linearize : 0.f;
          }
          if (d_clean) d_clean[i * 3 + c] += dc * t * d_value;
          if constexpr (kField) {
            sums[c] += double(dc) * e * ws.airlight_multiplier[i * 3 + c] * (1 - t);
            d_log_multiplier[c] = dc * air_px[c] * (1 - t);
          } else {
            sums[c] += double(dc) * e * (1 - t);
          }
          sums[3] += double(dc) * air_px[c] * (1 - t);
          d_t += double(dc) * (value - air_px[c]);
        }
        if (!hit) continue;
        if constexpr (kField) {  // the field's nodes, and the depth through the ray's midpoint
          const FieldLookup q = FieldAt<true>(g, PixelRay(camera, x + 0.5f, y + 0.5f), depth[i]);
          float d_z = 0;
          for (int k = 0; k < 8; ++k) {
            const float* node = &g.airlight_field[size_t(q.idx[k]) * 3];
            double* d_node = &d_field[size_t(q.idx[k]) * 3];
            for (int c = 0; c < 3; ++c) {
              d_node[c] += double(d_log_multiplier[c]) * q.w[k];
              d_z += d_log_multiplier[c] * q.dw_dz[k] * node[c];
            }
          }
          if (d_depth) d_depth[i] += d_z;
        }
        const float g_od = float(-d_t * t);
        d_od[i] = g_od;
        const PixelLookup p = Lookup(l, x, y, depth[i]);
        if (!p.inside || !d_depth) continue;
        d_depth[i] += g_od * TableSlope(l, p, ws.table) / l.dz;
      }
    }
  };
  if (field) {
    ws.d_field_bands.assign(size_t(bands) * field_values, 0.0);
    tbb::parallel_for(0, bands, [&](int band) {
      pixel_rows(std::true_type{}, band * band_rows, std::min(height, (band + 1) * band_rows),
                 &ws.d_field_bands[size_t(band) * field_values]);
    });
  } else {
    tbb::parallel_for(0, height, [&](int y) { pixel_rows(std::false_type{}, y, y + 1, nullptr); });
  }
  grads.airlight[0] = grads.airlight[1] = grads.airlight[2] = grads.log_exposure = 0;
  for (int y = 0; y < height; ++y) {
    for (int c = 0; c < 3; ++c) grads.airlight[c] += row_sums[size_t(y) * 4 + c];
    grads.log_exposure += row_sums[size_t(y) * 4 + 3];
  }

  // 2. dL/d table from the pixels, 3. through the tables to the grids.
  GatherPixelTableGrads(camera, l, depth, d_od, nullptr, ws);
  TableToMediumGrads(camera, l, g, v, ws, grads);
  grads.airlight_field.assign(field_values, 0.0);
  for (int band = 0; field && band < bands; ++band) {
    const double* in = &ws.d_field_bands[size_t(band) * field_values];
    for (size_t j = 0; j < field_values; ++j) grads.airlight_field[j] += in[j];
  }
}

void MediumGaussianForward(const Camera& camera, const MediumGrid& g, const MediumView& v, const MediumOptions& o,
                           MediumWorkspace& ws, RasterContext& ctx, float* smoky, float* transmission) {
  if (o.linearize != 1.f) throw Error("MediumGaussianForward: the per-Gaussian form needs --Medium.linearize 1");
  const Lattice l = MakeLattice(camera, g, o);
  MediumNodeDensities(g, v, ws.sigma, &ws.pre);
  MarchTables(camera, l, g, nullptr, ws);  // whole rays: a Gaussian or the far side may read any depth
  const float e = Exposure(v);
  const float air[3] = {g.airlight[0] * e, g.airlight[1] * e, g.airlight[2] * e};

  // Each drawn Gaussian's transmission at its projected centre and depth.
  ws.tau.assign(ctx.count, 1.f);
  ws.clean_colours.resize(ctx.count * 3);
  tbb::parallel_for(size_t(0), ctx.num_visible, [&](size_t r) {
    const uint32_t i = ctx.sorted[r];
    const Splat& s = ctx.splats[i];
    const PointLookup p = LookupPoint(l, s.mx, s.my, s.z);
    ws.tau[i] = std::exp(-InterpolatePoint(l, p, ws.table).od);
    ws.clean_colours[size_t(i) * 3] = s.r;
    ws.clean_colours[size_t(i) * 3 + 1] = s.g;
    ws.clean_colours[size_t(i) * 3 + 2] = s.b;
  });
  // The smoky blend: same splats, attenuated colours (the clean render stays in ctx.rgb).
  SetSmokyColours(ws, air, ctx);
  std::swap(ctx.rgb, ws.smoky_rgb);
  Blend(ctx);
  std::swap(ctx.rgb, ws.smoky_rgb);
  SetCleanColours(ws, ctx);

  // Past the last Gaussian: in-scattering to the box's far side; the transmission map at
  // the expected depth (as the surface form's).
  const int width = camera.width;
  const size_t npix = size_t(width) * camera.height;
  ws.far_transmission.resize(npix);
  ws.optical_depth.resize(npix);
  const float* bg = ctx.options.background;
  tbb::parallel_for(0, camera.height, [&](int y) {
    for (int x = 0; x < width; ++x) {
      const size_t i = size_t(y) * width + x;
      const float far_t = std::exp(-FarOpticalDepth(l, x, y, ws.table));
      ws.far_transmission[i] = far_t;
      const float tf = ctx.final_T[i];
      for (int c = 0; c < 3; ++c) smoky[i * 3 + c] = ws.smoky_rgb[i * 3 + c] + tf * (air[c] - bg[c]) * (1 - far_t);
      const float z = ctx.depth[i];
      const float od = HitDepth(z) ? OpticalDepthAt(l, Lookup(l, x, y, z), ws.table) : 0.f;
      ws.optical_depth[i] = od;
      transmission[i] = std::exp(-od);
    }
  });
}

void MediumGaussianBackward(const Camera& camera, const MediumGrid& g, const MediumView& v, const MediumOptions& o,
                            MediumWorkspace& ws, RasterContext& ctx, const float* transmission, const float* d_smoky,
                            const float* d_transmission, float* d_depth, std::vector<float>& extra_screen_grads,
                            MediumGrads& grads) {
  const Lattice l = MakeLattice(camera, g, o);
  const int width = camera.width, height = camera.height;
  const size_t npix = size_t(width) * height;
  const float e = Exposure(v);
  const float air[3] = {g.airlight[0] * e, g.airlight[1] * e, g.airlight[2] * e};
  const float* bg = ctx.options.background;

  // 1. Pixels: the far term (through T_final = 1 - alpha and the far transmission) and the
  // transmission map; airlight / exposure sums per row, reduced in row order.
  std::vector<double> row_sums(size_t(height) * 4, 0.0);
  ws.d_alpha.assign(npix, 0.f);
  ws.d_far_optical_depth.assign(npix, 0.f);
  std::vector<float>& d_od = ws.d_optical_depth;
  d_od.assign(npix, 0.f);
  tbb::parallel_for(0, height, [&](int y) {
    double* sums = &row_sums[size_t(y) * 4];
    for (int x = 0; x < width; ++x) {
      const size_t i = size_t(y) * width + x;
      const float tf = ctx.final_T[i], far_t = ws.far_transmission[i];
      float d_tf = 0, d_far_t = 0;
      for (int c = 0; c < 3; ++c) {
        const float dc = d_smoky[i * 3 + c];
        d_tf += dc * (air[c] - bg[c]) * (1 - far_t);
        d_far_t -= dc * tf * (air[c] - bg[c]);
        sums[c] += double(dc) * tf * (1 - far_t) * e;
        sums[3] += double(dc) * tf * air[c] * (1 - far_t);
      }
      ws.d_alpha[i] = -d_tf;
      ws.d_far_optical_depth[i] = -d_far_t * far_t;
      const float z = ctx.depth[i];
      if (!d_transmission || !HitDepth(z)) continue;
      const float g_od = -d_transmission[i] * transmission[i];
      d_od[i] = g_od;
      const PixelLookup p = Lookup(l, x, y, z);
      if (!p.inside || !d_depth) continue;
      d_depth[i] += g_od * TableSlope(l, p, ws.table) / l.dz;
    }
  });

  // 2. The smoky blend's screen-space gradients (its colours back in the splats meanwhile).
  SetSmokyColours(ws, air, ctx);
  BackwardScreen(ctx, {d_smoky, ws.d_alpha.data(), nullptr}, ws.smoky_screen_grads);
  SetCleanColours(ws, ctx);

  // 3. Per Gaussian: c' = c tau + A e (1 - tau), tau = exp(-OD(mx, my, z)). The clean colour,
  // the projected centre and the depth get their share as extra screen-space gradients of
  // the clean projection; A e and OD theirs (sums per fixed chunk of ranks, in order).
  const size_t n = ctx.count, m = ctx.num_visible;
  extra_screen_grads.assign(n * kScreenGrads, 0.f);
  ws.d_gaussian_od.assign(n, 0.f);
  constexpr size_t kRankChunk = 2048;
  const size_t num_chunks = (m + kRankChunk - 1) / kRankChunk;
  std::vector<double> chunk_sums(num_chunks * 4, 0.0);
  tbb::parallel_for(size_t(0), num_chunks, [&](size_t chunk) {
    double* sums = &chunk_sums[chunk * 4];
    for (size_t r = chunk * kRankChunk; r < std::min(m, (chunk + 1) * kRankChunk); ++r) {
      const uint32_t i = ctx.sorted[r];
      const float* sg = &ws.smoky_screen_grads[size_t(i) * kScreenGrads];
      float* out = &extra_screen_grads[size_t(i) * kScreenGrads];
      const float tau = ws.tau[i];
      const float* c = &ws.clean_colours[size_t(i) * 3];
      float d_tau = 0;
      for (int k = 0; k < kScreenGrads; ++k) out[k] = sg[k];
      for (int ch = 0; ch < 3; ++ch) {
        const float dc = sg[6 + ch];
        out[6 + ch] = dc * tau;
        d_tau += dc * (c[ch] - air[ch]);
        sums[ch] += double(dc) * (1 - tau) * e;
        sums[3] += double(dc) * air[ch] * (1 - tau);
      }
      const float g_od = -d_tau * tau;
      ws.d_gaussian_od[i] = g_od;
      const Splat& s = ctx.splats[i];
      const PointOpticalDepth pd = InterpolatePoint(l, LookupPoint(l, s.mx, s.my, s.z), ws.table);
      out[0] += g_od * pd.d_u;
      out[1] += g_od * pd.d_v;
      out[9] += g_od * pd.d_z;
    }
  });
  grads.airlight[0] = grads.airlight[1] = grads.airlight[2] = grads.log_exposure = 0;
  for (int y = 0; y < height; ++y) {
    for (int c = 0; c < 3; ++c) grads.airlight[c] += row_sums[size_t(y) * 4 + c];
    grads.log_exposure += row_sums[size_t(y) * 4 + 3];
  }
  for (size_t chunk = 0; chunk < num_chunks; ++chunk) {
    for (int c = 0; c < 3; ++c) grads.airlight[c] += chunk_sums[chunk * 4 + c];
    grads.log_exposure += chunk_sums[chunk * 4 + 3];
  }

  // 4. dL/d table: the pixels gather theirs, the Gaussians scatter theirs in rank order
  // (serial: a few adds per Gaussian, and deterministic); 5. through the tables to the grids.
  GatherPixelTableGrads(camera, l, ctx.depth.data(), d_od, ws.d_far_optical_depth.data(), ws);
  for (size_t r = 0; r < m; ++r) {
    const uint32_t i = ctx.sorted[r];
    const float g_od = ws.d_gaussian_od[i];
    if (g_od == 0.f) continue;
    const Splat& s = ctx.splats[i];
    const PointLookup p = LookupPoint(l, s.mx, s.my, s.z);
    for (int q = 0; q < 4; ++q) {
      float* dt = &ws.d_table[p.rays[q] * l.row()];
      const float g_r = g_od * p.w[q];
      dt[p.k] += g_r * (1 - p.f);
      dt[p.k + 1] += g_r * p.f;
    }
  }
  TableToMediumGrads(camera, l, g, v, ws, grads);
}

double DarkChannelLoss(const float* rgb, int width, int height, int tile, float weight, float* d_rgb) {
  if (weight <= 0) return 0;
  const int bx = (width + tile - 1) / tile, by = (height + tile - 1) / tile;
  const float g = weight / float(bx * by);
  double sum = 0;
  for (int b = 0; b < by; ++b) {
    for (int a = 0; a < bx; ++a) {
      size_t best = 0;
      float value = INFINITY;
      for (int y = b * tile; y < std::min(height, (b + 1) * tile); ++y) {
        for (int x = a * tile; x < std::min(width, (a + 1) * tile); ++x) {
          for (int c = 0; c < 3; ++c) {
            const size_t i = (size_t(y) * width + x) * 3 + c;
            if (rgb[i] < value) value = rgb[i], best = i;
          }
        }
      }
      sum += value;
      d_rgb[best] += g;
    }
  }
  return weight * sum / double(bx * by);
}

double OpacityEntropy(const std::vector<float>& logits, float weight, std::vector<float>& d_logits) {
  if (weight <= 0 || logits.empty()) return 0;
  const double scale = weight / double(logits.size());
  double sum = 0;
  for (size_t i = 0; i < logits.size(); ++i) {
    const double o = std::clamp(1.0 / (1.0 + std::exp(-double(logits[i]))), 1e-7, 1 - 1e-7);
    sum += -o * std::log(o) - (1 - o) * std::log(1 - o);
    // dH/dlogit = dH/do * o (1 - o) = ln((1 - o) / o) * o (1 - o)
    d_logits[i] += float(scale * std::log((1 - o) / o) * o * (1 - o));
  }
  return scale * sum;
}

double MediumSmoothness(const MediumGrid& g, float weight, std::vector<double>& d_raw) {
  if (weight <= 0) return 0;
  const int n = g.size;
  const double edges = 3.0 * n * n * (n - 1);
  const double scale = weight / edges;
  double sum = 0;
  const size_t stride[3] = {1, size_t(n), size_t(n) * n};
  for (int z = 0; z < n; ++z) {
    for (int y = 0; y < n; ++y) {
      for (int x = 0; x < n; ++x) {
        const size_t i = (size_t(z) * n + y) * n + x;
        const int coord[3] = {x, y, z};
        for (int a = 0; a < 3; ++a) {
          if (coord[a] + 1 >= n) continue;
          const size_t j = i + stride[a];
          const double d = double(g.raw[i]) - g.raw[j];
          sum += d * d;
          d_raw[i] += 2 * scale * d;
          d_raw[j] -= 2 * scale * d;
        }
      }
    }
  }
  return sum * scale;
}

double MediumAirlightFieldPenalty(const MediumGrid& g, float weight, std::vector<double>& d_field) {
  return MeanSquarePenalty(g.airlight_field, weight, d_field);
}

double MediumDriftPenalty(const MediumView& v, float weight, std::vector<double>& d_drift) {
  return MeanSquarePenalty(v.drift, weight, d_drift);
}

MediumView MediumFile::ViewFor(const std::string& name) const {
  for (size_t i = 0; i < view_names.size(); ++i) {
    if (view_names[i] == name) return views[i];
  }
  return MediumView{};
}

void WriteMediumFile(const std::filesystem::path& path, const MediumFile& m) {
  m.grid.Check();
  BinaryWriter out;
  const bool field = !m.grid.airlight_field.empty();
  for (char c : field ? kMagicField : kMagic) out.Write<char>(c);
  out.Write<int32_t>(m.grid.size);
  for (float x : m.grid.origin) out.Write<float>(x);
  for (float x : m.grid.extent) out.Write<float>(x);
  out.Write<float>(m.grid.scale);
  for (float x : m.grid.airlight) out.Write<float>(x);
  out.WriteVector(m.grid.raw);
  if (field) {
    out.Write<int32_t>(m.grid.airlight_field_size);
    out.WriteVector(m.grid.airlight_field);
  }
  out.Write<uint64_t>(m.views.size());
  for (size_t i = 0; i < m.views.size(); ++i) {
    const MediumView& v = m.views[i];
    out.WriteCString(m.view_names.at(i));
    out.Write<float>(v.log_exposure);
    out.Write<float>(v.mean_optical_depth);
    out.Write<int32_t>(v.drift_size);
    out.WriteVector(v.drift);
  }
  WriteFileAtomic(path, out.bytes());
}

MediumFile ReadMediumFile(const std::filesystem::path& path) { return ParseMediumFile(ReadFileToString(path), path); }

MediumFile ParseMediumFile(std::string_view bytes, const std::filesystem::path& path) {
  const bool field = bytes.size() >= 8 && std::memcmp(bytes.data(), kMagicField, 8) == 0;
  if (bytes.size() < 8 || (!field && std::memcmp(bytes.data(), kMagic, 8) != 0)) {
    throw FileError(path, "not a SmokeGS medium file (medium.bin of a --Train.branch medium model)");
  }
  BinaryReader in(bytes, path);
  in.ReadBytes(8, "the magic");
  MediumFile m;
  m.grid.size = in.Read<int32_t>("the grid size");
  for (float& x : m.grid.origin) x = in.Read<float>("the box origin");
  for (float& x : m.grid.extent) x = in.Read<float>("the box extent");
  m.grid.scale = in.Read<float>("the density scale");
  for (float& x : m.grid.airlight) x = in.Read<float>("the airlight");
  m.grid.raw = in.ReadVector<float>("the density grid");
  if (field) {
    m.grid.airlight_field_size = in.Read<int32_t>("the airlight field size");
    m.grid.airlight_field = in.ReadVector<float>("the airlight field");
  }
  try {
    m.grid.Check();
  } catch (const Error& e) {
    throw FileError(path, e.what());
  }
  const uint64_t n = in.ReadCount(1 + 3 * 4 + 8, "the view count");
  for (uint64_t i = 0; i < n; ++i) {
    m.view_names.push_back(in.ReadCString("a view name"));
    MediumView v;
    v.log_exposure = in.Read<float>("a view exposure");
    v.mean_optical_depth = in.Read<float>("a view's mean optical depth");
    v.drift_size = in.Read<int32_t>("a drift grid size");
    v.drift = in.ReadVector<float>("a drift grid");
    const size_t d = size_t(std::max(v.drift_size, 0));
    if (v.drift_size < 0 || v.drift_size > 32 || v.drift.size() != d * d * d) {
      throw FileError(path, "drift grid of view " + m.view_names.back() + " is malformed");
    }
    const bool finite = std::isfinite(v.log_exposure) && std::isfinite(v.mean_optical_depth) &&
                        std::all_of(v.drift.begin(), v.drift.end(), [](float x) { return std::isfinite(x); });
    if (!finite) throw FileError(path, "medium of view " + m.view_names.back() + " is not finite");
    m.views.push_back(std::move(v));
  }
  in.ExpectEnd();
  return m;
}

MediumStats ComputeMediumStats(const MediumGrid& g) {
  std::vector<float> sigma;
  MediumNodeDensities(g, MediumView{}, sigma);
  MediumStats s;
  if (sigma.empty()) return s;
  double sum = 0;
  for (float x : sigma) sum += x;
  s.mean_sigma = sum / double(sigma.size());
  std::sort(sigma.begin(), sigma.end());
  s.min_sigma = sigma.front();
  s.max_sigma = sigma.back();
  s.p50_sigma = sigma[sigma.size() / 2];
  s.p95_sigma = sigma[size_t(0.95 * double(sigma.size() - 1))];
  const double diag = std::sqrt(double(g.extent[0]) * g.extent[0] + double(g.extent[1]) * g.extent[1] +
                                double(g.extent[2]) * g.extent[2]);
  s.box_optical_depth = s.mean_sigma * diag;
  return s;
}

AirlightFieldStats ComputeAirlightFieldStats(const MediumGrid& g) {
  AirlightFieldStats s;
  const size_t f = size_t(g.airlight_field_size);
  if (g.airlight_field.empty()) return s;
  std::fill(std::begin(s.min), std::end(s.min), INFINITY);
  std::fill(std::begin(s.max), std::end(s.max), -INFINITY);
  s.layer_mean.assign(f, 0.0);
  for (size_t j = 0; j < g.airlight_field.size(); ++j) {
    const double m = std::exp(double(g.airlight_field[j]));
    s.min[j % 3] = std::min(s.min[j % 3], m);
    s.max[j % 3] = std::max(s.max[j % 3], m);
    s.layer_mean[j / 3 / (f * f)] += m / double(3 * f * f);  // [z][y][x][channel]
  }
  return s;
}

TransmissionAgreement CompareTransmissionMaps(const std::filesystem::path& fitted_dir,
                                              const std::filesystem::path& reference_dir) {
  namespace fs = std::filesystem;
  if (!fs::is_directory(fitted_dir)) throw FileError(fitted_dir, "not a folder of transmission maps");
  if (!fs::is_directory(reference_dir)) throw FileError(reference_dir, "not a folder of transmission maps");
  std::vector<fs::path> files;
  for (const auto& entry : fs::directory_iterator(fitted_dir)) {
    if (entry.path().extension() == ".tiff") files.push_back(entry.path());
  }
  std::sort(files.begin(), files.end());
  TransmissionAgreement a;
  PearsonSums sums;
  double sad = 0;
  for (const fs::path& file : files) {
    const fs::path reference = reference_dir / file.filename();
    if (!fs::exists(reference)) continue;
    const FloatImage fitted = ReadFloatTiff(file), truth = ReadFloatTiff(reference);
    if (fitted.width != truth.width || fitted.height != truth.height) {
      throw FileError(reference, "is " + std::to_string(truth.width) + "x" + std::to_string(truth.height) + ", " +
                                     file.string() + " is " + std::to_string(fitted.width) + "x" +
                                     std::to_string(fitted.height));
    }
    for (size_t i = 0; i < fitted.data.size(); ++i) {
      sums.Add(fitted.data[i], truth.data[i]);
      sad += std::abs(double(fitted.data[i]) - truth.data[i]);
    }
    a.pixels += fitted.data.size();
    ++a.views;
  }
  if (a.views == 0) throw FileError(reference_dir, "has no transmission map with a stem of " + fitted_dir.string());
  a.mean_fitted = sums.MeanX();
  a.mean_reference = sums.MeanY();
  a.mean_abs_error = sad / double(a.pixels);
  a.correlation = sums.Correlation();
  return a;
}

bool ExtinctionVolume::Sample(const float x[3], float* value) const {
  const int n[3] = {nx, ny, nz};
  int i0[3];
  float f[3];
  for (int a = 0; a < 3; ++a) {
    const float g = (x[a] - origin[a]) / spacing;
    if (!(g >= 0.f && g <= float(n[a] - 1))) return false;
    i0[a] = std::min(int(g), std::max(n[a] - 2, 0));
    f[a] = n[a] > 1 ? g - float(i0[a]) : 0.f;
  }
  auto at = [&](int dx, int dy, int dz) {
    const int ix = std::min(i0[0] + dx, nx - 1), iy = std::min(i0[1] + dy, ny - 1), iz = std::min(i0[2] + dz, nz - 1);
    return values[(size_t(iz) * ny + iy) * nx + ix];
  };
  auto lerp = [](float a, float b, float t) { return a + (b - a) * t; };
  const float c00 = lerp(at(0, 0, 0), at(1, 0, 0), f[0]), c10 = lerp(at(0, 1, 0), at(1, 1, 0), f[0]);
  const float c01 = lerp(at(0, 0, 1), at(1, 0, 1), f[0]), c11 = lerp(at(0, 1, 1), at(1, 1, 1), f[0]);
  *value = lerp(lerp(c00, c10, f[1]), lerp(c01, c11, f[1]), f[2]);
  return true;
}

ExtinctionVolume ReadSceneExtinction(const std::filesystem::path& scene_path) {
  namespace fs = std::filesystem;
  const fs::path json_path = fs::is_directory(scene_path) ? scene_path / "scene.json" : scene_path;
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(ReadFileToString(json_path));
  } catch (const nlohmann::json::exception& e) {
    throw FileError(json_path, std::string("is not valid JSON: ") + e.what());
  }
  if (!j.contains("extinction")) {
    throw FileError(json_path, "has no \"extinction\" entry (a smoke-free scene, or one synthesized before it)");
  }
  ExtinctionVolume v;
  fs::path tiff;
  try {
    const nlohmann::json& e = j.at("extinction");
    for (int a = 0; a < 3; ++a) v.origin[a] = e.at("origin").at(a).get<float>();
    v.spacing = e.at("spacing").get<float>();
    v.nx = e.at("size").at(0).get<int>();
    v.ny = e.at("size").at(1).get<int>();
    v.nz = e.at("size").at(2).get<int>();
    tiff = json_path.parent_path() / e.at("path").get<std::string>();
  } catch (const nlohmann::json::exception& e) {
    throw FileError(json_path, std::string("has a malformed \"extinction\" entry: ") + e.what());
  }
  if (!(v.spacing > 0.f) || v.nx < 1 || v.ny < 1 || v.nz < 1) {
    throw FileError(json_path, "\"extinction\" needs spacing > 0 and a size of at least 1 per axis");
  }
  const FloatImage slices = ReadFloatTiff(tiff);
  if (slices.width != v.nx || slices.height != v.ny * v.nz) {
    throw FileError(tiff, "is " + std::to_string(slices.width) + "x" + std::to_string(slices.height) + ", " +
                              json_path.string() + " says " + std::to_string(v.nx) + "x" + std::to_string(v.ny * v.nz) +
                              " (nx by ny*nz)");
  }
  v.values = slices.data;
  return v;
}

DensityAgreement CompareMediumDensity(const MediumGrid& grid, const ExtinctionVolume& reference) {
  grid.Check();
  std::vector<float> sigma;
  MediumNodeDensities(grid, MediumView{}, sigma);
  const int n = grid.size;
  PearsonSums linear, logarithmic, profile;
  DensityAgreement a;
  for (int k = 0; k < n; ++k) {
    double layer_fitted = 0, layer_reference = 0;
    size_t layer_nodes = 0;
    for (int j = 0; j < n; ++j) {
      for (int i = 0; i < n; ++i) {
        const int idx[3] = {i, j, k};
        float x[3], truth;
        for (int axis = 0; axis < 3; ++axis) x[axis] = grid.origin[axis] + grid.extent[axis] * idx[axis] / float(n - 1);
        if (!reference.Sample(x, &truth)) continue;
        const float fitted = sigma[(size_t(k) * n + j) * n + i];
        linear.Add(fitted, truth);
        // Log of sigma compares the shape of the field whatever its dynamic range.
        logarithmic.Add(std::log(std::max(fitted, 1e-9f)), std::log(std::max(truth, 1e-9f)));
        layer_fitted += fitted;
        layer_reference += truth;
        ++layer_nodes;
      }
    }
    if (layer_nodes == 0) continue;
    profile.Add(layer_fitted / double(layer_nodes), layer_reference / double(layer_nodes));
    ++a.profile_layers;
  }
  a.nodes = linear.count;
  if (a.nodes == 0) throw Error("the medium's box and the reference extinction grid do not overlap");
  a.correlation = linear.Correlation();
  a.log_correlation = logarithmic.Correlation();
  a.mean_fitted = linear.MeanX();
  a.mean_reference = linear.MeanY();
  a.profile_correlation = profile.Correlation();
  return a;
}

}  // namespace smokegs::splat
