// The airlight from multi-view haze lines (issue 16): the intersection of exact lines, its
// hue under noise, the refusals, the tracks' colour sampling, and the "haze_lines" scope of
// DehazeFolder on a scene with a COLMAP model.
#include "smokegs/dehaze/haze_lines.h"

#include <tbb/global_control.h>

#include <cmath>
#include <random>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "smokegs/dehaze/dehaze_folder.h"
#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/image.h"
#include "test_util.h"

namespace smokegs::dehaze {
namespace {

namespace fs = std::filesystem;

constexpr float kG = 2.2f;
float Encode(float radiance) { return std::pow(std::clamp(radiance, 0.f, 1.f), 1.f / kG); }

// Points with random clean radiance J seen in `views` frames through random transmissions:
// encoded colours (J t + A (1 - t))^(1/2.2), plus noise of `noise` (encoded units).
// `gain_spread` > 0: each view has its own exposure, a gain in 1 +- gain_spread.
std::vector<std::vector<Airlight>> Observations(const Airlight& A, int points, int views, float noise, unsigned seed,
                                                float gain_spread = 0.f) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> J(0.02f, 0.6f), T(0.15f, 0.95f), U(-1.f, 1.f);
  std::normal_distribution<float> N(0.f, 1.f);
  std::vector<float> gain(views);
  for (float& g : gain) g = 1.f + gain_spread * U(rng);
  std::vector<std::vector<Airlight>> colours(points);
  for (auto& samples : colours) {
    const Airlight j = {J(rng), J(rng), J(rng)};
    for (int v = 0; v < views; ++v) {
      const float t = T(rng);
      Airlight c;
      for (int ch = 0; ch < 3; ++ch) c[ch] = Encode(gain[v] * (j[ch] * t + A[ch] * (1 - t))) + noise * N(rng);
      samples.push_back(c);
    }
  }
  return colours;
}

TEST(HazeLines, ExactLinesMeetAtTheAirlight) {
  const Airlight A = {0.7f, 0.55f, 0.4f};  // radiance: a warm veil
  HazeLinesOptions every;
  every.min_spread = 0;  // also the points whose colours barely move
  const HazeLinesFit fit = IntersectHazeLines(Observations(A, 200, 4, 0.f, 1), every);
  EXPECT_EQ(fit.lines, 200u);
  EXPECT_LT(IntersectHazeLines(Observations(A, 200, 4, 0.f, 1), HazeLinesOptions{}).lines, 200u);
  for (int ch = 0; ch < 3; ++ch) EXPECT_NEAR(fit.point[ch], A[ch], 2e-4f) << ch;
  EXPECT_GT(fit.condition, 1e-3);
  EXPECT_GT(fit.alignment, 0.9999);
}

TEST(HazeLines, LinesThatDoNotMeetAreRefused) {
  // Colour changes that are not a veil (random directions per point: shading, exposure)
  // have a least-squares point too, but the lines do not pass near it.
  std::mt19937 rng(9);
  std::uniform_real_distribution<float> U(0.1f, 0.8f), D(-1.f, 1.f);
  std::vector<std::vector<Airlight>> colours(300);
  for (auto& samples : colours) {
    const Airlight m = {U(rng), U(rng), U(rng)}, d = {0.2f * D(rng), 0.2f * D(rng), 0.2f * D(rng)};
    for (float s : {-1.f, 0.f, 1.f}) {
      samples.push_back({Encode(m[0] + s * d[0]), Encode(m[1] + s * d[1]), Encode(m[2] + s * d[2])});
    }
  }
  EXPECT_ERROR_CONTAINS(IntersectHazeLines(colours, HazeLinesOptions{}), "do not meet");
  HazeLinesOptions any;
  any.min_alignment = 0;
  EXPECT_LT(IntersectHazeLines(colours, any).alignment, 0.9);
}

TEST(HazeLines, NoisyLinesKeepTheHue) {
  // With noise the intersection is pulled toward the data (shorter), but its hue holds:
  // this is why AirlightFromHazeLines takes only the hue from it.
  const Airlight A = {0.7f, 0.55f, 0.4f};
  const HazeLinesFit fit = IntersectHazeLines(Observations(A, 2000, 6, 0.01f, 2), HazeLinesOptions{});
  for (int ch = 0; ch < 3; ++ch) {
    EXPECT_NEAR(fit.point[ch] / fit.point[0], A[ch] / A[0], 0.03f) << ch;
  }
  EXPECT_LT(fit.point[0], A[0] + 0.02f);
}

TEST(HazeLines, ExposureChangesBetweenViewsBarelyMoveTheHue) {
  // A camera's auto exposure scales each view's colours: the lines bend toward black a
  // little, the hue of their meeting point stays within a few per cent (+-10 % gains).
  const Airlight A = {0.6f, 0.47f, 0.34f};
  const HazeLinesFit fit = IntersectHazeLines(Observations(A, 3000, 6, 0.f, 4, 0.1f), HazeLinesOptions{});
  for (int ch = 1; ch < 3; ++ch) {
    EXPECT_NEAR(fit.point[ch] / fit.point[0], A[ch] / A[0], 0.03f) << ch;
  }
}

TEST(HazeLines, ClippedStillAndDegenerateInputsAreRefusedOrSkipped) {
  const Airlight A = {0.7f, 0.55f, 0.4f};
  auto colours = Observations(A, 50, 4, 0.f, 3);
  colours[0][1] = {1.f, 0.5f, 0.5f};                           // a clipped sample: that point is skipped
  colours[1] = {colours[1][0], colours[1][0], colours[1][0]};  // no colour change: no line
  colours[2].resize(2);                                        // too few views
  HazeLinesOptions every;
  every.min_spread = 0;
  EXPECT_EQ(IntersectHazeLines(colours, every).lines, 47u);
  colours.resize(4);  // 3 skipped, 1 line left
  EXPECT_ERROR_CONTAINS(IntersectHazeLines(colours, every), "only 1 points");
  // Every point has the same clean colour: one line, repeated, meets nowhere in particular.
  std::vector<std::vector<Airlight>> same(20);
  for (int p = 0; p < 20; ++p) {
    for (float t : {0.3f, 0.6f, 0.9f}) {
      same[p].push_back(
          {Encode(0.2f * t + 0.7f * (1 - t)), Encode(0.3f * t + 0.55f * (1 - t)), Encode(0.1f * t + 0.4f * (1 - t))});
    }
  }
  EXPECT_ERROR_CONTAINS(IntersectHazeLines(same, HazeLinesOptions{}), "parallel");
  HazeLinesOptions bad;
  bad.min_views = 1;
  EXPECT_ERROR_CONTAINS(IntersectHazeLines(same, bad), "min_views");
}

TEST(HazeLines, AirlightTakesTheHueOfTheFitAndTheBrightnessOfTheEstimate) {
  HazeLinesFit fit;
  fit.point = {0.5f, 0.4f, 0.3f};
  const Airlight a = AirlightFromHazeLines(fit, {0.9f, 0.95f, 1.f}, 2.2);
  EXPECT_FLOAT_EQ(a[0], 1.f);
  EXPECT_NEAR(a[1], std::pow(0.8f, 1 / 2.2f), 1e-6f);
  EXPECT_NEAR(a[2], std::pow(0.6f, 1 / 2.2f), 1e-6f);
  fit.point = {0.5f, -0.1f, 0.3f};
  EXPECT_ERROR_CONTAINS(AirlightFromHazeLines(fit, {0.9f, 0.9f, 0.9f}, 2.2), "not a colour");
}

// Frames of 24 x 16 pixels; point p is seen in every frame at its own pixel, with the
// colour of a clean radiance J_p through a transmission that differs per frame.
struct TrackScene {
  Reconstruction model;
  std::vector<Airlight> expected;  // the colour written under each (image, observation)
  TrackScene(const fs::path& dir, const Airlight& A, int frames) {
    std::mt19937 rng(7);
    std::uniform_real_distribution<float> J(0.02f, 0.6f), T(0.15f, 0.95f);
    const int points = 60;
    std::vector<Airlight> clean(points);
    for (auto& j : clean) j = {J(rng), J(rng), J(rng)};
    Camera cam;
    cam.camera_id = 1;
    cam.width = 24;
    cam.height = 16;
    cam.params = {20, 20, 12, 8};
    model.cameras[1] = cam;
    for (int p = 0; p < points; ++p) model.points3D[p + 1].point3D_id = p + 1;
    fs::create_directories(dir / "train");
    for (int f = 0; f < frames; ++f) {
      RgbImage image(24, 16, 0.5f);
      Image im;
      im.image_id = f + 1;
      im.camera_id = 1;
      im.name = "f" + std::to_string(f) + ".png";
      for (int p = 0; p < points; ++p) {
        const int pixel = (p * 5 + f * 11) % (24 * 16);
        const float t = T(rng);
        Point2D obs;
        obs.x = pixel % 24 + 0.5;
        obs.y = pixel / 24 + 0.5;
        obs.point3D_id = p + 1;
        model.points3D[p + 1].track.push_back({im.image_id, uint32_t(im.points2D.size())});
        im.points2D.push_back(obs);
        for (int ch = 0; ch < 3; ++ch) {
          image.data[3 * pixel + ch] = Encode(clean[p][ch] * t + A[ch] * (1 - t));
        }
      }
      WritePng(dir / "train" / im.name, image, 16);
      model.images[im.image_id] = im;
    }
  }
};

TEST(HazeLines, TrackColoursAreTheFramesPixelsUnderTheObservations) {
  test::TempDir tmp("haze_lines_tracks");
  const Airlight A = {0.8f, 0.6f, 0.45f};
  TrackScene scene(tmp.path(), A, 4);
  std::vector<fs::path> frames = ListImageFiles(tmp / "train");
  frames.pop_back();  // a frame not given: its observations are not sampled
  const auto colours = SampleTrackColours(scene.model, frames);
  ASSERT_EQ(colours.size(), 60u);
  for (const auto& c : colours) EXPECT_EQ(c.size(), 3u);
  const RgbImage f0 = ReadImage(tmp / "train" / "f0.png");
  const Point2D& obs = scene.model.images.at(1).points2D[5];
  const size_t i = 3 * (size_t(obs.y) * 24 + size_t(obs.x));
  EXPECT_FLOAT_EQ(colours[5][0][0], f0.data[i]);  // points appear in image order
  const HazeLinesFit fit = IntersectHazeLines(colours, HazeLinesOptions{});
  for (int ch = 0; ch < 3; ++ch) EXPECT_NEAR(fit.point[ch], A[ch], 0.01f) << ch;  // 16-bit quantisation
  // Frames are read in parallel; the samples do not depend on the thread count.
  tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1);
  EXPECT_EQ(SampleTrackColours(scene.model, frames), colours);
}

TEST(DehazeFolderLibrary, HazeLinesScopeTakesTheHueFromTheScenesModel) {
  test::TempDir tmp("haze_lines_scope");
  const fs::path scene_dir = tmp / "scene";
  const Airlight A = {0.8f, 0.6f, 0.45f};
  TrackScene scene(scene_dir, A, 5);
  DehazeFolderOptions f;
  f.image_path = scene_dir;  // a RealX3D-style scene: train/ and sparse/0
  f.output_path = tmp / "out";
  f.progress = false;
  DehazeOptions o;
  o.airlight_scope = AirlightScope::kHazeLines;
  // No model yet: a clear error naming the option.
  EXPECT_ERROR_CONTAINS(DehazeFolder(f, o), "--Dehaze.sparse_path");
  EXPECT_FALSE(fs::exists(tmp / "out" / "airlight.json"));
  WriteReconstructionText(scene.model, scene_dir / "sparse" / "0");
  const DehazeFolderSummary summary = DehazeFolder(f, o);
  const auto doc = nlohmann::json::parse(ReadFileToString(tmp / "out" / "airlight.json"));
  EXPECT_EQ(doc["options"]["Dehaze.airlight_scope"], "haze_lines");
  EXPECT_EQ(doc["haze_lines"]["lines"], 60);
  // One A for every frame: the scene median's brightest channel, the true hue.
  std::vector<Airlight> own;
  for (const auto& [name, a] : doc["frame_airlight"].items()) own.push_back({a[0], a[1], a[2]});
  const Airlight median = MedianAirlight(own);
  const float brightest = std::max({median[0], median[1], median[2]});
  for (const auto& [name, a] : summary.airlight) {
    EXPECT_NEAR(a[0], brightest, 1e-6f) << name;
    EXPECT_NEAR(a[1] / a[0], std::pow(A[1] / A[0], 1 / kG), 0.01f) << name;
    EXPECT_NEAR(a[2] / a[0], std::pow(A[2] / A[0], 1 / kG), 0.01f) << name;
  }
  // "auto" (the default) is the same where the model is; without one, an A per frame.
  o.airlight_scope = AirlightScope::kAuto;
  f.output_path = tmp / "auto";
  EXPECT_EQ(DehazeFolder(f, o).airlight, summary.airlight);
  fs::rename(scene_dir / "sparse", tmp / "model_elsewhere");
  f.output_path = tmp / "auto_no_model";
  const DehazeFolderSummary per_frame = DehazeFolder(f, o);
  const auto doc2 = nlohmann::json::parse(ReadFileToString(tmp / "auto_no_model" / "airlight.json"));
  EXPECT_NE(doc2["haze_lines"]["not_used"].get<std::string>().find("no COLMAP model"), std::string::npos);
  EXPECT_NE(per_frame.airlight.at("f0.png"), per_frame.airlight.at("f1.png"));  // each frame its own
  // A model whose lines do not meet: auto says why and falls back; haze_lines refuses.
  Reconstruction two = scene.model;
  while (two.points3D.size() > 2) two.points3D.erase(std::prev(two.points3D.end()));
  for (auto& [id, image] : two.images) {
    for (Point2D& p : image.points2D) {
      if (p.point3D_id > 2) p.point3D_id = kInvalidPoint3DId;
    }
  }
  WriteReconstructionText(two, tmp / "two");
  f.sparse_path = tmp / "two";
  f.output_path = tmp / "auto_two";
  DehazeFolder(f, o);
  const auto doc3 = nlohmann::json::parse(ReadFileToString(tmp / "auto_two" / "airlight.json"));
  EXPECT_NE(doc3["haze_lines"]["not_used"].get<std::string>().find("only 2 points"), std::string::npos) << doc3;
  o.airlight_scope = AirlightScope::kHazeLines;
  f.output_path = tmp / "lines_two";
  EXPECT_ERROR_CONTAINS(DehazeFolder(f, o), "only 2 points");
  // An explicit model folder wins over the scene's.
  f.sparse_path = tmp / "nowhere";
  f.output_path = tmp / "out2";
  EXPECT_ERROR_CONTAINS(DehazeFolder(f, o), "nowhere");
}

TEST(DehazeFolderLibrary, AutoKeepsThePerFrameAirlightOnARealSmokeFreeCapture) {
  // The fox photographs have no smoke: their colour changes between views are shading and
  // exposure, the lines do not meet (median |cos| 0.91), and auto dehazes them as "frame".
  SMOKEGS_REQUIRE_SHARED("datasets/fox_colmap");
  const fs::path fox = test::SharedDir() / "datasets/fox_colmap";
  test::TempDir tmp("haze_lines_fox");
  DehazeFolderOptions f;
  f.image_path = fox / "images";
  f.sparse_path = fox / "sparse/0";
  f.output_path = tmp / "auto";
  f.progress = false;
  DehazeOptions o;
  const DehazeFolderSummary automatic = DehazeFolder(f, o);
  const auto doc = nlohmann::json::parse(ReadFileToString(tmp / "auto" / "airlight.json"));
  EXPECT_NE(doc["haze_lines"]["not_used"].get<std::string>().find("do not meet"), std::string::npos) << doc;
  o.airlight_scope = AirlightScope::kFrame;
  f.output_path = tmp / "frame";
  EXPECT_EQ(DehazeFolder(f, o).airlight, automatic.airlight);
}

TEST(DehazeCli, HazeLinesScopeReadsTheGivenModel) {
  if (!fs::exists(test::SmokegsBinary())) GTEST_SKIP() << "smokegs binary not built";
  test::TempDir tmp("haze_lines_cli");
  TrackScene scene(tmp / "scene", {0.8f, 0.6f, 0.45f}, 4);
  WriteReconstructionText(scene.model, tmp / "model");
  const std::string cmd = test::SmokegsBinary() + " dehaze --image_path " + (tmp / "scene").string() +
                          " --output_path " + (tmp / "out").string() + " --Dehaze.airlight_scope haze_lines";
  std::string out;
  EXPECT_NE(test::RunCommand(cmd, &out), 0);
  EXPECT_NE(out.find("--Dehaze.sparse_path"), std::string::npos) << out;
  ASSERT_EQ(test::RunCommand(cmd + " --Dehaze.sparse_path " + (tmp / "model").string(), &out), 0) << out;
  EXPECT_NE(out.find("haze-line airlight"), std::string::npos) << out;
  const auto doc = nlohmann::json::parse(ReadFileToString(tmp / "out" / "airlight.json"));
  EXPECT_EQ(doc["haze_lines"]["model"], (tmp / "model").string());
}

}  // namespace
}  // namespace smokegs::dehaze
