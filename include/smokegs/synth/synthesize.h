// Synthetic smoky multi-view data sets with full ground truth, written in the RealX3D
// layout (see datasets/README.md):
//
//   <out>/<Scene>/train/0001.JPG ...   smoky inputs (train poses)
//                 val/0001.JPG ...     clean images at the train poses, same names
//                 test/0003.JPG ...    clean images at held-out test poses
//                 transforms_{train,val,test}.json
//                 sparse/0/{cameras,images,points3D}.{bin,txt}   (same model twice)
//                 depth/{train,test}/<stem>.tiff     camera-space z, float32, 0 = none
//                 transmission/train/<stem>.tiff     transmittance of the smoky pixel
//                 scene.json                          every parameter and the seed
//
// Output is a pure function of the options (including the seed): byte-identical for
// any number of threads.
#pragma once

#include <cstdint>
#include <filesystem>
#include <iosfwd>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "smokegs/io/colmap_model.h"
#include "smokegs/io/enum_table.h"
#include "smokegs/io/image.h"
#include "smokegs/io/view.h"
#include "smokegs/synth/room_scene.h"
#include "smokegs/synth/smoke.h"

namespace smokegs::synth {

// realistic: warm tungsten light, a daylit window and bulbs that clip, a bright warm veil
// (calibrated to real smoke photographs, see SceneLook); classic: the neutral look of
// earlier versions (cool-grey airlight, no emitters).
enum class Look { kRealistic, kClassic };
const EnumTable<Look>& Looks();  // "realistic", "classic"

struct SynthOptions {
  std::string preset = "small";  // tiny | small | default | realx3d | bench
  Look look = Look::kRealistic;
  std::string scene_name = "SmokeRoom";
  int seed = 0;
  // 0 (num_test: -1) = the preset's value.
  int width = 0;
  int height = 0;
  int num_train = 0;
  int num_test = -1;
  int points_per_view = 0;  // SfM point candidates sampled per train view
  // Smoke: a named level times `density` (both multiply the extinction).
  std::string smoke = "medium";  // none | haze | light | medium | heavy | dense
  double density = 1.0;
  double noise_amount = 0.7;  // heterogeneity of the smoke
  int num_plumes = 3;
  double drift = 0.06;              // m the smoke moves between consecutive captures
  double airlight_variation = 1.0;  // 0 = uniform airlight colour
  // The look's surfaces and light, overridden (README, "How real the embedded clean frames
  // are"): the albedo floor (< 0: the look's; the realistic look lifts every albedo to
  // at least 0.13) and a multiplier of the look's light power.
  double albedo_floor = -1.0;
  double light_power_scale = 1.0;
  // Cameras: an inward-facing arc around the table with hand-held jitter.
  double fov_x_deg = 60.0;
  double arc_deg = 140.0;
  double camera_radius = 2.8;
  double camera_height = 1.45;
  double jitter = 1.0;  // scale of the hand-held jitter (0 = none)
  // Imaging.
  int supersampling = 2;  // s x s samples per pixel
  double exposure = 1.0;
  double specular = 1.0;       // multiplies the materials' mild specular
  double sensor_noise = 0.01;  // std of Gaussian noise on smoky frames, [0,1] units
  int jpeg_quality = 95;

  void Check() const;  // throws Error naming the bad option
  // The preset's values filled in for the zeros; Check()ed.
  SynthOptions Resolved() const;
  nlohmann::ordered_json ToJson() const;
};

// What the look (and, for the bench preset, the seed) makes of the lighting and the smoke.
struct SceneLook {
  RoomLighting lighting;
  float albedo_saturation = 1.f;                    // RoomScene::albedo_saturation
  float albedo_floor = 0.f;                         // RoomScene::albedo_floor
  Eigen::Vector3f airlight_a{0.78f, 0.76f, 0.72f};  // linear radiance of lit smoke
  Eigen::Vector3f airlight_b{0.55f, 0.62f, 0.78f};
  double density_scale = 1.0;  // multiplies the smoke level's extinction
  double noise_scale = 1.0;    // multiplies the heterogeneity
  int extra_plumes = 0;        // added to num_plumes (at least 0 in all)

  nlohmann::ordered_json ToJson() const;
};
// A pure function of look, preset and seed; the bench preset draws the smoke colour,
// density, heterogeneity, plumes and lighting from the seed around the look.
SceneLook MakeSceneLook(const SynthOptions& resolved);

// Mean colour, contrast and clipping of the smoky train frames against their clean val/
// counterparts: the relations of real smoke photographs (smoky brighter, about half the
// contrast) can be checked on them.
struct ImageStatistics {
  Eigen::Vector3d smoky_mean = Eigen::Vector3d::Zero(), clean_mean = Eigen::Vector3d::Zero();  // encoded [0, 1]
  double smoky_std = 0, clean_std = 0;          // pooled over channels and pixels
  double smoky_clipped = 0, clean_clipped = 0;  // fraction of pixels with a channel >= 254/255
  // BlackLevel, mean over the train views. Real clean photographs sit at 0.00-0.08 (README,
  // "How real the embedded clean frames are"); a veil lifts it.
  double smoky_black_level = 0, clean_black_level = 0;
  double smoky_vs_clean_psnr = 0;  // mean over the train views, dB

  nlohmann::ordered_json ToJson() const;
};

// The 1st percentile of each pixel's darkest channel (encoded [0, 1]): the frame's black
// level, what the dark channel prior assumes is near 0 in a clean frame. 0 for an empty image.
double BlackLevel(const RgbImage& image);

// Multiplier of the named smoke level (none 0, haze 0.25, light 0.5, medium 1,
// heavy 1.8, dense 3); throws Error for unknown names.
double SmokeLevelDensity(const std::string& level);
const std::vector<std::string>& PresetNames();

struct Capture {
  View view;  // name "0001.JPG", numbered along the arc
  bool is_test = false;
  int sequence = 0;  // position along the arc = capture time of the smoke state
};

// N train + M test captures along the arc; test captures sit between train captures.
std::vector<Capture> MakeCaptures(const SynthOptions& resolved, const RoomScene& scene);

struct RenderedView {
  RgbImage clean;                   // display-referred [0,1] (gamma 2.2), no noise
  RgbImage smoky;                   // with smoke and sensor noise; empty when not asked for
  FloatImage depth;                 // camera z of the pixel-centre ray; 0 where no surface
  FloatImage transmission;          // mean transmittance over the pixel's samples (smoky only)
  std::vector<uint8_t> unreliable;  // 1 near silhouettes, creases and depth jumps
};

struct SynthesisResult {
  std::filesystem::path scene_dir;
  size_t num_points3D = 0;
  size_t num_observations = 0;
  double mean_transmission = 0;  // over all train pixels
  ImageStatistics statistics;
};

// Grid spacing (m) of the reference extinction volume a smoky scene writes.
inline constexpr float kExtinctionSpacing = 0.16f;

class SceneSynthesizer {
 public:
  explicit SceneSynthesizer(const SynthOptions& options);

  const SynthOptions& options() const { return options_; }  // resolved
  const RoomScene& scene() const { return tracer_.scene(); }
  const SceneTracer& tracer() const { return tracer_; }
  const SmokeField& smoke() const { return smoke_; }
  const std::vector<Capture>& captures() const { return captures_; }

  RenderedView Render(size_t capture, bool with_smoke) const;

  // COLMAP model of the train captures: one PINHOLE camera, images 1..N in name order,
  // points sampled on visible surfaces with their real tracks. `unreliable[i]` is the
  // mask of the i-th train capture (from Render).
  Reconstruction SparseModel(const std::vector<std::vector<uint8_t>>& unreliable) const;

  // Renders and writes the whole data set to <output_path>/<scene_name>/ (staged in a
  // sibling folder and renamed into place; an existing scene folder is replaced).
  // `log` (optional) receives progress lines.
  SynthesisResult Write(const std::filesystem::path& output_path, std::ostream* log = nullptr) const;

 private:
  // smoke/extinction.tiff under `stage`; returns its scene.json entry.
  nlohmann::ordered_json WriteMeanExtinction(const std::filesystem::path& stage) const;

  SynthOptions options_;
  SceneTracer tracer_;
  SmokeField smoke_;
  std::vector<Capture> captures_;
};

}  // namespace smokegs::synth
