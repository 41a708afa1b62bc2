#include "smokegs/synth/synthesize.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ostream>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <Eigen/Geometry>

#include "smokegs/eval/metrics.h"
#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/transforms.h"
#include "smokegs/synth/procedural.h"

namespace smokegs::synth {

namespace fs = std::filesystem;
using Eigen::Matrix3d;
using Eigen::Vector3d;
using Eigen::Vector3f;

namespace {

struct Preset {
  const char* name;
  int width, height, num_train, num_test, points_per_view;
};
constexpr Preset kPresets[] = {
    {"tiny", 96, 64, 6, 2, 200},          {"small", 320, 240, 16, 4, 800},  {"default", 640, 480, 24, 4, 1500},
    {"realx3d", 1800, 1200, 24, 4, 3000}, {"bench", 320, 240, 20, 4, 1000},
};

const Preset* FindPreset(const std::string& name) {
  for (const Preset& p : kPresets) {
    if (name == p.name) return &p;
  }
  return nullptr;
}

// Counter tags of the per-pixel random numbers.
enum : uint64_t { kTagMarchJitter = 101, kTagSensorNoise = 102, kTagPointSample = 103, kTagCamera = 104 };

float Encode(float linear) { return std::pow(std::clamp(linear, 0.f, 1.f), 1.f / 2.2f); }

std::string Stem(const std::string& name) { return fs::path(name).stem().string(); }

}  // namespace

const std::vector<std::string>& PresetNames() {
  static const std::vector<std::string> names = {"tiny", "small", "default", "realx3d", "bench"};
  return names;
}

double SmokeLevelDensity(const std::string& level) {
  if (level == "none") return 0.0;
  if (level == "haze") return 0.25;
  if (level == "light") return 0.5;
  if (level == "medium") return 1.0;
  if (level == "heavy") return 1.8;
  if (level == "dense") return 3.0;
  throw Error("unknown smoke level '" + level + "' (use none, haze, light, medium, heavy or dense)");
}

const EnumTable<Look>& Looks() {
  static const EnumTable<Look> table = {{Look::kRealistic, "realistic"}, {Look::kClassic, "classic"}};
  return table;
}

void SynthOptions::Check() const {
  auto require = [](bool ok, const std::string& what) {
    if (!ok) throw Error("invalid synthesis option: " + what);
  };
  require(FindPreset(preset) != nullptr,
          "preset '" + preset + "' is unknown (use tiny, small, default, realx3d or bench)");
  require(!scene_name.empty() && scene_name.find('/') == std::string::npos && scene_name != "." && scene_name != "..",
          "scene_name must be a plain folder name");
  require(seed >= 0, "seed must be >= 0");
  require(width >= 0 && height >= 0 && width <= 16384 && height <= 16384, "width/height out of range");
  require((width == 0) == (height == 0), "give both width and height (or neither)");
  require(num_train >= 0 && num_train <= 9000 && num_test >= -1 && num_test <= 999, "num_train/num_test out of range");
  require(points_per_view >= 0, "points_per_view must be >= 0");
  SmokeLevelDensity(smoke);
  require(std::isfinite(density) && density >= 0, "density must be >= 0");
  require(noise_amount >= 0 && noise_amount <= 3, "noise_amount must be in [0, 3]");
  require(num_plumes >= 0 && num_plumes <= 16, "num_plumes must be in [0, 16]");
  require(std::isfinite(drift) && drift >= 0, "drift must be >= 0");
  require(airlight_variation >= 0, "airlight_variation must be >= 0");
  require(std::isfinite(albedo_floor) && albedo_floor < 1, "albedo_floor must be < 1 (< 0: the look's)");
  require(std::isfinite(light_power_scale) && light_power_scale > 0, "light_power_scale must be > 0");
  require(fov_x_deg > 10 && fov_x_deg < 150, "fov_x_deg must be in (10, 150)");
  require(arc_deg >= 0 && arc_deg <= 300, "arc_deg must be in [0, 300]");
  require(camera_radius > 0.5 && camera_radius < 3.4, "camera_radius must be in (0.5, 3.4) m (inside the room)");
  require(camera_height > 0.2 && camera_height < 2.6, "camera_height must be in (0.2, 2.6) m");
  require(jitter >= 0 && jitter <= 5, "jitter must be in [0, 5]");
  require(supersampling >= 1 && supersampling <= 8, "supersampling must be in [1, 8]");
  require(exposure > 0 && std::isfinite(exposure), "exposure must be > 0");
  require(specular >= 0, "specular must be >= 0");
  require(sensor_noise >= 0 && sensor_noise <= 0.5, "sensor_noise must be in [0, 0.5]");
  require(jpeg_quality >= 1 && jpeg_quality <= 100, "jpeg_quality must be in [1, 100]");
}

SynthOptions SynthOptions::Resolved() const {
  Check();
  SynthOptions r = *this;
  const Preset& p = *FindPreset(preset);
  if (r.width == 0) {
    r.width = p.width;
    r.height = p.height;
  }
  if (r.num_train == 0) r.num_train = p.num_train;
  if (r.num_test < 0) r.num_test = p.num_test;
  if (r.points_per_view == 0) r.points_per_view = p.points_per_view;
  if (r.num_train < 2) throw Error("invalid synthesis option: num_train must be >= 2");
  if (r.num_test > 0 && r.num_train + r.num_test < 3) {
    throw Error("invalid synthesis option: test views need at least 3 captures in all");
  }
  return r;
}

nlohmann::ordered_json SynthOptions::ToJson() const {
  return {{"preset", preset},
          {"look", EnumName(Looks(), look)},
          {"scene_name", scene_name},
          {"seed", seed},
          {"width", width},
          {"height", height},
          {"num_train", num_train},
          {"num_test", num_test},
          {"points_per_view", points_per_view},
          {"smoke", smoke},
          {"density", density},
          {"noise_amount", noise_amount},
          {"num_plumes", num_plumes},
          {"drift", drift},
          {"airlight_variation", airlight_variation},
          {"albedo_floor", albedo_floor},
          {"light_power_scale", light_power_scale},
          {"fov_x_deg", fov_x_deg},
          {"arc_deg", arc_deg},
          {"camera_radius", camera_radius},
          {"camera_height", camera_height},
          {"jitter", jitter},
          {"supersampling", supersampling},
          {"exposure", exposure},
          {"specular", specular},
          {"sensor_noise", sensor_noise},
          {"jpeg_quality", jpeg_quality}};
}

std::vector<Capture> MakeCaptures(const SynthOptions& o, const RoomScene& scene) {
  const int N = o.num_train, M = o.num_test, P = N + M;
  std::vector<bool> is_test(size_t(P), false);
  for (int j = 0; j < M; ++j) {
    int slot = int(std::floor((j + 0.5) * P / M + 0.5));
    slot = std::clamp(slot, 1, P - 2);
    while (is_test[size_t(slot)] && slot < P - 2) ++slot;
    while (is_test[size_t(slot)] && slot > 1) --slot;
    is_test[size_t(slot)] = true;
  }
  PinholeCamera camera;
  camera.width = o.width;
  camera.height = o.height;
  camera.fx = camera.fy = 0.5 * o.width / std::tan(0.5 * o.fov_x_deg * M_PI / 180.0);
  camera.cx = 0.5 * o.width;
  camera.cy = 0.5 * o.height;
  const Vector3d look_at = scene.look_at.cast<double>();
  RandomStream rng(uint64_t(o.seed), kTagCamera);
  std::vector<Capture> captures;
  for (int k = 0; k < P; ++k) {
    const double s = P > 1 ? double(k) / double(P - 1) : 0.5;
    const double azimuth = (s - 0.5) * o.arc_deg * M_PI / 180.0;  // 0 = straight in front (-y)
    // A partial hemisphere: the height rises and falls along the arc.
    const double h = o.camera_height + 0.25 * std::sin(2.0 * M_PI * 1.5 * s);
    const double j = o.jitter;
    Vector3d centre(look_at.x() + o.camera_radius * std::sin(azimuth),
                    look_at.y() - o.camera_radius * std::cos(azimuth), h);
    centre += j * Vector3d(0.03 * rng.Normal(), 0.03 * rng.Normal(), 0.02 * rng.Normal());
    const Vector3d target =
        look_at + Vector3d(0, 0, -0.15) + j * Vector3d(0.06 * rng.Normal(), 0.06 * rng.Normal(), 0.04 * rng.Normal());
    const double roll = j * 1.5 * M_PI / 180.0 * rng.Normal();
    const Vector3d forward = (target - centre).normalized();
    const Vector3d right = forward.cross(Vector3d::UnitZ()).normalized();
    const Vector3d down = forward.cross(right);
    Matrix3d R;  // rows: camera axes in world coordinates
    R.row(0) = right;
    R.row(1) = down;
    R.row(2) = forward;
    R = Eigen::AngleAxisd(roll, Vector3d::UnitZ()).toRotationMatrix() * R;
    Capture c;
    c.sequence = k;
    c.is_test = is_test[size_t(k)];
    char name[32];
    std::snprintf(name, sizeof(name), "%04d.JPG", k + 1);
    c.view.name = name;
    c.view.camera = camera;
    c.view.R = R;
    c.view.t = -R * centre;
    captures.push_back(c);
  }
  return captures;
}

SceneLook MakeSceneLook(const SynthOptions& o) {
  SceneLook look;
  if (o.look == Look::kRealistic) {
    // Calibrated to real smoke photographs (RealX3D, two views of one room with clean
    // references): the smoky frame is brighter than the clean one, has about half its
    // contrast, a warm veil, and clipped windows and lamps that put the brightest-pixel
    // airlight near white while the veil is warm.
    look.lighting.tint = Eigen::Vector3f(1.f, 0.76f, 0.52f);  // tungsten
    look.lighting.power = 2.4f;
    look.lighting.window_radiance = 12.f;
    look.lighting.bulb_radiance = 30.f;
    look.albedo_saturation = 0.25f;
    look.albedo_floor = 0.13f;
    look.airlight_a = Eigen::Vector3f(0.90f, 0.76f, 0.60f);  // smoke lit by the warm lights
    look.airlight_b = Eigen::Vector3f(0.82f, 0.72f, 0.62f);
    look.density_scale = 2.8;
  }
  if (o.preset == "bench") {
    // Scenes nobody tuned to: every seed varies the smoke's colour, density and
    // heterogeneity and the light's colour and power around the look (the layout varies
    // with the seed anyway). Its own stream: the layout of a seed stays the same.
    RandomStream rng(uint64_t(o.seed), 23);
    const float light_warmth = float(rng.Uniform(0.0, 1.0));
    look.lighting.tint = Eigen::Vector3f::Ones() + light_warmth * (look.lighting.tint - Eigen::Vector3f::Ones());
    look.lighting.power *= float(rng.Uniform(0.8, 1.25));
    if (rng.Uniform() < 0.25) look.lighting.window_radiance = 0.f;
    const float veil_warmth = float(rng.Uniform(-0.3, 1.2));  // < 0: a slightly cool veil
    const float veil_level = float(rng.Uniform(0.8, 1.15));
    const Eigen::Vector3f warm(1.f, 0.82f, 0.62f), neutral(0.86f, 0.86f, 0.86f);
    look.airlight_a = veil_level * (neutral + veil_warmth * (warm - neutral)).cwiseMax(0.05f);
    look.airlight_b = 0.93f * look.airlight_a;
    look.density_scale *= std::exp(rng.Uniform(std::log(0.6), std::log(1.8)));
    look.noise_scale = rng.Uniform(0.5, 1.6);
    look.extra_plumes = rng.UniformInt(-2, 2);
  }
  if (o.albedo_floor >= 0) look.albedo_floor = float(o.albedo_floor);
  look.lighting.power *= float(o.light_power_scale);
  return look;
}

nlohmann::ordered_json SceneLook::ToJson() const {
  auto vec = [](const Eigen::Vector3f& v) { return nlohmann::ordered_json{v.x(), v.y(), v.z()}; };
  return {{"albedo_saturation", albedo_saturation},
          {"albedo_floor", albedo_floor},
          {"light_tint", vec(lighting.tint)},
          {"light_power", lighting.power},
          {"window_radiance", lighting.window_radiance},
          {"bulb_radiance", lighting.bulb_radiance},
          {"airlight_a", vec(airlight_a)},
          {"airlight_b", vec(airlight_b)},
          {"density_scale", density_scale},
          {"noise_scale", noise_scale},
          {"extra_plumes", extra_plumes}};
}

nlohmann::ordered_json ImageStatistics::ToJson() const {
  auto vec = [](const Eigen::Vector3d& v) { return nlohmann::ordered_json{v.x(), v.y(), v.z()}; };
  return {{"smoky_mean_rgb", vec(smoky_mean)},
          {"clean_mean_rgb", vec(clean_mean)},
          {"smoky_std", smoky_std},
          {"clean_std", clean_std},
          {"smoky_clipped_fraction", smoky_clipped},
          {"clean_clipped_fraction", clean_clipped},
          {"smoky_black_level", smoky_black_level},
          {"clean_black_level", clean_black_level},
          {"smoky_vs_clean_psnr", smoky_vs_clean_psnr}};
}

double BlackLevel(const RgbImage& image) {
  if (image.num_pixels() == 0) return 0;
  std::vector<float> darkest(image.num_pixels());
  for (size_t p = 0; p < darkest.size(); ++p) {
    darkest[p] = std::min({image.data[3 * p], image.data[3 * p + 1], image.data[3 * p + 2]});
  }
  const auto k = std::ptrdiff_t(darkest.size() / 100);
  std::nth_element(darkest.begin(), darkest.begin() + k, darkest.end());
  return darkest[size_t(k)];
}

namespace {

// Running sums for ImageStatistics over the train views.
struct StatisticsAccumulator {
  struct Sums {
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    double sum_sq = 0;
    size_t clipped = 0;
    void Add(const RgbImage& image) {
      for (size_t i = 0; i < image.num_pixels(); ++i) {
        const float* p = image.data.data() + 3 * i;
        bool clip = false;
        for (int k = 0; k < 3; ++k) {
          sum[k] += p[k];
          sum_sq += double(p[k]) * p[k];
          clip = clip || p[k] >= 254.f / 255.f;
        }
        clipped += clip;
      }
    }
  };
  Sums smoky, clean;
  size_t pixels = 0, views = 0;
  double psnr_sum = 0, smoky_black_sum = 0, clean_black_sum = 0;

  void Add(const RgbImage& smoky_image, const RgbImage& clean_image) {
    smoky.Add(smoky_image);
    clean.Add(clean_image);
    pixels += smoky_image.num_pixels();
    psnr_sum += eval::Psnr(smoky_image, clean_image);
    smoky_black_sum += BlackLevel(smoky_image);
    clean_black_sum += BlackLevel(clean_image);
    ++views;
  }
  ImageStatistics Finish() const {
    ImageStatistics s;
    if (pixels == 0) return s;
    const double n = double(pixels);
    auto finish = [&](const Sums& sums, Eigen::Vector3d* mean, double* std_dev, double* clipped) {
      *mean = sums.sum / n;
      const double pooled_mean = mean->mean();
      *std_dev = std::sqrt(std::max(0.0, sums.sum_sq / (3 * n) - pooled_mean * pooled_mean));
      *clipped = double(sums.clipped) / n;
    };
    finish(smoky, &s.smoky_mean, &s.smoky_std, &s.smoky_clipped);
    finish(clean, &s.clean_mean, &s.clean_std, &s.clean_clipped);
    s.smoky_vs_clean_psnr = psnr_sum / double(views);
    s.smoky_black_level = smoky_black_sum / double(views);
    s.clean_black_level = clean_black_sum / double(views);
    return s;
  }
};

SmokeParams MakeSmokeParams(const SynthOptions& o) {
  const SceneLook look = MakeSceneLook(o);
  SmokeParams p;
  p.density = float(SmokeLevelDensity(o.smoke) * o.density * look.density_scale);
  p.noise_amount = float(std::min(3.0, o.noise_amount * look.noise_scale));
  p.num_plumes = std::clamp(o.num_plumes + look.extra_plumes, 0, 16);
  p.drift_per_view = float(o.drift);
  p.airlight_variation = float(o.airlight_variation);
  p.airlight_a = look.airlight_a;
  p.airlight_b = look.airlight_b;
  return p;
}

RoomScene MakeRoom(const SynthOptions& o) {
  RoomScene scene = BuildRoomScene(uint64_t(o.seed));
  scene.specular_scale = float(o.specular);
  const SceneLook look = MakeSceneLook(o);
  scene.albedo_saturation = look.albedo_saturation;
  scene.albedo_floor = look.albedo_floor;
  ApplyLighting(look.lighting, uint64_t(o.seed), &scene);
  return scene;
}

// Pixels where a 2D feature would not be reliable (1): silhouettes, creases (part
// changes), depth jumps and steep depth slopes in the 3x3 neighbourhood. `parts` holds
// each pixel's surface part (0xFFFFFFFF: none).
std::vector<uint8_t> UnreliablePixels(const std::vector<uint32_t>& parts, const FloatImage& depth) {
  const int W = depth.width, H = depth.height;
  std::vector<uint8_t> unreliable(size_t(W) * H, 1);
  tbb::parallel_for(tbb::blocked_range<int>(1, std::max(1, H - 1)), [&](const tbb::blocked_range<int>& rows) {
    for (int y = rows.begin(); y != rows.end(); ++y) {
      for (int x = 1; x < W - 1; ++x) {
        const size_t pixel = size_t(y) * W + x;
        const uint32_t part = parts[pixel];
        const float z = depth.at(x, y);
        if (part == 0xFFFFFFFFu || z <= 0.f) continue;
        bool ok = true;
        for (int dy = -1; dy <= 1 && ok; ++dy) {
          for (int dx = -1; dx <= 1 && ok; ++dx) {
            const size_t q = size_t(y + dy) * W + (x + dx);
            if (parts[q] != part || std::abs(depth.at(x + dx, y + dy) - z) > 0.015f * z) ok = false;
          }
        }
        if (ok) unreliable[pixel] = 0;
      }
    }
  });
  return unreliable;
}

nlohmann::ordered_json LayoutJson() {
  return {{"train", "train/<name>: smoky frames (JPEG), sensor noise included"},
          {"val", "val/<name>: clean frames at the train poses, same names as train/"},
          {"test", "test/<name>: clean frames at the held-out test poses"},
          {"depth",
           "depth/{train,test}/<stem>.tiff: float32 camera-space z (metres) of the pixel-centre ray; 0 = no surface; "
           "val/ shares depth/train/"},
          {"transmission", "transmission/train/<stem>.tiff: float32 mean transmittance of the smoky pixel"},
          {"extinction",
           "smoke/extinction.tiff: float32 extinction (1/m), the mean over the train captures' smoke states, on the "
           "grid of scene.json's \"extinction\": z slices stacked top to bottom, lowest z first (nx wide, ny*nz "
           "tall); smoky scenes only"},
          {"sparse", "sparse/0: COLMAP model of the train poses, both .bin and .txt (identical content)"},
          {"image_encoding", "sRGB-like gamma 2.2 of linear radiance; smoke is composited in linear space"}};
}

// Moves the finished scene `stage` to final_dir, an existing scene aside to `old` first
// (removed once the new one is in place).
void SwapIntoPlace(const fs::path& stage, const fs::path& final_dir, const fs::path& old) {
  std::error_code ec;
  if (fs::exists(final_dir, ec)) {
    fs::remove_all(old, ec);
    fs::rename(final_dir, old, ec);
    if (ec) throw FileError(final_dir, "cannot move the existing scene aside: " + ec.message());
    fs::rename(stage, final_dir, ec);
    if (ec) throw FileError(final_dir, "cannot move the new scene into place: " + ec.message());
    fs::remove_all(old, ec);
  } else {
    fs::rename(stage, final_dir, ec);
    if (ec) throw FileError(final_dir, "cannot move the new scene into place: " + ec.message());
  }
}

std::string SummaryLines(const SynthesisResult& result, double seconds) {
  char line[400];
  const ImageStatistics& st = result.statistics;
  std::snprintf(line, sizeof(line),
                "  wrote %s: %zu points3D, %zu observations, mean transmission %.3f, %.1f s\n"
                "  smoky vs clean %.2f dB; mean RGB smoky %.2f %.2f %.2f, clean %.2f %.2f %.2f; "
                "std smoky %.3f, clean %.3f; clipped smoky %.3f, clean %.3f; black level smoky %.3f, clean %.3f\n",
                result.scene_dir.string().c_str(), result.num_points3D, result.num_observations,
                result.mean_transmission, seconds, st.smoky_vs_clean_psnr, st.smoky_mean.x(), st.smoky_mean.y(),
                st.smoky_mean.z(), st.clean_mean.x(), st.clean_mean.y(), st.clean_mean.z(), st.smoky_std, st.clean_std,
                st.smoky_clipped, st.clean_clipped, st.smoky_black_level, st.clean_black_level);
  return line;
}

}  // namespace

SceneSynthesizer::SceneSynthesizer(const SynthOptions& options)
    : options_(options.Resolved()),
      tracer_(MakeRoom(options_)),
      smoke_(MakeSmokeParams(options_), tracer_.scene(), uint64_t(options_.seed)),
      captures_(MakeCaptures(options_, tracer_.scene())) {}

RenderedView SceneSynthesizer::Render(size_t index, bool with_smoke) const {
  const Capture& capture = captures_.at(index);
  const View& view = capture.view;
  const PinholeCamera& cam = view.camera;
  const int W = cam.width, H = cam.height, ss = options_.supersampling;
  const Eigen::Matrix3f Rt = view.R.transpose().cast<float>();  // camera -> world
  const Vector3f eye = view.Center().cast<float>();
  const float exposure = float(options_.exposure);
  const float time = float(capture.sequence);
  const uint64_t seed = uint64_t(options_.seed);
  const float noise_std = float(options_.sensor_noise);
  const bool smoky = with_smoke && smoke_.params().density > 0.f;

  RenderedView out;
  out.clean = RgbImage(W, H);
  out.depth = FloatImage(W, H);
  if (with_smoke) {
    out.smoky = RgbImage(W, H);
    out.transmission = FloatImage(W, H, 1.f);
  }
  std::vector<uint32_t> parts(size_t(W) * H, 0xFFFFFFFFu);
  // Bake the smoke state when the view takes more march steps than the grid has voxels
  // (small and larger presets); tiny views evaluate the analytic field directly.
  BakedExtinction baked;
  if (smoky) {
    const float typical_steps = 4.f / smoke_.params().step;
    const float room_voxels = (tracer_.scene().room_max - tracer_.scene().room_min).prod() / (0.08f * 0.08f * 0.08f);
    if (float(W) * float(H) * typical_steps > 2.f * room_voxels) baked = smoke_.Bake(time);
  }
  const BakedExtinction* baked_ptr = baked.values.empty() ? nullptr : &baked;

  auto camera_ray = [&](double u, double v, float* z_per_t) {
    const Vector3f d_cam(float((u - cam.cx) / cam.fx), float((v - cam.cy) / cam.fy), 1.f);
    const float len = d_cam.norm();
    *z_per_t = 1.f / len;  // camera z per unit of distance along the ray
    return Vector3f(Rt * (d_cam / len));
  };
  // Far distance for rays that escape (they should not: the room is closed).
  const float far = (tracer_.scene().room_max - tracer_.scene().room_min).norm();

  tbb::parallel_for(tbb::blocked_range<int>(0, H, 4), [&](const tbb::blocked_range<int>& rows) {
    std::vector<float> sample_t(size_t(ss) * ss);
    std::vector<Vector3f> sample_J(size_t(ss) * ss);
    MarchedRay marched;
    for (int y = rows.begin(); y != rows.end(); ++y) {
      for (int x = 0; x < W; ++x) {
        const size_t pixel = size_t(y) * W + x;
        // Pixel-centre ray: depth, part id and the smoke march.
        float z_per_t;
        const Vector3f centre_dir = camera_ray(x + 0.5, y + 0.5, &z_per_t);
        const SurfaceHit centre_hit = tracer_.Trace(eye, centre_dir);
        if (centre_hit.valid) {
          out.depth.at(x, y) = centre_hit.t * z_per_t;
          parts[pixel] = centre_hit.part;
        }
        Vector3f clean = Vector3f::Zero();
        float tmax = 0.f;
        for (int sy = 0; sy < ss; ++sy) {
          for (int sx = 0; sx < ss; ++sx) {
            const int s = sy * ss + sx;
            float unused;
            const Vector3f d = camera_ray(x + (sx + 0.5) / ss, y + (sy + 0.5) / ss, &unused);
            const SurfaceHit hit = tracer_.Trace(eye, d);
            Vector3f J = Vector3f::Zero();
            float t = far;
            if (hit.valid) {
              J = tracer_.Shade(hit, eye) * exposure;
              t = hit.t;
            }
            sample_t[size_t(s)] = t;
            sample_J[size_t(s)] = J;
            tmax = std::max(tmax, t);
            clean += J;
          }
        }
        const float inv = 1.f / float(ss * ss);
        clean *= inv;
        float* c = out.clean.pixel(x, y);
        for (int k = 0; k < 3; ++k) c[k] = Encode(clean[k]);
        if (!with_smoke) continue;
        Vector3f L = clean;
        float mean_T = 1.f;
        if (smoky) {
          const float jitter = HashToUnit(Hash(seed, kTagMarchJitter, index, pixel));
          smoke_.March(eye, centre_dir, tmax, time, jitter, &marched, baked_ptr);
          L.setZero();
          mean_T = 0.f;
          for (size_t s = 0; s < sample_t.size(); ++s) {
            float T;
            Vector3f S;
            marched.Sample(sample_t[s], &T, &S);
            L += sample_J[s] * T + S;
            mean_T += T;
          }
          L *= inv;
          mean_T *= inv;
        }
        out.transmission.at(x, y) = mean_T;
        float* o = out.smoky.pixel(x, y);
        for (int k = 0; k < 3; ++k) {
          float value = Encode(L[k]);
          if (noise_std > 0.f) {
            value += noise_std * HashToNormal(Hash(seed, kTagSensorNoise, index, pixel, uint64_t(k)));
          }
          o[k] = std::clamp(value, 0.f, 1.f);
        }
      }
    }
  });

  out.unreliable = UnreliablePixels(parts, out.depth);
  return out;
}

Reconstruction SceneSynthesizer::SparseModel(const std::vector<std::vector<uint8_t>>& unreliable) const {
  std::vector<size_t> train;
  for (size_t i = 0; i < captures_.size(); ++i) {
    if (!captures_[i].is_test) train.push_back(i);
  }
  if (unreliable.size() != train.size()) {
    throw Error("SparseModel: got " + std::to_string(unreliable.size()) + " masks for " + std::to_string(train.size()) +
                " train captures");
  }
  const PinholeCamera& cam = captures_[train[0]].view.camera;
  const int W = cam.width, H = cam.height;
  Reconstruction model;
  Camera camera;
  camera.camera_id = 1;
  camera.model_id = 1;  // PINHOLE
  camera.width = uint64_t(W);
  camera.height = uint64_t(H);
  camera.params = {cam.fx, cam.fy, cam.cx, cam.cy};
  model.cameras[1] = camera;
  for (size_t i = 0; i < train.size(); ++i) {
    const View& v = captures_[train[i]].view;
    Image image;
    image.image_id = uint32_t(i + 1);
    image.camera_id = 1;
    image.name = v.name;
    image.qvec = RotationToQuaternion(v.R);
    image.tvec = {v.t.x(), v.t.y(), v.t.z()};
    model.images[image.image_id] = image;
  }
  // A feature is only detected when the surface is not seen too obliquely.
  const float min_cos = std::cos(70.f * float(M_PI) / 180.f);
  const int stride = std::max(2, int(std::lround(std::sqrt(double(W) * H / options_.points_per_view))));
  const int gx = W / stride, gy = H / stride;
  struct Observation {
    uint32_t image_index;
    double u, v;
  };
  struct Candidate {
    bool valid = false;
    Vector3d xyz;
    std::array<uint8_t, 3> rgb{};
    std::vector<Observation> track;
  };
  std::vector<std::vector<Candidate>> per_view(train.size(), std::vector<Candidate>(size_t(gx) * gy));
  const uint64_t seed = uint64_t(options_.seed);
  tbb::parallel_for(tbb::blocked_range<size_t>(0, train.size() * size_t(gx) * gy, 64),
                    [&](const tbb::blocked_range<size_t>& range) {
                      for (size_t job = range.begin(); job != range.end(); ++job) {
                        const size_t ref = job / (size_t(gx) * gy);
                        const size_t cell = job % (size_t(gx) * gy);
                        Candidate& cand = per_view[ref][cell];
                        const uint64_t h = Hash(seed, kTagPointSample, ref, cell);
                        const int px = int(cell % gx) * stride + int(h % uint64_t(stride));
                        const int py = int(cell / gx) * stride + int((h >> 20) % uint64_t(stride));
                        if (px >= W || py >= H || unreliable[ref][size_t(py) * W + px]) continue;
                        const View& rv = captures_[train[ref]].view;
                        const Vector3f eye = rv.Center().cast<float>();
                        const Vector3d d_cam((px + 0.5 - cam.cx) / cam.fx, (py + 0.5 - cam.cy) / cam.fy, 1.0);
                        const Vector3f dir = (rv.R.transpose() * d_cam.normalized()).cast<float>();
                        const SurfaceHit hit = tracer_.Trace(eye, dir);
                        if (!hit.valid || std::abs(hit.normal.dot(dir)) < min_cos) continue;
                        const Vector3d X = hit.position.cast<double>();
                        for (size_t j = 0; j < train.size(); ++j) {
                          const View& v = captures_[train[j]].view;
                          const Vector3d xc = v.R * X + v.t;
                          if (xc.z() < 0.1) continue;
                          const double u = cam.fx * xc.x() / xc.z() + cam.cx;
                          const double w = cam.fy * xc.y() / xc.z() + cam.cy;
                          if (!(u >= 1.0 && u < W - 1.0 && w >= 1.0 && w < H - 1.0)) continue;
                          const int iu = int(u), iv = int(w);
                          if (unreliable[j][size_t(iv) * W + iu]) continue;
                          const Vector3f C = v.Center().cast<float>();
                          const Vector3f to_cam = (C - hit.position).normalized();
                          if (std::abs(hit.normal.dot(to_cam)) < min_cos) continue;
                          if (!tracer_.Visible(C, hit.position)) continue;
                          cand.track.push_back({uint32_t(j), u, w});
                        }
                        if (cand.track.size() < 2) continue;
                        const Vector3f linear = tracer_.Shade(hit, eye) * float(options_.exposure);
                        for (int k = 0; k < 3; ++k) cand.rgb[size_t(k)] = QuantizeTo8Bit(Encode(linear[k]));
                        cand.xyz = X;
                        cand.valid = true;
                      }
                    });
  uint64_t next_id = 1;
  for (const auto& cands : per_view) {
    for (const Candidate& c : cands) {
      if (!c.valid) continue;
      Point3D p;
      p.point3D_id = next_id++;
      p.xyz = {c.xyz.x(), c.xyz.y(), c.xyz.z()};
      p.rgb = c.rgb;
      p.error = 0.0;  // observations are exact projections
      for (const Observation& o : c.track) {
        Image& image = model.images.at(o.image_index + 1);
        Point2D pt;
        pt.x = o.u;
        pt.y = o.v;
        pt.point3D_id = p.point3D_id;
        p.track.push_back({image.image_id, uint32_t(image.points2D.size())});
        image.points2D.push_back(pt);
      }
      model.points3D[p.point3D_id] = std::move(p);
    }
  }
  return model;
}

nlohmann::ordered_json SceneSynthesizer::WriteMeanExtinction(const fs::path& stage) const {
  // The static part of the smoke is what a medium without per-view drift can recover, so
  // the reference is the field averaged over the train captures' states.
  std::vector<float> times;
  for (const Capture& c : captures_) {
    if (!c.is_test) times.push_back(float(c.sequence));
  }
  const BakedExtinction mean = smoke_.MeanBake(times, kExtinctionSpacing);
  FloatImage slices(mean.nx, mean.ny * mean.nz);
  slices.data = mean.values;  // [z][y][x]: the z slices stack top to bottom
  EnsureDirectory(stage / "smoke");
  WriteFloatTiff(stage / "smoke" / "extinction.tiff", slices);
  return {{"path", "smoke/extinction.tiff"},
          {"units", "1/m"},
          {"origin", {mean.origin.x(), mean.origin.y(), mean.origin.z()}},
          {"spacing", mean.spacing},
          {"size", {mean.nx, mean.ny, mean.nz}},
          {"averaged_over", "the train captures' smoke states"}};
}

SynthesisResult SceneSynthesizer::Write(const fs::path& output_path, std::ostream* log) const {
  using Clock = std::chrono::steady_clock;
  const auto start = Clock::now();
  auto seconds = [&] { return std::chrono::duration<double>(Clock::now() - start).count(); };
  EnsureDirectory(output_path);
  const fs::path final_dir = output_path / options_.scene_name;
  const fs::path stage = output_path / (options_.scene_name + ".partial");
  std::error_code ec;
  fs::remove_all(stage, ec);
  for (const char* sub : {"train", "val", "test", "depth/train", "depth/test", "transmission/train", "sparse/0"}) {
    EnsureDirectory(stage / sub);
  }
  JpegOptions jpeg;
  jpeg.quality = options_.jpeg_quality;

  std::vector<std::vector<uint8_t>> unreliable;
  std::vector<View> train_views, val_views, test_views;
  StatisticsAccumulator statistics;
  double sum_T = 0;
  size_t num_T = 0;
  for (size_t i = 0; i < captures_.size(); ++i) {
    const Capture& c = captures_[i];
    RenderedView r = Render(i, !c.is_test);
    const std::string stem = Stem(c.view.name);
    if (c.is_test) {
      WriteJpeg(stage / "test" / c.view.name, r.clean, jpeg);
      WriteFloatTiff(stage / "depth/test" / (stem + ".tiff"), r.depth);
      View v = c.view;
      test_views.push_back(v);
    } else {
      WriteJpeg(stage / "train" / c.view.name, r.smoky, jpeg);
      WriteJpeg(stage / "val" / c.view.name, r.clean, jpeg);
      WriteFloatTiff(stage / "depth/train" / (stem + ".tiff"), r.depth);
      WriteFloatTiff(stage / "transmission/train" / (stem + ".tiff"), r.transmission);
      statistics.Add(r.smoky, r.clean);
      for (float t : r.transmission.data) sum_T += t;
      num_T += r.transmission.data.size();
      unreliable.push_back(std::move(r.unreliable));
      train_views.push_back(c.view);
    }
    if (log) {
      char line[160];
      std::snprintf(line, sizeof(line), "  rendered %s (%s) %3zu/%zu  %.1f s\n", c.view.name.c_str(),
                    c.is_test ? "test" : "train", i + 1, captures_.size(), seconds());
      *log << line << std::flush;
    }
  }
  nlohmann::ordered_json extinction;
  if (smoke_.params().density > 0.f) extinction = WriteMeanExtinction(stage);
  const Reconstruction model = SparseModel(unreliable);
  WriteReconstructionBinary(model, stage / "sparse/0");
  WriteReconstructionText(model, stage / "sparse/0");
  WriteTransforms(TransformsFromViews(train_views, "train/"), stage / "transforms_train.json");
  WriteTransforms(TransformsFromViews(train_views, "val/"), stage / "transforms_val.json");
  WriteTransforms(TransformsFromViews(test_views, "test/"), stage / "transforms_test.json");
  const ModelStatistics stats = ComputeModelStatistics(model);

  nlohmann::ordered_json j;
  j["generator"] = "smokegs synthesize_scene";
  j["format_version"] = 1;
  j["seed"] = options_.seed;
  j["options"] = options_.ToJson();
  j["layout"] = LayoutJson();
  j["camera"] = {{"model", "PINHOLE"},
                 {"width", options_.width},
                 {"height", options_.height},
                 {"fx", train_views[0].camera.fx},
                 {"fy", train_views[0].camera.fy},
                 {"cx", train_views[0].camera.cx},
                 {"cy", train_views[0].camera.cy}};
  j["captures"] = nlohmann::ordered_json::array();
  for (const Capture& c : captures_) {
    const Vector3d C = c.view.Center();
    j["captures"].push_back({{"name", c.view.name},
                             {"split", c.is_test ? "test" : "train"},
                             {"smoke_time", c.sequence},
                             {"centre", {C.x(), C.y(), C.z()}}});
  }
  j["scene"] = scene().ToJson();
  j["smoke"] = smoke_.ToJson();
  j["sparse_model"] = {{"num_images", stats.num_images},
                       {"num_points3D", stats.num_points3D},
                       {"num_observations", stats.num_observations},
                       {"mean_track_length", stats.mean_track_length}};
  if (!extinction.is_null()) j["extinction"] = extinction;
  j["mean_train_transmission"] = num_T ? sum_T / double(num_T) : 1.0;
  j["look"] = MakeSceneLook(options_).ToJson();
  const ImageStatistics image_statistics = statistics.Finish();
  j["image_statistics"] = image_statistics.ToJson();
  WriteFileAtomic(stage / "scene.json", j.dump(2) + "\n");

  SwapIntoPlace(stage, final_dir, output_path / (options_.scene_name + ".old"));
  SynthesisResult result;
  result.scene_dir = final_dir;
  result.num_points3D = stats.num_points3D;
  result.num_observations = stats.num_observations;
  result.mean_transmission = num_T ? sum_T / double(num_T) : 1.0;
  result.statistics = image_statistics;
  if (log) *log << SummaryLines(result, seconds()) << std::flush;
  return result;
}

}  // namespace smokegs::synth
