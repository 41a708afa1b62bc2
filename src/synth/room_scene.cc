#include "smokegs/synth/room_scene.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Geometry>

#include "smokegs/io/error.h"
#include "smokegs/synth/procedural.h"
#include "third_party_glue/embree/embree_scene.h"

namespace smokegs::synth {
namespace {

using Eigen::Matrix3f;
using Eigen::Vector3f;

constexpr float kPi = 3.14159265358979f;

Vector3f Mix(const Vector3f& a, const Vector3f& b, float t) { return a + (b - a) * t; }
float Frac(float x) { return x - std::floor(x); }

// A saturated-ish colour from a hash (HSV with s, v in pleasant ranges), linear RGB.
Vector3f HashColour(uint64_t h, float s_lo = 0.35f, float s_hi = 0.9f, float v_lo = 0.25f, float v_hi = 0.85f) {
  const float hue = HashToUnit(Mix64(h)) * 6.f;
  const float s = s_lo + (s_hi - s_lo) * HashToUnit(Mix64(h + 1));
  const float v = v_lo + (v_hi - v_lo) * HashToUnit(Mix64(h + 2));
  const int i = int(hue) % 6;
  const float f = hue - std::floor(hue);
  const float p = v * (1 - s), q = v * (1 - s * f), t = v * (1 - s * (1 - f));
  Vector3f c;
  switch (i) {
    case 0: c = {v, t, p}; break;
    case 1: c = {q, v, p}; break;
    case 2: c = {p, v, t}; break;
    case 3: c = {p, q, v}; break;
    case 4: c = {t, p, v}; break;
    default: c = {v, p, q}; break;
  }
  return c.array().pow(2.2f);  // perceptual -> linear
}

// Text-like glyph ink coverage (0/1) at (u, v) for lines of height `line`.
float GlyphInk(uint64_t seed, float u, float v, float line) {
  const float lv = v / line;
  const int l = FloorInt(lv);
  const float fv = lv - float(l);
  const uint64_t lh = Hash(seed, 11, uint64_t(uint32_t(l)));
  if (lh % 5 == 0) return 0.f;  // paragraph gap
  if (fv < 0.18f || fv > 0.86f) return 0.f;
  const float gw = 0.62f * line;
  const float shifted = u + HashToUnit(lh) * 7.f * gw;
  const int g = FloorInt(shifted / gw);
  const int line_length = 12 + int((lh >> 8) % 40);
  if (((g % 64) + 64) % 64 > line_length) return 0.f;
  const uint64_t gh = Hash(seed, 12, uint64_t(uint32_t(l)), uint64_t(uint32_t(g)));
  if (gh % 7 == 0) return 0.f;  // word space
  const float fu = shifted / gw - float(g);
  if (fu < 0.12f || fu > 0.88f) return 0.f;
  const int col = std::min(2, int((fu - 0.12f) / 0.76f * 3.f));
  const int row = std::min(4, int((fv - 0.18f) / 0.68f * 5.f));
  return float((gh >> (8 + col * 5 + row)) & 1u);
}

// Random dots: returns coverage and the dot's colour.
float Speckle(uint64_t seed, float u, float v, float cell, Vector3f* colour) {
  const float x = u / cell, y = v / cell;
  const int ix = FloorInt(x), iy = FloorInt(y);
  float best = 0.f;
  for (int dy = -1; dy <= 1; ++dy) {
    for (int dx = -1; dx <= 1; ++dx) {
      const int cx = ix + dx, cy = iy + dy;
      const uint64_t h = Hash(seed, 21, uint64_t(uint32_t(cx)), uint64_t(uint32_t(cy)));
      if (h % 4 == 0) continue;  // empty cell
      const float px = float(cx) + HashToUnit(Mix64(h + 3));
      const float py = float(cy) + HashToUnit(Mix64(h + 4));
      const float r = 0.18f + 0.32f * HashToUnit(Mix64(h + 5));
      const float d2 = (x - px) * (x - px) + (y - py) * (y - py);
      if (d2 < r * r) {
        // Dots with a dark ring look like blobs at two scales.
        const float ring = std::sqrt(d2) > 0.75f * r ? 0.35f : 1.f;
        *colour = HashColour(h + 9) * ring;
        best = 1.f;
      }
    }
  }
  return best;
}

Vector3f Checker(uint64_t seed, float u, float v, float cell, const Vector3f& a, const Vector3f& b) {
  const int i = FloorInt(u / cell), j = FloorInt(v / cell);
  const uint64_t h = Hash(seed, 31, uint64_t(uint32_t(i)), uint64_t(uint32_t(j)));
  const Vector3f base = ((i + j) & 1) ? a : b;
  const float jitter = 0.55f + 0.9f * HashToUnit(h);
  Vector3f c = base * jitter;
  if (h % 5 == 0) c = HashColour(h);
  return c;
}

}  // namespace

Vector3f PatternAlbedo(const Material& m, float u, float v) {
  const uint64_t seed = m.seed;
  const float s = m.scale;
  // Fine multiplicative grain shared by all patterns: texture at every scale.
  const float grain = 0.85f + 0.3f * 0.5f * (Fbm2(seed ^ 0xF1u, u / (0.3f * s), v / (0.3f * s), 3) + 1.f) - 0.15f;
  Vector3f c;
  switch (m.pattern) {
    case Pattern::kPosterWall: {
      c = m.colour_a * (0.8f + 0.25f * Fbm2(seed, u / 0.3f, v / 0.3f, 5));
      const int i = FloorInt(u / s), j = FloorInt(v / s);
      const uint64_t h = Hash(seed, 41, uint64_t(uint32_t(i)), uint64_t(uint32_t(j)));
      if (HashToUnit(h) < 0.7f) {
        const float x0 = (float(i) + 0.04f + 0.2f * HashToUnit(Mix64(h + 1))) * s;
        const float x1 = (float(i) + 0.96f - 0.2f * HashToUnit(Mix64(h + 2))) * s;
        const float y0 = (float(j) + 0.04f + 0.2f * HashToUnit(Mix64(h + 3))) * s;
        const float y1 = (float(j) + 0.96f - 0.2f * HashToUnit(Mix64(h + 4))) * s;
        if (u > x0 && u < x1 && v > y0 && v < y1) {
          const float border = 0.012f;
          if (u < x0 + border || u > x1 - border || v < y0 + border || v > y1 - border) {
            c = Vector3f(0.03f, 0.03f, 0.035f);
          } else {
            const Vector3f paper = HashColour(h + 7, 0.05f, 0.5f, 0.55f, 0.95f);
            const Vector3f ink = HashColour(h + 8, 0.3f, 0.9f, 0.05f, 0.35f);
            const float lu = u - x0, lv = v - y0;
            switch ((h >> 20) % 3) {
              case 0: c = Mix(paper, ink, GlyphInk(h, lu, lv, 0.05f + 0.03f * HashToUnit(Mix64(h + 5)))); break;
              case 1: {
                Vector3f dot;
                c = paper;
                if (Speckle(h, lu, lv, 0.07f, &dot) > 0.f) c = dot;
                break;
              }
              default: c = Checker(h, lu, lv, 0.06f, paper, ink); break;
            }
          }
        }
      }
      break;
    }
    case Pattern::kWood: {
      const int plank = FloorInt(v / s);
      const uint64_t ph = Hash(seed, 51, uint64_t(uint32_t(plank)));
      const float length = 1.1f;
      const float uu = u + HashToUnit(ph) * 3.f;
      const int segment = FloorInt(uu / length);
      const uint64_t sh = Hash(seed, 52, uint64_t(uint32_t(plank)), uint64_t(uint32_t(segment)));
      const float tone = HashToUnit(sh);
      const float grain_noise = Fbm2(sh, uu * 2.5f, v * 35.f, 4);
      const float rings = 0.5f + 0.5f * std::sin(40.f * v + 6.f * Fbm2(sh + 1, uu * 1.5f, v * 6.f, 3));
      c = Mix(m.colour_a, m.colour_b, 0.25f + 0.5f * tone) * (0.75f + 0.2f * grain_noise + 0.15f * rings);
      if (Frac(v / s) < 0.035f || Frac(uu / length) < 0.004f) c *= 0.25f;
      // Occasional marks and labels on planks (scuffs, stamps).
      Vector3f dot;
      if (Speckle(sh + 2, u, v, 0.25f, &dot) > 0.f && (sh % 3 == 0)) c = Mix(c, dot, 0.6f);
      break;
    }
    case Pattern::kPrint: {
      const float band = Frac(v / (14.f * s) + HashToUnit(Hash(seed, 61)));
      if (band < 0.18f) {
        c = Checker(seed, u, v, 1.4f * s, m.colour_b, m.colour_b * 0.4f);
      } else {
        c = Mix(m.colour_a, m.colour_b * 0.2f, GlyphInk(seed, u, v, s));
      }
      break;
    }
    case Pattern::kChecker: c = Checker(seed, u, v, s, m.colour_a, m.colour_b); break;
    case Pattern::kStripes: {
      const float w = u + 0.5f * s * Fbm2(seed, u / (3.f * s), v / (3.f * s), 2);
      const int i = FloorInt(w / s);
      const uint64_t h = Hash(seed, 71, uint64_t(uint32_t(i)));
      c = Mix(m.colour_a, m.colour_b, HashToUnit(h)) * (0.6f + 0.6f * HashToUnit(Mix64(h)));
      if (h % 4 == 0) c = HashColour(h);
      if (Frac(w / s) < 0.12f) c *= 0.2f;
      // Cross bands with glyphs so that stripes are not self-similar along v.
      if (Frac(v / (6.f * s)) < 0.2f)
        c = Mix(c, Vector3f(0.9f, 0.88f, 0.8f) * 0.8f, 1.f - GlyphInk(seed, u, v, 1.2f * s * 0.5f));
      break;
    }
    case Pattern::kSpeckle: {
      c = m.colour_a * (0.8f + 0.2f * Fbm2(seed, u / s, v / s, 3));
      Vector3f dot;
      if (Speckle(seed, u, v, s, &dot) > 0.f) c = dot;
      if (Speckle(seed + 1, u, v, 0.35f * s, &dot) > 0.f) c = Mix(c, dot, 0.7f);
      break;
    }
    case Pattern::kFur: {
      const float patch = 0.5f + 0.5f * Fbm2(seed, u / (6.f * s), v / (6.f * s), 3);
      const float fibre = Fbm2(seed + 5, u / s, v / (0.3f * s), 4);
      c = Mix(m.colour_a, m.colour_b, Smoothstep(0.35f, 0.65f, patch)) * (0.7f + 0.45f * fibre);
      Vector3f dot;
      if (Speckle(seed + 2, u, v, 2.5f * s, &dot) > 0.f) c = Mix(c, dot * 0.5f, 0.5f);
      break;
    }
    case Pattern::kPlain:
    default: c = m.colour_a * (0.9f + 0.1f * ValueNoise2(seed, u / s, v / s)); break;
  }
  return (c * grain).cwiseMax(0.f).cwiseMin(0.95f);
}

namespace {

// ---------------------------------------------------------------------------
// Layout
// ---------------------------------------------------------------------------

Matrix3f Yaw(float a) { return Eigen::AngleAxisf(a, Vector3f::UnitZ()).toRotationMatrix(); }

Matrix3f FrameFromNormal(const Vector3f& n) {
  // u = up x n for walls, x for floor/ceiling; columns (u, v, n), right-handed.
  Vector3f up = std::abs(n.z()) > 0.9f ? Vector3f(0, n.z() > 0 ? 1.f : -1.f, 0) : Vector3f::UnitZ();
  Vector3f u = up.cross(n).normalized();
  if (std::abs(n.z()) > 0.9f) u = Vector3f::UnitX();
  const Vector3f v = n.cross(u);
  Matrix3f R;
  R.col(0) = u;
  R.col(1) = v;
  R.col(2) = n;
  return R;
}

Material MakeMaterial(RandomStream& rng, Pattern pattern, float scale) {
  Material m;
  m.pattern = pattern;
  const uint64_t h = uint64_t(rng.Uniform() * 9007199254740992.0);
  m.colour_a = HashColour(h, 0.2f, 0.7f, 0.5f, 0.9f);
  m.colour_b = HashColour(h + 100, 0.4f, 0.9f, 0.2f, 0.7f);
  m.scale = scale;
  m.seed = Mix64(h + 200);
  m.specular = float(rng.Uniform(0.0, 0.08));
  return m;
}

struct Footprint {
  float x, y, r;
};

// Rejection sampling of a free spot (disc of radius r) in the annulus / rectangle.
bool PlaceOnRect(RandomStream& rng, float x0, float x1, float y0, float y1, float r, std::vector<Footprint>* used,
                 float* x, float* y) {
  for (int attempt = 0; attempt < 60; ++attempt) {
    const float cx = float(rng.Uniform(x0 + r, x1 - r)), cy = float(rng.Uniform(y0 + r, y1 - r));
    bool free = true;
    for (const Footprint& f : *used) {
      if (std::hypot(cx - f.x, cy - f.y) < f.r + r + 0.02f) free = false;
    }
    if (free) {
      used->push_back({cx, cy, r});
      *x = cx;
      *y = cy;
      return true;
    }
  }
  return false;
}

void AddTeddy(RoomScene* scene, RandomStream& rng, const Vector3f& base, float height, float yaw) {
  const Matrix3f R = Yaw(yaw);
  const uint64_t h = uint64_t(rng.Uniform() * 9007199254740992.0);
  Material fur;
  fur.pattern = Pattern::kFur;
  fur.colour_a = HashColour(h, 0.4f, 0.7f, 0.45f, 0.7f);
  fur.colour_b = fur.colour_a * 0.45f;
  fur.scale = 0.012f;
  fur.seed = Mix64(h + 1);
  Material light_fur = fur;
  light_fur.colour_a = Vector3f(0.8f, 0.7f, 0.55f).array().pow(2.2f);
  light_fur.colour_b = light_fur.colour_a * 0.6f;
  Material dark;
  dark.pattern = Pattern::kPlain;
  dark.colour_a = Vector3f(0.02f, 0.015f, 0.015f);
  dark.scale = 0.01f;
  dark.specular = 0.4f;
  struct Part {
    const char* name;
    Vector3f c, axes;
    float roll;    // about the teddy's forward axis (y)
    int material;  // 0 fur, 1 light fur, 2 dark
  };
  const Part parts[] = {
      {"body", {0, 0, 0.30f}, {0.20f, 0.17f, 0.25f}, 0, 0},
      {"head", {0, 0.02f, 0.68f}, {0.16f, 0.15f, 0.15f}, 0, 0},
      {"ear_l", {-0.12f, 0.0f, 0.82f}, {0.06f, 0.035f, 0.06f}, 0, 0},
      {"ear_r", {0.12f, 0.0f, 0.82f}, {0.06f, 0.035f, 0.06f}, 0, 0},
      {"snout", {0, 0.14f, 0.64f}, {0.075f, 0.06f, 0.055f}, 0, 1},
      {"arm_l", {-0.21f, 0.04f, 0.38f}, {0.06f, 0.06f, 0.14f}, -0.5f, 0},
      {"arm_r", {0.21f, 0.04f, 0.38f}, {0.06f, 0.06f, 0.14f}, 0.5f, 0},
      {"leg_l", {-0.11f, 0.12f, 0.08f}, {0.075f, 0.13f, 0.075f}, 0, 0},
      {"leg_r", {0.11f, 0.12f, 0.08f}, {0.075f, 0.13f, 0.075f}, 0, 0},
      {"belly", {0, 0.12f, 0.28f}, {0.12f, 0.07f, 0.15f}, 0, 1},
      {"eye_l", {-0.06f, 0.135f, 0.72f}, {0.022f, 0.022f, 0.022f}, 0, 2},
      {"eye_r", {0.06f, 0.135f, 0.72f}, {0.022f, 0.022f, 0.022f}, 0, 2},
      {"nose", {0, 0.195f, 0.655f}, {0.025f, 0.02f, 0.02f}, 0, 2},
  };
  int index = 0;
  for (const Part& p : parts) {
    SceneObject o;
    o.name = std::string("teddy_") + p.name;
    o.shape = Shape::kEllipsoid;
    o.centre = base + R * (p.c * height);
    o.rotation = R * Eigen::AngleAxisf(p.roll, Vector3f::UnitY()).toRotationMatrix();
    o.half_size = p.axes * height;
    o.material = p.material == 0 ? fur : (p.material == 1 ? light_fur : dark);
    o.material.seed = Mix64(o.material.seed + uint64_t(index++));
    scene->objects.push_back(o);
  }
}

const Pattern kBoxPatterns[] = {Pattern::kPrint, Pattern::kChecker, Pattern::kSpeckle, Pattern::kStripes};

struct TablePlacement {
  float yaw = 0;
  Vector3f centre = Vector3f::Zero();
  float top_hx = 0, top_hy = 0, top_z = 0;  // top half-extents and height
  Matrix3f R = Matrix3f::Identity();
};

// Room faces (normals point inwards).
void AddRoomFaces(RoomScene* scene, RandomStream& rng, float half_x, float half_y, float height) {
  struct Face {
    const char* name;
    Vector3f centre, normal;
    float hx, hy;
    Pattern pattern;
    float scale;
  };
  const Face faces[] = {
      {"floor", {0, 0, 0}, {0, 0, 1}, half_x, half_y, Pattern::kWood, 0.17f},
      {"ceiling", {0, 0, height}, {0, 0, -1}, half_x, half_y, Pattern::kSpeckle, 0.25f},
      {"wall_west", {-half_x, 0, height / 2}, {1, 0, 0}, half_y, height / 2, Pattern::kPosterWall, 0.9f},
      {"wall_east", {half_x, 0, height / 2}, {-1, 0, 0}, half_y, height / 2, Pattern::kPosterWall, 0.9f},
      {"wall_south", {0, -half_y, height / 2}, {0, 1, 0}, half_x, height / 2, Pattern::kPosterWall, 0.9f},
      {"wall_north", {0, half_y, height / 2}, {0, -1, 0}, half_x, height / 2, Pattern::kPosterWall, 0.8f},
  };
  for (const Face& f : faces) {
    SceneObject o;
    o.name = f.name;
    o.shape = Shape::kQuad;
    o.centre = f.centre;
    o.rotation = FrameFromNormal(f.normal);
    o.half_size = {f.hx, f.hy, 0.f};
    o.material = MakeMaterial(rng, f.pattern, f.scale);
    if (f.pattern == Pattern::kWood) {
      o.material.colour_a = Vector3f(0.55f, 0.38f, 0.22f).array().pow(2.2f);
      o.material.colour_b = Vector3f(0.35f, 0.22f, 0.12f).array().pow(2.2f);
    }
    if (f.pattern == Pattern::kPosterWall) o.material.colour_a = HashColour(o.material.seed, 0.05f, 0.3f, 0.6f, 0.85f);
    o.material.specular = 0.f;
    scene->objects.push_back(o);
  }
}

// The table's top and legs; its placement is what the objects on and around it need.
TablePlacement AddTable(RoomScene* scene, RandomStream& rng) {
  TablePlacement t;
  t.yaw = float(rng.Uniform(-0.3, 0.3));
  t.centre = Vector3f(float(rng.Uniform(-0.2, 0.2)), float(rng.Uniform(-0.1, 0.3)), 0.f);
  t.top_hx = float(rng.Uniform(0.65, 0.9));
  t.top_hy = float(rng.Uniform(0.4, 0.55));
  t.top_z = float(rng.Uniform(0.7, 0.78));
  t.R = Yaw(t.yaw);
  const Vector3f& table_centre = t.centre;
  const Matrix3f& table_R = t.R;
  const float top_hx = t.top_hx, top_hy = t.top_hy, top_z = t.top_z;
  Material table_wood = MakeMaterial(rng, Pattern::kWood, 0.11f);
  table_wood.colour_a = HashColour(table_wood.seed, 0.3f, 0.6f, 0.45f, 0.7f);
  {
    SceneObject top;
    top.name = "table_top";
    top.shape = Shape::kBox;
    top.centre = table_centre + Vector3f(0, 0, top_z - 0.025f);
    top.rotation = table_R;
    top.half_size = {top_hx, top_hy, 0.025f};
    top.material = table_wood;
    scene->objects.push_back(top);
    for (int k = 0; k < 4; ++k) {
      SceneObject leg;
      leg.name = "table_leg_" + std::to_string(k);
      leg.shape = Shape::kBox;
      const float sx = (k & 1) ? 1.f : -1.f, sy = (k & 2) ? 1.f : -1.f;
      leg.centre = table_centre + table_R * Vector3f(sx * (top_hx - 0.08f), sy * (top_hy - 0.08f), 0) +
                   Vector3f(0, 0, (top_z - 0.05f) / 2);
      leg.rotation = table_R;
      leg.half_size = {0.03f, 0.03f, (top_z - 0.05f) / 2};
      leg.material = table_wood;
      leg.material.seed = Mix64(table_wood.seed + uint64_t(k) + 1);
      scene->objects.push_back(leg);
    }
  }
  return t;
}

// Objects on the table (footprints in the table's frame); returns whether the teddy is one.
bool AddTableObjects(RoomScene* scene, RandomStream& rng, const TablePlacement& t) {
  const float table_yaw = t.yaw;
  const Vector3f& table_centre = t.centre;
  const Matrix3f& table_R = t.R;
  const float top_hx = t.top_hx, top_hy = t.top_hy, top_z = t.top_z;
  std::vector<Footprint> on_table;
  auto table_point = [&](float x, float y, float z) {
    return Vector3f(table_centre + table_R * Vector3f(x, y, 0) + Vector3f(0, 0, z));
  };
  const bool teddy_on_table = rng.Uniform() < 0.5;
  if (teddy_on_table) {
    float x, y;
    const float h = float(rng.Uniform(0.32, 0.42));
    if (PlaceOnRect(rng, -top_hx, top_hx, -top_hy, top_hy, 0.26f * h + 0.02f, &on_table, &x, &y)) {
      AddTeddy(scene, rng, table_point(x, y, top_z), h, table_yaw + float(rng.Uniform(-0.5, 0.5)) + kPi);
    }
  }
  const int table_boxes = rng.UniformInt(2, 3);
  for (int k = 0; k < table_boxes; ++k) {
    SceneObject box;
    box.name = "table_box_" + std::to_string(k);
    box.shape = Shape::kBox;
    box.half_size = {float(rng.Uniform(0.06, 0.17)), float(rng.Uniform(0.05, 0.14)), float(rng.Uniform(0.04, 0.16))};
    float x, y;
    if (!PlaceOnRect(rng, -top_hx, top_hx, -top_hy, top_hy, box.half_size.head<2>().norm(), &on_table, &x, &y))
      continue;
    box.centre = table_point(x, y, top_z + box.half_size.z());
    box.rotation = Yaw(table_yaw + float(rng.Uniform(-kPi, kPi)));
    box.material = MakeMaterial(rng, kBoxPatterns[rng.UniformInt(0, 3)], float(rng.Uniform(0.018, 0.035)));
    scene->objects.push_back(box);
  }
  {
    SceneObject cyl;
    cyl.name = "table_cylinder";
    cyl.shape = Shape::kCylinder;
    const float r = float(rng.Uniform(0.05, 0.1)), hh = float(rng.Uniform(0.08, 0.17));
    cyl.half_size = {r, r, hh};
    float x, y;
    if (PlaceOnRect(rng, -top_hx, top_hx, -top_hy, top_hy, r, &on_table, &x, &y)) {
      cyl.centre = table_point(x, y, top_z + hh);
      cyl.rotation = Yaw(float(rng.Uniform(-kPi, kPi)));
      cyl.material = MakeMaterial(rng, Pattern::kStripes, float(rng.Uniform(0.02, 0.04)));
      scene->objects.push_back(cyl);
    }
  }
  {
    SceneObject ball;
    ball.name = "table_sphere";
    ball.shape = Shape::kEllipsoid;
    const float r = float(rng.Uniform(0.07, 0.13));
    ball.half_size = Vector3f::Constant(r);
    float x, y;
    if (PlaceOnRect(rng, -top_hx, top_hx, -top_hy, top_hy, r, &on_table, &x, &y)) {
      ball.centre = table_point(x, y, top_z + r);
      ball.rotation =
          Eigen::AngleAxisf(float(rng.Uniform(-kPi, kPi)), Vector3f(0.3f, 0.5f, 0.8f).normalized()).toRotationMatrix();
      ball.material = MakeMaterial(rng, Pattern::kSpeckle, float(rng.Uniform(0.02, 0.035)));
      scene->objects.push_back(ball);
    }
  }

  return teddy_on_table;
}

// Floor objects: sides and back (cameras stand in front, at y < 0, ~2.8 m out); the teddy
// too when it is not on the table.
void AddFloorObjects(RoomScene* scene, RandomStream& rng, const TablePlacement& t, float half_x, float half_y,
                     bool teddy_on_table) {
  const Vector3f& table_centre = t.centre;
  const float top_hx = t.top_hx, top_hy = t.top_hy;
  std::vector<Footprint> on_floor;
  on_floor.push_back({table_centre.x(), table_centre.y(), std::hypot(top_hx, top_hy)});
  auto floor_spot = [&](float r, float* x, float* y) {
    for (int attempt = 0; attempt < 80; ++attempt) {
      const float a = float(rng.Uniform(-1.75, 1.75));  // from +y, radians
      const float d = float(rng.Uniform(1.3, 2.3));
      const float cx = table_centre.x() + d * std::sin(a), cy = table_centre.y() + d * std::cos(a);
      if (std::abs(cx) > half_x - r - 0.1f || std::abs(cy) > half_y - r - 0.1f) continue;
      bool free = true;
      for (const Footprint& f : on_floor) {
        if (std::hypot(cx - f.x, cy - f.y) < f.r + r + 0.05f) free = false;
      }
      if (!free) continue;
      on_floor.push_back({cx, cy, r});
      *x = cx;
      *y = cy;
      return true;
    }
    return false;
  };
  const int floor_boxes = rng.UniformInt(2, 4);
  for (int k = 0; k < floor_boxes; ++k) {
    SceneObject box;
    box.name = "floor_box_" + std::to_string(k);
    box.shape = Shape::kBox;
    box.half_size = {float(rng.Uniform(0.15, 0.38)), float(rng.Uniform(0.15, 0.32)), float(rng.Uniform(0.12, 0.42))};
    float x, y;
    if (!floor_spot(box.half_size.head<2>().norm(), &x, &y)) continue;
    box.centre = {x, y, box.half_size.z()};
    box.rotation = Yaw(float(rng.Uniform(-kPi, kPi)));
    box.material = MakeMaterial(rng, kBoxPatterns[rng.UniformInt(0, 3)], float(rng.Uniform(0.03, 0.06)));
    scene->objects.push_back(box);
  }
  {
    SceneObject cyl;
    cyl.name = "floor_cylinder";
    cyl.shape = Shape::kCylinder;
    const float r = float(rng.Uniform(0.13, 0.24)), hh = float(rng.Uniform(0.2, 0.45));
    cyl.half_size = {r, r, hh};
    float x, y;
    if (floor_spot(r, &x, &y)) {
      cyl.centre = {x, y, hh};
      cyl.rotation = Yaw(float(rng.Uniform(-kPi, kPi)));
      cyl.material =
          MakeMaterial(rng, rng.Uniform() < 0.5 ? Pattern::kStripes : Pattern::kPrint, float(rng.Uniform(0.03, 0.05)));
      scene->objects.push_back(cyl);
    }
  }
  {
    SceneObject ball;
    ball.name = "floor_sphere";
    ball.shape = Shape::kEllipsoid;
    const float r = float(rng.Uniform(0.12, 0.22));
    ball.half_size = Vector3f::Constant(r);
    float x, y;
    if (floor_spot(r, &x, &y)) {
      ball.centre = {x, y, r};
      ball.rotation =
          Eigen::AngleAxisf(float(rng.Uniform(-kPi, kPi)), Vector3f(0.6f, -0.2f, 0.7f).normalized()).toRotationMatrix();
      ball.material = MakeMaterial(rng, rng.Uniform() < 0.5 ? Pattern::kChecker : Pattern::kSpeckle,
                                   float(rng.Uniform(0.03, 0.05)));
      scene->objects.push_back(ball);
    }
  }
  if (!teddy_on_table) {
    float x, y;
    const float h = float(rng.Uniform(0.5, 0.7));
    if (floor_spot(0.26f * h + 0.02f, &x, &y)) {
      // Faces the scene centre's front (towards -y, where the cameras are).
      AddTeddy(scene, rng, {x, y, 0.f}, h, kPi + float(rng.Uniform(-0.6, 0.6)));
    }
  }
}

// Lights near the ceiling, warm and cool.
void AddLights(RoomScene* scene, RandomStream& rng, float half_x, float half_y, float height) {
  const int num_lights = 3;
  for (int k = 0; k < num_lights; ++k) {
    Light light;
    light.position = {float(rng.Uniform(-0.6 * half_x, 0.6 * half_x)), float(rng.Uniform(-0.5 * half_y, 0.7 * half_y)),
                      height - 0.25f};
    const float warmth = float(rng.Uniform(-1, 1));
    const float power = float(rng.Uniform(2.2, 3.2));
    light.intensity = power * Vector3f(1.f + 0.12f * warmth, 1.f, 1.f - 0.12f * warmth);
    scene->lights.push_back(light);
  }
}

}  // namespace

RoomScene BuildRoomScene(uint64_t seed) {
  RoomScene scene;
  scene.seed = seed;
  RandomStream rng(seed, 1);
  const float half_x = float(rng.Uniform(3.6, 4.4)), half_y = float(rng.Uniform(3.6, 4.4));
  const float height = float(rng.Uniform(2.8, 3.2));
  scene.room_min = {-half_x, -half_y, 0.f};
  scene.room_max = {half_x, half_y, height};
  AddRoomFaces(&scene, rng, half_x, half_y, height);
  const TablePlacement table = AddTable(&scene, rng);
  scene.look_at = table.centre + Vector3f(0, 0, table.top_z + 0.1f);
  const bool teddy_on_table = AddTableObjects(&scene, rng, table);
  AddFloorObjects(&scene, rng, table, half_x, half_y, teddy_on_table);
  AddLights(&scene, rng, half_x, half_y, height);
  scene.ambient = 0.22f;
  return scene;
}

void RoomLighting::Check() const {
  if (!(tint.allFinite() && tint.minCoeff() >= 0.f && power >= 0.f && window_radiance >= 0.f && bulb_radiance >= 0.f &&
        std::isfinite(power) && std::isfinite(window_radiance) && std::isfinite(bulb_radiance))) {
    throw Error("room lighting: tint, power and radiances must be finite and >= 0");
  }
}

void ApplyLighting(const RoomLighting& lighting, uint64_t seed, RoomScene* scene) {
  lighting.Check();
  const Vector3f gain = lighting.power * lighting.tint;
  for (Light& light : scene->lights) light.intensity = light.intensity.cwiseProduct(gain);
  scene->ambient_tint = scene->ambient_tint.cwiseProduct(gain);
  RandomStream rng(seed, 7);  // not the layout's stream: the layout stays as it was
  const Vector3f lo = scene->room_min, hi = scene->room_max;
  if (lighting.window_radiance > 0.f) {
    // Daylight through a window in the back (north) wall, which every camera faces.
    SceneObject window;
    window.name = "window";
    window.shape = Shape::kQuad;
    const float hx = float(rng.Uniform(0.5, 0.8)), hz = float(rng.Uniform(0.35, 0.5));
    const float x = float(rng.Uniform(lo.x() + hx + 0.4f, hi.x() - hx - 0.4f));
    const float z = float(rng.Uniform(1.35, 1.75));
    window.centre = {x, hi.y() - 0.01f, std::min(z, hi.z() - hz - 0.2f)};
    window.rotation = FrameFromNormal({0, -1, 0});
    window.half_size = {hx, hz, 0.f};
    window.material.colour_a = window.material.colour_b = Vector3f::Constant(0.02f);
    window.material.emission = lighting.window_radiance * Vector3f(0.96f, 0.99f, 1.f);
    scene->objects.push_back(window);
  }
  if (lighting.bulb_radiance > 0.f) {
    // A bulb just above each point light, so that nothing the light shines on is shadowed
    // by its own bulb; its colour is the light's.
    for (size_t k = 0; k < scene->lights.size(); ++k) {
      const Light& light = scene->lights[k];
      SceneObject bulb;
      bulb.name = "bulb_" + std::to_string(k);
      bulb.shape = Shape::kEllipsoid;
      bulb.half_size = Vector3f::Constant(0.07f);
      bulb.centre = light.position + Vector3f(0, 0, 0.11f);
      bulb.material.colour_a = bulb.material.colour_b = Vector3f::Constant(0.02f);
      bulb.material.emission = lighting.bulb_radiance * light.intensity / light.intensity.maxCoeff();
      scene->objects.push_back(bulb);
    }
  }
}

namespace {

const char* ShapeName(Shape s) {
  switch (s) {
    case Shape::kQuad: return "quad";
    case Shape::kBox: return "box";
    case Shape::kCylinder: return "cylinder";
    case Shape::kEllipsoid: return "ellipsoid";
  }
  return "?";
}
const char* PatternName(Pattern p) {
  switch (p) {
    case Pattern::kPosterWall: return "poster_wall";
    case Pattern::kWood: return "wood";
    case Pattern::kPrint: return "print";
    case Pattern::kChecker: return "checker";
    case Pattern::kStripes: return "stripes";
    case Pattern::kSpeckle: return "speckle";
    case Pattern::kFur: return "fur";
    case Pattern::kPlain: return "plain";
  }
  return "?";
}
nlohmann::ordered_json Vec(const Vector3f& v) { return {v.x(), v.y(), v.z()}; }

}  // namespace

nlohmann::ordered_json RoomScene::ToJson() const {
  nlohmann::ordered_json j;
  j["layout_seed"] = seed;
  j["room_min"] = Vec(room_min);
  j["room_max"] = Vec(room_max);
  j["look_at"] = Vec(look_at);
  j["ambient"] = ambient;
  if (ambient_tint != Vector3f::Ones()) j["ambient_tint"] = Vec(ambient_tint);
  if (albedo_saturation != 1.f) j["albedo_saturation"] = albedo_saturation;
  if (albedo_floor > 0.f) j["albedo_floor"] = albedo_floor;
  j["specular_scale"] = specular_scale;
  j["lights"] = nlohmann::ordered_json::array();
  for (const Light& l : lights) j["lights"].push_back({{"position", Vec(l.position)}, {"intensity", Vec(l.intensity)}});
  j["objects"] = nlohmann::ordered_json::array();
  for (const SceneObject& o : objects) {
    nlohmann::ordered_json jo;
    jo["name"] = o.name;
    jo["shape"] = ShapeName(o.shape);
    jo["centre"] = Vec(o.centre);
    const Eigen::Quaternionf q(o.rotation);
    jo["rotation_wxyz"] = {q.w(), q.x(), q.y(), q.z()};
    jo["half_size"] = Vec(o.half_size);
    jo["material"] = {{"pattern", PatternName(o.material.pattern)},
                      {"colour_a", Vec(o.material.colour_a)},
                      {"colour_b", Vec(o.material.colour_b)},
                      {"scale", o.material.scale},
                      {"specular", o.material.specular},
                      {"seed", o.material.seed}};
    if (!o.material.emission.isZero()) jo["material"]["emission"] = Vec(o.material.emission);
    j["objects"].push_back(jo);
  }
  return j;
}

// ---------------------------------------------------------------------------
// Tracing and shading
// ---------------------------------------------------------------------------

namespace {

constexpr int kCylinderSegments = 96;

void BoxMesh(const SceneObject& o, std::vector<Vector3f>* v, std::vector<Eigen::Vector3i>* t) {
  // Faces in the order -x, +x, -y, +y, -z, +z; two triangles each (prim / 2 = face).
  const Vector3f h = o.half_size;
  for (int axis = 0; axis < 3; ++axis) {
    for (int side = 0; side < 2; ++side) {
      const int a1 = (axis + 1) % 3, a2 = (axis + 2) % 3;
      const float s = side ? 1.f : -1.f;
      const int base = int(v->size());
      for (int k = 0; k < 4; ++k) {
        Vector3f p;
        p[axis] = s * h[axis];
        p[a1] = ((k == 1 || k == 2) ? 1.f : -1.f) * h[a1];
        p[a2] = (k >= 2 ? 1.f : -1.f) * h[a2];
        v->push_back(o.centre + o.rotation * p);
      }
      t->push_back({base, base + 1, base + 2});
      t->push_back({base, base + 2, base + 3});
    }
  }
}

void CylinderMesh(const SceneObject& o, std::vector<Vector3f>* v, std::vector<Eigen::Vector3i>* t) {
  // Side: 2 * segments triangles; then bottom cap, top cap (segments each).
  const float r = o.half_size.x(), hh = o.half_size.z();
  const int n = kCylinderSegments;
  for (int k = 0; k < n; ++k) {
    const float a = 2.f * kPi * float(k) / float(n);
    v->push_back(o.centre + o.rotation * Vector3f(r * std::cos(a), r * std::sin(a), -hh));
    v->push_back(o.centre + o.rotation * Vector3f(r * std::cos(a), r * std::sin(a), hh));
  }
  const int bottom_centre = int(v->size());
  v->push_back(o.centre + o.rotation * Vector3f(0, 0, -hh));
  const int top_centre = int(v->size());
  v->push_back(o.centre + o.rotation * Vector3f(0, 0, hh));
  for (int k = 0; k < n; ++k) {
    const int k1 = (k + 1) % n;
    t->push_back({2 * k, 2 * k1, 2 * k1 + 1});
    t->push_back({2 * k, 2 * k1 + 1, 2 * k + 1});
  }
  for (int k = 0; k < n; ++k) t->push_back({bottom_centre, 2 * ((k + 1) % n), 2 * k});
  for (int k = 0; k < n; ++k) t->push_back({top_centre, 2 * k + 1, 2 * ((k + 1) % n) + 1});
}

}  // namespace

SceneTracer::~SceneTracer() = default;
SceneTracer::SceneTracer(SceneTracer&&) noexcept = default;
SceneTracer& SceneTracer::operator=(SceneTracer&&) noexcept = default;

SceneTracer::SceneTracer(const RoomScene& scene) : scene_(scene), embree_(std::make_unique<glue::EmbreeScene>()) {
  std::vector<Vector3f> centres, scales;
  std::vector<Eigen::Quaternionf> rotations;
  for (size_t i = 0; i < scene_.objects.size(); ++i) {
    const SceneObject& o = scene_.objects[i];
    std::vector<Vector3f> v;
    std::vector<Eigen::Vector3i> t;
    switch (o.shape) {
      case Shape::kQuad: {
        const Vector3f u = o.rotation.col(0) * o.half_size.x(), w = o.rotation.col(1) * o.half_size.y();
        // Slightly oversized so neighbouring faces overlap at the room's edges: no
        // cracks for rays to leak through.
        const float grow = 1.001f;
        v = {o.centre - grow * (u + w), o.centre + grow * (u - w), o.centre + grow * (u + w),
             o.centre - grow * (u - w)};
        t = {{0, 1, 2}, {0, 2, 3}};
        break;
      }
      case Shape::kBox: BoxMesh(o, &v, &t); break;
      case Shape::kCylinder: CylinderMesh(o, &v, &t); break;
      case Shape::kEllipsoid:
        centres.push_back(o.centre);
        rotations.push_back(Eigen::Quaternionf(o.rotation));
        scales.push_back(o.half_size);
        ellipsoid_to_object_.push_back(int(i));
        continue;
    }
    const uint32_t id = embree_->AddTriangleMesh(v, t);
    if (geom_to_object_.size() <= id) geom_to_object_.resize(id + 1, -1);
    geom_to_object_[id] = int(i);
  }
  if (!centres.empty()) ellipsoid_geom_ = embree_->AddEllipsoids(centres, rotations, scales);
  embree_->Commit();
}

SurfaceHit SceneTracer::Trace(const Vector3f& origin, const Vector3f& direction) const {
  SurfaceHit out;
  const glue::Hit hit = embree_->Intersect({origin, direction});
  if (!hit.valid()) return out;
  int object;
  if (hit.geom_id == ellipsoid_geom_) {
    object = ellipsoid_to_object_[hit.prim_id];
  } else {
    object = geom_to_object_[hit.geom_id];
  }
  const SceneObject& o = scene_.objects[size_t(object)];
  out.valid = true;
  out.t = hit.t;
  out.object = object;
  out.position = origin + hit.t * direction;
  Vector3f n = hit.normal;
  uint32_t part = 0;
  if (o.shape == Shape::kBox) {
    part = hit.prim_id / 2;
  } else if (o.shape == Shape::kCylinder) {
    const uint32_t side_tris = 2 * kCylinderSegments;
    if (hit.prim_id < side_tris) {
      Vector3f local = o.rotation.transpose() * (out.position - o.centre);
      local.z() = 0.f;
      n = o.rotation * local.normalized();
    } else {
      part = hit.prim_id < side_tris + kCylinderSegments ? 1 : 2;
    }
  }
  if (n.dot(direction) > 0.f) n = -n;
  out.normal = n;
  out.part = uint32_t(object) * 8u + part;
  return out;
}

bool SceneTracer::Visible(const Vector3f& a, const Vector3f& b) const {
  const Vector3f d = b - a;
  const float len = d.norm();
  if (len <= 2e-3f) return true;
  return !embree_->Occluded({a, d / len, 1e-3f, len - 1e-3f});
}

Vector3f SceneTracer::Albedo(const SurfaceHit& hit) const {
  const SceneObject& o = scene_.objects[size_t(hit.object)];
  const Vector3f p = o.rotation.transpose() * (hit.position - o.centre);
  float u = 0, v = 0;
  switch (o.shape) {
    case Shape::kQuad:
      u = p.x();
      v = p.y();
      break;
    case Shape::kBox: {
      const int face = int(hit.part % 8u);
      const int axis = face / 2;
      u = p[(axis + 1) % 3] + 7.3f * float(face);
      v = p[(axis + 2) % 3];
      break;
    }
    case Shape::kCylinder: {
      const int part = int(hit.part % 8u);
      if (part == 0) {
        u = std::atan2(p.y(), p.x()) * o.half_size.x();
        v = p.z();
      } else {
        u = p.x() + 5.1f * float(part);
        v = p.y();
      }
      break;
    }
    case Shape::kEllipsoid: {
      const Vector3f nl = o.rotation.transpose() * hit.normal;
      int axis = 0;
      nl.cwiseAbs().maxCoeff(&axis);
      const int face = 2 * axis + (nl[axis] > 0.f ? 1 : 0);
      u = p[(axis + 1) % 3] + 3.7f * float(face);
      v = p[(axis + 2) % 3];
      break;
    }
  }
  Vector3f albedo = PatternAlbedo(o.material, u, v);
  if (scene_.albedo_saturation != 1.f) {
    const float grey = albedo.dot(Vector3f(0.2126f, 0.7152f, 0.0722f));
    albedo = (Vector3f::Constant(grey) + scene_.albedo_saturation * (albedo - Vector3f::Constant(grey))).cwiseMax(0.f);
  }
  if (scene_.albedo_floor > 0.f)
    albedo = Vector3f::Constant(scene_.albedo_floor) + (1.f - scene_.albedo_floor) * albedo;
  return albedo;
}

Vector3f SceneTracer::Shade(const SurfaceHit& hit, const Vector3f& eye) const {
  const Vector3f albedo = Albedo(hit);
  const SceneObject& o = scene_.objects[size_t(hit.object)];
  const float specular = o.material.specular * scene_.specular_scale;
  const Vector3f n = hit.normal;
  const Vector3f to_eye = (eye - hit.position).normalized();
  Vector3f diffuse = scene_.ambient * scene_.ambient_tint;
  Vector3f spec = Vector3f::Zero();
  const Vector3f origin = hit.position + 1e-3f * n;
  for (const Light& light : scene_.lights) {
    Vector3f l = light.position - origin;
    const float d2 = l.squaredNorm();
    const float d = std::sqrt(d2);
    l /= d;
    const float cos_theta = n.dot(l);
    if (cos_theta <= 0.f) continue;
    if (embree_->Occluded({origin, l, 0.f, d - 1e-3f})) continue;
    diffuse += light.intensity * (cos_theta / d2);
    if (specular > 0.f) {
      const Vector3f h = (l + to_eye).normalized();
      const float c = std::max(0.f, n.dot(h));
      const float c2 = c * c, c4 = c2 * c2, c8 = c4 * c4, c16 = c8 * c8;
      spec += light.intensity * (specular * c16 * c16 / d2);
    }
  }
  return albedo.cwiseProduct(diffuse) + spec + o.material.emission;
}

}  // namespace smokegs::synth
