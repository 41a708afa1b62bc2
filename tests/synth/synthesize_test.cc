#include "smokegs/synth/synthesize.h"

#include <cmath>
#include <filesystem>
#include <map>
#include <set>

#include <gtest/gtest.h>
#include <tbb/global_control.h>
#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include "smokegs/eval/metrics.h"
#include "smokegs/io/colmap_model.h"
#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/image.h"
#include "smokegs/io/scene.h"
#include "smokegs/io/transforms.h"
#include "test_util.h"

namespace smokegs::synth {
namespace {

namespace fs = std::filesystem;

SynthOptions Tiny(int seed = 0) {
  SynthOptions o;
  o.preset = "tiny";
  o.seed = seed;
  return o;
}

// Every regular file below `dir`, relative path -> bytes.
std::map<std::string, std::string> ReadTree(const fs::path& dir) {
  std::map<std::string, std::string> files;
  for (const auto& entry : fs::recursive_directory_iterator(dir)) {
    if (entry.is_regular_file()) {
      files[fs::relative(entry.path(), dir).string()] = ReadFileToString(entry.path());
    }
  }
  return files;
}

TEST(SynthOptions, PresetsResolveAndBadValuesThrow) {
  struct Expect {
    const char* name;
    int w, h, n, m;
  };
  for (const Expect& e :
       {Expect{"tiny", 96, 64, 6, 2}, Expect{"small", 320, 240, 16, 4}, Expect{"default", 640, 480, 24, 4},
        Expect{"realx3d", 1800, 1200, 24, 4}, Expect{"bench", 320, 240, 20, 4}}) {
    SynthOptions o;
    o.preset = e.name;
    const SynthOptions r = o.Resolved();
    EXPECT_EQ(r.width, e.w) << e.name;
    EXPECT_EQ(r.height, e.h) << e.name;
    EXPECT_EQ(r.num_train, e.n) << e.name;
    EXPECT_EQ(r.num_test, e.m) << e.name;
  }
  SynthOptions o = Tiny();
  o.num_test = 0;
  EXPECT_EQ(o.Resolved().num_test, 0);
  auto throws = [](auto mutate) {
    SynthOptions bad = Tiny();
    mutate(bad);
    EXPECT_THROW(bad.Resolved(), Error);
  };
  throws([](SynthOptions& b) { b.preset = "huge"; });
  throws([](SynthOptions& b) { b.smoke = "fog"; });
  EXPECT_EQ(test::ErrorMessage([] { ParseEnum(Looks(), "noir", "--Synth.look"); }),
            "--Synth.look must be realistic or classic, not 'noir'");
  throws([](SynthOptions& b) { b.density = -1; });
  throws([](SynthOptions& b) { b.width = 100; });  // height missing
  throws([](SynthOptions& b) { b.num_train = 1; });
  throws([](SynthOptions& b) { b.scene_name = "a/b"; });
  throws([](SynthOptions& b) { b.jpeg_quality = 0; });
  EXPECT_LT(SmokeLevelDensity("haze"), SmokeLevelDensity("light"));
  EXPECT_LT(SmokeLevelDensity("medium"), SmokeLevelDensity("heavy"));
  EXPECT_LT(SmokeLevelDensity("heavy"), SmokeLevelDensity("dense"));
}

TEST(MakeCaptures, TestViewsLieBetweenTrainViewsAndFaceTheScene) {
  SynthOptions o;
  o.preset = "small";
  const SynthOptions r = o.Resolved();
  const RoomScene scene = BuildRoomScene(0);
  const std::vector<Capture> captures = MakeCaptures(r, scene);
  ASSERT_EQ(captures.size(), 20u);
  int tests = 0;
  std::set<std::string> names;
  for (size_t i = 0; i < captures.size(); ++i) {
    const Capture& c = captures[i];
    names.insert(c.view.name);
    EXPECT_NEAR(c.view.R.determinant(), 1.0, 1e-9);
    // The table centre projects near the image centre.
    const Eigen::Vector3d x = c.view.R * scene.look_at.cast<double>() + c.view.t;
    ASSERT_GT(x.z(), 1.0);
    const double u = c.view.camera.fx * x.x() / x.z() + c.view.camera.cx;
    const double v = c.view.camera.fy * x.y() / x.z() + c.view.camera.cy;
    EXPECT_GT(u, 0.2 * r.width);
    EXPECT_LT(u, 0.8 * r.width);
    EXPECT_GT(v, 0.1 * r.height);
    EXPECT_LT(v, 0.9 * r.height);
    // Inside the room.
    const Eigen::Vector3f C = c.view.Center().cast<float>();
    EXPECT_TRUE((C.array() > scene.room_min.array()).all() && (C.array() < scene.room_max.array()).all());
    if (!c.is_test) continue;
    ++tests;
    ASSERT_GT(i, 0u);
    ASSERT_LT(i + 1, captures.size());
    EXPECT_FALSE(captures[i - 1].is_test);
    EXPECT_FALSE(captures[i + 1].is_test);
    // Strictly between its neighbours, never at a train pose.
    for (const Capture& other : captures) {
      if (&other != &c) {
        EXPECT_GT((other.view.Center() - c.view.Center()).norm(), 0.05);
      }
    }
  }
  EXPECT_EQ(tests, 4);
  EXPECT_EQ(names.size(), captures.size());
}

TEST(SmokeField, DriftsBetweenCapturesAndAirlightVaries) {
  const RoomScene scene = BuildRoomScene(3);
  SmokeParams p;
  const SmokeField smoke(p, scene, 3);
  double diff = 0, sum = 0;
  Eigen::Vector3f lo = Eigen::Vector3f::Constant(1e9f), hi = Eigen::Vector3f::Constant(-1e9f);
  int n = 0;
  for (float x = -3.f; x <= 3.f; x += 0.37f) {
    for (float y = -3.f; y <= 3.f; y += 0.41f) {
      for (float z = 0.1f; z <= 2.8f; z += 0.3f) {
        const Eigen::Vector3f q(x, y, z);
        const float a = smoke.Extinction(q, 0.f), b = smoke.Extinction(q, 1.f);
        EXPECT_GE(a, 0.f);
        diff += std::abs(a - b);
        sum += a;
        const Eigen::Vector3f A = smoke.Airlight(q);
        lo = lo.cwiseMin(A);
        hi = hi.cwiseMax(A);
        ++n;
      }
    }
  }
  EXPECT_GT(diff / sum, 0.05);            // the state changes between consecutive captures
  EXPECT_LT(diff / sum, 1.0);             // ... but only slightly
  EXPECT_GT((hi - lo).maxCoeff(), 0.1f);  // non-uniform airlight colour
  // The floor layer: denser low than high on average.
  double low = 0, high = 0;
  for (float x = -2.f; x <= 2.f; x += 0.1f) {
    low += smoke.Extinction({x, 3.1f, 0.1f}, 0.f);
    high += smoke.Extinction({x, 3.1f, 2.5f}, 0.f);
  }
  EXPECT_GT(low, 1.5 * high);
  // The baked grid agrees with the analytic field.
  const BakedExtinction baked = smoke.Bake(2.f);
  double err = 0, ref = 0;
  for (float x = -3.f; x <= 3.f; x += 0.173f) {
    for (float z = 0.2f; z <= 2.8f; z += 0.21f) {
      const Eigen::Vector3f q(x, 0.37f * x, z);
      err += std::abs(baked.Sample(q) - smoke.Extinction(q, 2.f));
      ref += smoke.Extinction(q, 2.f);
    }
  }
  EXPECT_LT(err / ref, 0.1);
}

TEST(SceneSynthesizer, RenderIsThreadCountIndependentAndDepthIsCameraZ) {
  const SceneSynthesizer synth(Tiny(5));
  const RenderedView a = synth.Render(0, true);
  RenderedView b;
  {
    tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1);
    b = synth.Render(0, true);
  }
  EXPECT_EQ(a.clean.data, b.clean.data);
  EXPECT_EQ(a.smoky.data, b.smoky.data);
  EXPECT_EQ(a.depth.data, b.depth.data);
  EXPECT_EQ(a.transmission.data, b.transmission.data);
  // Closed room: every pixel sees a surface; depth = camera z of the centre ray.
  const View& view = synth.captures()[0].view;
  for (int y = 0; y < a.depth.height; y += 7) {
    for (int x = 0; x < a.depth.width; x += 5) {
      const float z = a.depth.at(x, y);
      ASSERT_GT(z, 0.f);
      const Eigen::Vector3d d_cam((x + 0.5 - view.camera.cx) / view.camera.fx,
                                  (y + 0.5 - view.camera.cy) / view.camera.fy, 1.0);
      const Eigen::Vector3f dir = (view.R.transpose() * d_cam.normalized()).cast<float>();
      const SurfaceHit hit = synth.tracer().Trace(view.Center().cast<float>(), dir);
      ASSERT_TRUE(hit.valid);
      const Eigen::Vector3d xc = view.R * hit.position.cast<double>() + view.t;
      EXPECT_NEAR(z, xc.z(), 1e-4 * xc.z());
      const float T = a.transmission.at(x, y);
      EXPECT_GT(T, 0.f);
      EXPECT_LE(T, 1.f);
    }
  }
  // Transmission falls with depth (smoke accumulates along the ray).
  double near_T = 0, far_T = 0;
  int near_n = 0, far_n = 0;
  for (size_t i = 0; i < a.depth.data.size(); ++i) {
    if (a.depth.data[i] < 2.5f) near_T += a.transmission.data[i], ++near_n;
    if (a.depth.data[i] > 4.5f) far_T += a.transmission.data[i], ++far_n;
  }
  ASSERT_GT(near_n, 0);
  ASSERT_GT(far_n, 0);
  EXPECT_GT(near_T / near_n, far_T / far_n + 0.05);
}

TEST(SceneSynthesizer, SameSeedIsByteIdenticalDifferentSeedDiffers) {
  test::TempDir dir("synth_determinism");
  const SynthesisResult a = SceneSynthesizer(Tiny(7)).Write(dir / "a");
  {
    tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1);
    SceneSynthesizer(Tiny(7)).Write(dir / "b");
  }
  SceneSynthesizer(Tiny(8)).Write(dir / "c");
  const auto ta = ReadTree(a.scene_dir), tb = ReadTree(dir / "b" / "SmokeRoom"), tc = ReadTree(dir / "c" / "SmokeRoom");
  ASSERT_GT(ta.size(), 30u);
  ASSERT_EQ(ta.size(), tb.size());
  for (const auto& [name, bytes] : ta) {
    ASSERT_TRUE(tb.count(name)) << name;
    EXPECT_TRUE(bytes == tb.at(name)) << name << " differs between two runs with the same seed";
  }
  int differing = 0;
  for (const auto& [name, bytes] : ta) {
    if (!tc.count(name) || tc.at(name) != bytes) ++differing;
  }
  EXPECT_TRUE(tc.at("train/0001.JPG") != ta.at("train/0001.JPG"));
  EXPECT_TRUE(tc.at("scene.json") != ta.at("scene.json"));
  EXPECT_GT(differing, int(ta.size()) / 2);
  // No staging leftovers.
  EXPECT_FALSE(fs::exists(dir / "a" / "SmokeRoom.partial"));
  // Rewriting replaces the scene in place.
  SceneSynthesizer(Tiny(7)).Write(dir / "a");
  EXPECT_EQ(ReadTree(a.scene_dir).size(), ta.size());
}

TEST(SceneSynthesizer, WritesTheMeanExtinctionOfTheTrainCapturesOnlyForSmokyScenes) {
  test::TempDir dir("synth_extinction");
  const SceneSynthesizer synth(Tiny(2));
  const SynthesisResult result = synth.Write(dir / "smoky");
  const auto json = nlohmann::json::parse(ReadFileToString(result.scene_dir / "scene.json"));
  ASSERT_TRUE(json.contains("extinction")) << json.dump();
  const auto& e = json["extinction"];
  const int nx = e["size"][0], ny = e["size"][1], nz = e["size"][2];
  const FloatImage slices = ReadFloatTiff(result.scene_dir / e["path"].get<std::string>());
  ASSERT_EQ(slices.width, nx);
  ASSERT_EQ(slices.height, ny * nz);
  EXPECT_FLOAT_EQ(e["spacing"].get<float>(), kExtinctionSpacing);
  // A node is the field's mean over the train captures' smoke states (the test captures' excluded).
  std::vector<float> times;
  for (const Capture& c : synth.captures()) {
    if (!c.is_test) times.push_back(float(c.sequence));
  }
  ASSERT_LT(times.size(), synth.captures().size());
  const int ix = nx / 3, iy = ny / 2, iz = nz / 4;
  const Eigen::Vector3f x = Eigen::Vector3f(e["origin"][0], e["origin"][1], e["origin"][2]) +
                            kExtinctionSpacing * Eigen::Vector3f(float(ix), float(iy), float(iz));
  double mean = 0;
  for (float t : times) mean += synth.smoke().Extinction(x, t) / double(times.size());
  EXPECT_NEAR(slices.at(ix, iz * ny + iy), mean, 1e-4 * (1 + mean));
  EXPECT_GT(mean, 0.0);

  SynthOptions clean = Tiny(2);
  clean.density = 0;
  const SynthesisResult none = SceneSynthesizer(clean).Write(dir / "clean");
  EXPECT_FALSE(nlohmann::json::parse(ReadFileToString(none.scene_dir / "scene.json")).contains("extinction"));
  EXPECT_FALSE(fs::exists(none.scene_dir / "smoke"));
}

// The done-when check: the COLMAP model agrees with the depth maps.
void CheckModelAgainstDepth(const fs::path& scene_dir, size_t min_points) {
  const Reconstruction bin = ReadReconstructionBinary(scene_dir / "sparse/0");
  const Reconstruction txt = ReadReconstructionText(scene_dir / "sparse/0");
  ASSERT_EQ(bin.points3D.size(), txt.points3D.size());
  ASSERT_EQ(bin.images.size(), txt.images.size());
  ASSERT_GE(bin.points3D.size(), min_points);
  bin.Validate("synthetic model");
  std::map<uint32_t, FloatImage> depth;
  for (const auto& [id, image] : bin.images) {
    depth[id] = ReadFloatTiff(scene_dir / "depth/train" / (fs::path(image.name).stem().string() + ".tiff"));
  }
  size_t observations = 0;
  double worst_px = 0, worst_rel = 0;
  for (const auto& [pid, point] : bin.points3D) {
    ASSERT_GE(point.track.size(), 2u);
    const Eigen::Vector3d X(point.xyz[0], point.xyz[1], point.xyz[2]);
    for (const TrackElement& el : point.track) {
      const View view = bin.ViewOf(el.image_id);
      const Point2D& p2 = bin.images.at(el.image_id).points2D.at(el.point2D_idx);
      ASSERT_EQ(p2.point3D_id, pid);
      const Eigen::Vector3d xc = view.R * X + view.t;
      const double u = view.camera.fx * xc.x() / xc.z() + view.camera.cx;
      const double v = view.camera.fy * xc.y() / xc.z() + view.camera.cy;
      const double px = std::hypot(u - p2.x, v - p2.y);
      worst_px = std::max(worst_px, px);
      EXPECT_LT(px, 0.5) << "point " << pid << " in image " << el.image_id;
      const FloatImage& d = depth.at(el.image_id);
      const int ix = int(std::floor(p2.x)), iy = int(std::floor(p2.y));
      ASSERT_TRUE(ix >= 0 && iy >= 0 && ix < d.width && iy < d.height);
      const double rel = std::abs(d.at(ix, iy) - xc.z()) / xc.z();
      worst_rel = std::max(worst_rel, rel);
      EXPECT_LT(rel, 0.01) << "point " << pid << " in image " << el.image_id << ": depth map " << d.at(ix, iy)
                           << " vs point z " << xc.z();
      ++observations;
    }
  }
  std::printf("[ model ] %zu points3D, %zu observations, worst reprojection %.3g px, worst depth error %.3g %%\n",
              bin.points3D.size(), observations, worst_px, 100 * worst_rel);
}

TEST(SceneSynthesizer, ModelAgreesWithDepthMapsAndLoadsAsRealX3D) {
  test::TempDir dir("synth_model");
  const SynthesisResult result = SceneSynthesizer(Tiny(1)).Write(dir.path());
  CheckModelAgainstDepth(result.scene_dir, 50);
  const Scene scene = LoadRealX3DScene(result.scene_dir);
  EXPECT_EQ(scene.train_views.size(), 6u);
  EXPECT_EQ(scene.test_views.size(), 2u);
  EXPECT_TRUE(scene.HasCleanTrain());
  EXPECT_TRUE(scene.HasTestImages());
  ASSERT_TRUE(scene.sparse.has_value());
  EXPECT_EQ(scene.points.size(), result.num_points3D);
  // transforms_train.json and the sparse model describe the same cameras.
  for (const View& v : scene.train_views) {
    const Image* image = scene.sparse->FindImageByName(v.name);
    ASSERT_NE(image, nullptr) << v.name;
    const View m = scene.sparse->ViewOf(image->image_id);
    EXPECT_LT((m.R - v.R).norm(), 1e-9) << v.name;
    EXPECT_LT((m.t - v.t).norm(), 1e-9) << v.name;
    EXPECT_TRUE(fs::exists(result.scene_dir / "transmission/train" / (fs::path(v.name).stem().string() + ".tiff")));
  }
  for (const View& v : scene.test_views) {
    EXPECT_TRUE(fs::exists(result.scene_dir / "depth/test" / (fs::path(v.name).stem().string() + ".tiff")));
    EXPECT_EQ(scene.sparse->FindImageByName(v.name), nullptr) << "test view in the train model";
  }
}

TEST(SceneSynthesizer, SmallModelAgreesWithDepthMaps) {
  test::TempDir dir("synth_model_small");
  SynthOptions o;
  o.preset = "small";
  o.num_train = 5;
  o.num_test = 0;
  o.smoke = "none";
  CheckModelAgainstDepth(SceneSynthesizer(o).Write(dir.path()).scene_dir, 1000);
}

double MeanPsnr(const fs::path& scene_dir) {
  double sum = 0;
  int n = 0;
  for (const fs::path& p : ListImageFiles(scene_dir / "train")) {
    sum += eval::Psnr(ReadImage(p), ReadImage(scene_dir / "val" / p.filename()));
    ++n;
  }
  return sum / n;
}

// The done-when check: PSNR(smoky train, clean val) in the real benchmark's regime at
// the default density, lower for heavier smoke. Measured on the small preset's images.
TEST(SceneSynthesizer, SmokyVersusCleanPsnrFollowsDensity) {
  test::TempDir dir("synth_psnr");
  std::map<std::string, double> psnr;
  std::map<std::string, ImageStatistics> stats;
  for (const char* level : {"light", "medium", "heavy"}) {
    SynthOptions o;
    o.preset = "small";
    o.num_train = 4;
    o.num_test = 0;
    o.smoke = level;
    o.scene_name = level;
    const SynthesisResult result = SceneSynthesizer(o).Write(dir.path());
    psnr[level] = MeanPsnr(result.scene_dir);
    stats[level] = result.statistics;
    std::printf("[ psnr ] %-6s %.2f dB, black level smoky %.3f clean %.3f\n", level, psnr[level],
                result.statistics.smoky_black_level, result.statistics.clean_black_level);
  }
  EXPECT_GT(psnr["medium"], 9.0);
  EXPECT_LT(psnr["medium"], 14.0);
  EXPECT_GT(psnr["light"], psnr["medium"] + 1.0);
  EXPECT_LT(psnr["heavy"], psnr["medium"] - 1.0);
  // The veil lifts the black level with the density; the clean frames are the same scene.
  EXPECT_GT(stats["medium"].smoky_black_level, stats["light"].smoky_black_level + 0.02);
  EXPECT_GT(stats["heavy"].smoky_black_level, stats["medium"].smoky_black_level + 0.02);
  EXPECT_GT(stats["light"].smoky_black_level, stats["light"].clean_black_level);
  EXPECT_NEAR(stats["light"].clean_black_level, stats["heavy"].clean_black_level, 1e-9);
  const auto scene = nlohmann::json::parse(ReadFileToString(dir.path() / "heavy" / "scene.json"));
  EXPECT_NEAR(scene["image_statistics"]["smoky_black_level"].get<double>(), stats["heavy"].smoky_black_level, 1e-9);
}

// The 1st percentile of the darkest channel: 2 % of black pixels make it 0, the darkest
// channel counts (not the mean), and an empty image gives 0.
TEST(BlackLevel, IsTheFirstPercentileOfTheDarkestChannel) {
  RgbImage image(20, 10);
  for (size_t p = 0; p < image.num_pixels(); ++p) {
    image.data[3 * p] = 0.9f, image.data[3 * p + 1] = 0.3f, image.data[3 * p + 2] = 0.6f;
  }
  EXPECT_FLOAT_EQ(float(BlackLevel(image)), 0.3f);
  for (size_t p = 0; p < 4; ++p) image.data[3 * p + 1] = 0.f;  // 2 % of the 200 pixels
  EXPECT_FLOAT_EQ(float(BlackLevel(image)), 0.f);
  EXPECT_EQ(BlackLevel(RgbImage()), 0.0);
}

// --Synth.albedo_floor / --Synth.light_power_scale override the look; the clean frames of
// the realistic look without its albedo floor get darker blacks and more contrast.
TEST(SceneLook, AlbedoFloorAndLightPowerOverrideTheLook) {
  SynthOptions o;
  o.preset = "bench";
  o.seed = 2;
  const SceneLook look = MakeSceneLook(o.Resolved());
  EXPECT_FLOAT_EQ(look.albedo_floor, 0.13f);
  o.albedo_floor = 0;
  o.light_power_scale = 2;
  const SceneLook dark = MakeSceneLook(o.Resolved());
  EXPECT_EQ(dark.albedo_floor, 0.f);
  EXPECT_FLOAT_EQ(dark.lighting.power, 2 * look.lighting.power);
  EXPECT_EQ(dark.density_scale, look.density_scale);  // the seed's draws are the same
  o.albedo_floor = 1;
  EXPECT_THROW(o.Check(), Error);
  o.albedo_floor = -1;
  o.light_power_scale = 0;
  EXPECT_THROW(o.Check(), Error);

  test::TempDir dir("synth_floor");
  std::map<double, ImageStatistics> stats;
  for (double floor : {-1.0, 0.0}) {
    SynthOptions s;
    s.preset = "tiny";
    s.num_test = 0;
    s.albedo_floor = floor;
    s.scene_name = floor < 0 ? "look" : "floor0";
    stats[floor] = SceneSynthesizer(s).Write(dir.path()).statistics;
  }
  std::printf("[ floor ] clean black level %.3f -> %.3f, std %.3f -> %.3f\n", stats[-1].clean_black_level,
              stats[0].clean_black_level, stats[-1].clean_std, stats[0].clean_std);
  EXPECT_LT(stats[0].clean_black_level, stats[-1].clean_black_level - 0.05);
  EXPECT_GT(stats[0].clean_std, stats[-1].clean_std);
}

TEST(SceneLook, BenchVariesWithTheSeedAndKeepsTheLayout) {
  SynthOptions o;
  o.preset = "bench";
  std::set<double> densities;
  for (int seed = 0; seed < 6; ++seed) {
    o.seed = seed;
    const SceneLook look = MakeSceneLook(o.Resolved());
    densities.insert(look.density_scale);
    EXPECT_EQ(look.ToJson().dump(), MakeSceneLook(o.Resolved()).ToJson().dump());  // a function of the seed
  }
  EXPECT_EQ(densities.size(), 6u);
  // The realistic look alone does not depend on the seed; the classic look is the old one.
  SynthOptions a, b;
  a.preset = b.preset = "default";
  b.seed = 5;
  EXPECT_EQ(MakeSceneLook(a.Resolved()).ToJson().dump(), MakeSceneLook(b.Resolved()).ToJson().dump());
  a.look = Look::kClassic;
  const SceneLook classic = MakeSceneLook(a.Resolved());
  EXPECT_EQ(classic.lighting.window_radiance, 0.f);
  EXPECT_EQ(classic.airlight_a, SmokeParams().airlight_a);
  EXPECT_EQ(classic.density_scale, 1.0);
  // The layout of a seed is the same whatever the look: the emitters come on top.
  o = Tiny(4);
  o.preset = "bench";
  const SceneSynthesizer bench(o);
  o.look = Look::kClassic;
  o.preset = "tiny";
  const SceneSynthesizer plain(o);
  std::vector<std::string> bench_names, plain_names;
  for (const SceneObject& obj : bench.scene().objects) {
    if (obj.material.emission.isZero()) bench_names.push_back(obj.name);
  }
  for (const SceneObject& obj : plain.scene().objects) plain_names.push_back(obj.name);
  EXPECT_EQ(bench_names, plain_names);
  EXPECT_GT(bench.scene().objects.size(), plain.scene().objects.size());
}

TEST(SynthesizeSceneCommand, WritesTheLayoutAndRejectsBadOptions) {
  test::TempDir dir("synth_cli");
  std::string output;
  const std::string bin = test::SmokegsBinary();
  ASSERT_EQ(test::RunCommand(bin + " synthesize_scene --output_path " + dir.path().string() +
                                 " --preset tiny --seed 3 --Synth.density 0.5 --Synth.scene_name Room",
                             &output),
            0)
      << output;
  const fs::path scene = dir / "Room";
  for (const char* f : {"train/0001.JPG", "val/0001.JPG", "transforms_train.json", "transforms_val.json",
                        "transforms_test.json", "sparse/0/cameras.bin", "sparse/0/images.txt", "sparse/0/points3D.bin",
                        "depth/train/0001.tiff", "transmission/train/0001.tiff", "scene.json"}) {
    EXPECT_TRUE(fs::exists(scene / f)) << f;
  }
  EXPECT_EQ(ListImageFiles(scene / "train").size(), 6u);
  EXPECT_EQ(ListImageFiles(scene / "test").size(), 2u);
  const std::string json = ReadFileToString(scene / "scene.json");
  EXPECT_NE(json.find("\"seed\": 3"), std::string::npos);
  EXPECT_NE(json.find("\"density\": 0.5"), std::string::npos);
  EXPECT_NE(
      test::RunCommand(bin + " synthesize_scene --output_path " + dir.path().string() + " --preset huge", &output), 0);
  EXPECT_NE(output.find("preset 'huge'"), std::string::npos) << output;
}

}  // namespace
}  // namespace smokegs::synth

namespace smokegs::synth {
namespace {

// The done-when check with the real COLMAP: SIFT + exhaustive matching + incremental
// mapping (CPU, headless) on the clean val/ images of the `small` preset registers
// >= 90 % of them, and the recovered camera centres match the ground truth up to a
// similarity. Takes about half a minute on 2 cores; skipped without `colmap`.
TEST(SceneSynthesizer, ColmapRegistersSmallValImages) {
  if (!test::HaveProgram("colmap")) GTEST_SKIP() << "colmap is not on PATH";
  test::TempDir dir("synth_colmap");
  SynthOptions o;
  o.preset = "small";
  o.smoke = "none";  // val/ does not depend on the smoke; skip marching it
  const SynthesisResult result = SceneSynthesizer(o).Write(dir.path());
  const fs::path ws = dir / "colmap";
  fs::create_directories(ws / "sparse");
  const std::string env = "QT_QPA_PLATFORM=offscreen ";
  const std::string db = (ws / "database.db").string(), images = (result.scene_dir / "val").string();
  std::string log;
  ASSERT_EQ(test::RunCommand(env + "colmap feature_extractor --database_path " + db + " --image_path " + images +
                                 " --ImageReader.single_camera 1 --ImageReader.camera_model PINHOLE"
                                 " --SiftExtraction.use_gpu 0",
                             &log),
            0)
      << log;
  ASSERT_EQ(
      test::RunCommand(env + "colmap exhaustive_matcher --database_path " + db + " --SiftMatching.use_gpu 0", &log), 0)
      << log;
  ASSERT_EQ(test::RunCommand(env + "colmap mapper --database_path " + db + " --image_path " + images +
                                 " --output_path " + (ws / "sparse").string(),
                             &log),
            0)
      << log;
  Reconstruction best;
  for (const auto& entry : fs::directory_iterator(ws / "sparse")) {
    Reconstruction model = ReadReconstruction(entry.path());
    if (model.images.size() > best.images.size()) best = std::move(model);
  }
  const Reconstruction truth = ReadReconstruction(result.scene_dir / "sparse/0");
  std::printf("[ colmap ] registered %zu of %zu val images, %zu points\n", best.images.size(), truth.images.size(),
              best.points3D.size());
  EXPECT_GE(double(best.images.size()), 0.9 * double(truth.images.size()));
  // Camera centres agree with the ground truth after a similarity transform.
  Eigen::Matrix3Xd src(3, best.images.size()), dst(3, best.images.size());
  int k = 0;
  for (const auto& [id, image] : best.images) {
    const Image* gt = truth.FindImageByName(image.name);
    ASSERT_NE(gt, nullptr) << image.name;
    src.col(k) = image.Center();
    dst.col(k) = gt->Center();
    ++k;
  }
  ASSERT_GE(k, 3);
  const Eigen::Matrix4d S = Eigen::umeyama(src, dst, true);
  const Eigen::Matrix3Xd aligned = (S.topLeftCorner<3, 3>() * src).colwise() + S.topRightCorner<3, 1>();
  const double rms = std::sqrt((aligned - dst).colwise().squaredNorm().mean());
  const double spread = std::sqrt((dst.colwise() - dst.rowwise().mean()).colwise().squaredNorm().mean());
  std::printf("[ colmap ] camera centre RMS after similarity alignment: %.4f m (%.2f %% of the rig's spread)\n", rms,
              100 * rms / spread);
  EXPECT_LT(rms, 0.02 * spread);
}

}  // namespace
}  // namespace smokegs::synth
