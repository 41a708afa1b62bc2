// The synthetic indoor scene: a closed room (floor, walls, ceiling), a table and
// objects of different size and depth (boxes, cylinders, spheres, a teddy bear made of
// ellipsoids), procedural textures rich in SIFT-detectable detail, point lights.
// BuildRoomScene() lays it out from a seed; SceneTracer ray casts it with Embree and
// shades hits (diffuse + mild specular, shadows from occlusion rays).
//
// World frame: metres, z up, floor at z = 0; the scene centre is near the origin.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

namespace smokegs::glue {
class EmbreeScene;  // third_party_glue/embree/embree_scene.h: only room_scene.cc touches Embree
}  // namespace smokegs::glue

namespace smokegs::synth {

enum class Shape { kQuad, kBox, kCylinder, kEllipsoid };

// Procedural albedo patterns. Every one is non-periodic (cells are hashed), so a
// feature seen in one place does not repeat elsewhere.
enum class Pattern {
  kPosterWall,  // plaster with posters of print / blobs / checkers
  kWood,        // planks with grain
  kPrint,       // lines of text-like glyphs on paper with coloured bands
  kChecker,     // jittered-colour checker with noise
  kStripes,     // warped stripes of random widths
  kSpeckle,     // random dots of random size and colour
  kFur,         // high-frequency fibrous noise
  kPlain,       // smooth noise only (eyes, nose)
};

struct Material {
  Pattern pattern = Pattern::kPlain;
  Eigen::Vector3f colour_a{0.5f, 0.5f, 0.5f};  // linear albedo
  Eigen::Vector3f colour_b{0.2f, 0.2f, 0.2f};
  float scale = 0.05f;  // metres per pattern cell
  float specular = 0.f;
  uint64_t seed = 0;
  Eigen::Vector3f emission = Eigen::Vector3f::Zero();  // linear radiance (windows, bulbs)
};

struct SceneObject {
  std::string name;
  Shape shape = Shape::kBox;
  Eigen::Vector3f centre = Eigen::Vector3f::Zero();
  Eigen::Matrix3f rotation = Eigen::Matrix3f::Identity();  // local -> world
  // kQuad: (hx, hy, 0), normal = local +z; kBox: half extents; kCylinder: (r, r, half
  // height) around local z; kEllipsoid: semi-axes.
  Eigen::Vector3f half_size = Eigen::Vector3f::Ones();
  Material material;
};

struct Light {
  Eigen::Vector3f position = Eigen::Vector3f::Zero();
  Eigen::Vector3f intensity = Eigen::Vector3f::Ones();  // radiant intensity (W/sr-ish)
};

struct RoomScene {
  uint64_t seed = 0;
  Eigen::Vector3f room_min{-4.f, -4.f, 0.f};
  Eigen::Vector3f room_max{4.f, 4.f, 3.f};
  Eigen::Vector3f look_at{0.f, 0.f, 0.8f};  // what the cameras aim at
  std::vector<SceneObject> objects;
  std::vector<Light> lights;
  float ambient = 0.25f;
  Eigen::Vector3f ambient_tint = Eigen::Vector3f::Ones();
  // Scales every albedo's chroma about its luminance (1 = as built; real rooms are mostly
  // unsaturated plaster, wood and fabric, which is where the dark channel prior struggles).
  float albedo_saturation = 1.f;
  // Lifts the darkest albedo to this (linear; 0 = as built): real paints and fabrics are
  // rarely black, so a real clean room has a high dark channel.
  float albedo_floor = 0.f;
  float specular_scale = 1.f;  // multiplies every material's specular

  nlohmann::ordered_json ToJson() const;
};

// Linear albedo of `material` at surface coordinates (u, v) in metres.
Eigen::Vector3f PatternAlbedo(const Material& material, float u, float v);

// A random but plausible layout for `seed`.
RoomScene BuildRoomScene(uint64_t seed);

// How the room is lit beyond its layout. The defaults leave BuildRoomScene's lights as
// they are; the realistic look of real smoke photographs is warm tungsten light and
// emitters that clip (a daylit window in the back wall, a bulb at each light), which is
// what fools a brightest-pixel airlight estimate.
struct RoomLighting {
  Eigen::Vector3f tint = Eigen::Vector3f::Ones();  // multiplies every light and the ambient
  float power = 1.f;                               // multiplies every light and the ambient
  float window_radiance = 0.f;                     // linear; 0 = no window
  float bulb_radiance = 0.f;                       // linear; 0 = no bulbs

  void Check() const;  // throws Error on invalid values
};

// Applies `lighting` to a built room; the window's place follows `seed` (its own random
// stream, so the layout of a seed does not change with the lighting).
void ApplyLighting(const RoomLighting& lighting, uint64_t seed, RoomScene* scene);

struct SurfaceHit {
  bool valid = false;
  float t = 0.f;      // distance along the unit ray direction
  int object = -1;    // index into RoomScene::objects
  uint32_t part = 0;  // object * 8 + face/part: changes across creases
  Eigen::Vector3f position = Eigen::Vector3f::Zero();
  Eigen::Vector3f normal = Eigen::Vector3f::Zero();  // shading normal, facing the ray
};

// Embree scene of a RoomScene plus shading. Const and thread-safe after construction.
class SceneTracer {
 public:
  explicit SceneTracer(const RoomScene& scene);
  ~SceneTracer();
  SceneTracer(SceneTracer&&) noexcept;
  SceneTracer& operator=(SceneTracer&&) noexcept;

  // `direction` must be unit length.
  SurfaceHit Trace(const Eigen::Vector3f& origin, const Eigen::Vector3f& direction) const;
  // True when the segment a -> b is free (ends excluded by a relative margin).
  bool Visible(const Eigen::Vector3f& a, const Eigen::Vector3f& b) const;
  // Linear albedo of a hit.
  Eigen::Vector3f Albedo(const SurfaceHit& hit) const;
  // Linear outgoing radiance towards `eye` (direct light with shadows + ambient).
  Eigen::Vector3f Shade(const SurfaceHit& hit, const Eigen::Vector3f& eye) const;

  const RoomScene& scene() const { return scene_; }

 private:
  RoomScene scene_;
  std::unique_ptr<glue::EmbreeScene> embree_;
  std::vector<int> geom_to_object_;       // mesh geometries
  uint32_t ellipsoid_geom_ = UINT32_MAX;  // glue::kInvalidId: no ellipsoids
  std::vector<int> ellipsoid_to_object_;  // prim id -> object
};

}  // namespace smokegs::synth
