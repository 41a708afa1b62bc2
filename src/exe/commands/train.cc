// smokegs train: a 3D Gaussian Splatting model (INRIA recipe, CPU rasterizer) from an
// image folder + COLMAP model / transforms JSON, or a RealX3D scene. Writes
// OUT/point_cloud.ply (INRIA layout), cameras.json, options.json, train_log.jsonl and
// (every --Train.checkpoint_every steps) checkpoint.bin for --resume.
// --Train.branch selects the donor recipe (include/smokegs/splat/train_smoke.h): the
// smoke-aware donors train on the raw smoky frames through a learned per-view smoke
// composite, with a clean prior from --Train.pseudo_clean_path and depth priors from
// --Train.depth_prior_path / --Train.sparse_depth_path (the `depth_prior` command's output).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <set>
#include <sstream>
#include <string>

#include <unistd.h>

#include <nlohmann/json.hpp>

#include "../command.h"
#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/image.h"
#include "smokegs/io/options.h"
#include "smokegs/io/scene.h"
#include "smokegs/splat/ply.h"
#include "smokegs/splat/train_schedule.h"
#include "smokegs/splat/train_trainer.h"
#include "third_party_glue/flann/knn.h"

namespace smokegs {
namespace {

using splat::TrainOptions;

splat::TrainView LoadTrainView(const View& view) {
  splat::TrainView tv;
  tv.name = view.name;
  tv.camera = splat::Camera::FromView(view);
  tv.image = ReadImage(view.image_path);
  if (tv.image.width != view.camera.width || tv.image.height != view.camera.height) {
    throw FileError(view.image_path, "image is " + std::to_string(tv.image.width) + "x" +
                                         std::to_string(tv.image.height) + " but its camera is " +
                                         std::to_string(view.camera.width) + "x" +
                                         std::to_string(view.camera.height));
  }
  return tv;
}

// Donor inputs of one view: the pseudo-clean frame (geometric mean over the folders, e.g.
// DCP variants) and the depth maps, matched by image file name / stem.
void LoadDonorPriors(const View& view, const std::vector<std::string>& pseudo_clean_dirs,
                     const std::string& depth_prior_dir, const std::string& sparse_depth_dir,
                     splat::TrainBranch branch, splat::TrainView& tv) {
  namespace fs = std::filesystem;
  const fs::path file_name = fs::path(view.image_path).filename();
  const std::string stem = fs::path(view.name).stem().string();
  std::vector<RgbImage> variants;
  for (const std::string& dir : pseudo_clean_dirs) {
    fs::path path = fs::path(dir) / file_name;
    if (!fs::exists(path)) path = fs::path(dir) / view.name;
    if (!fs::exists(path)) throw FileError(fs::path(dir) / file_name, "pseudo-clean frame of view " + view.name + " not found");
    variants.push_back(ReadImage(path));
    if (variants.back().width != tv.camera.width || variants.back().height != tv.camera.height) {
      throw FileError(path, "pseudo-clean frame is " + std::to_string(variants.back().width) + "x" +
                                std::to_string(variants.back().height) + " but its camera is " +
                                std::to_string(tv.camera.width) + "x" + std::to_string(tv.camera.height));
    }
  }
  if (variants.size() == 1) tv.pseudo_clean = std::move(variants.front());
  if (variants.size() > 1) tv.pseudo_clean = splat::GeometricMean(variants);
  auto read_depth = [&](const fs::path& path) {
    if (!fs::exists(path)) throw FileError(path, "depth map of view " + view.name + " not found");
    FloatImage d = ReadFloatTiff(path);
    if (d.width != tv.camera.width || d.height != tv.camera.height) {
      throw FileError(path, "depth map is " + std::to_string(d.width) + "x" + std::to_string(d.height) +
                                " but its camera is " + std::to_string(tv.camera.width) + "x" +
                                std::to_string(tv.camera.height));
    }
    return d;
  };
  if (splat::UsesDepthPrior(branch) && !depth_prior_dir.empty()) {
    tv.depth_prior = read_depth(fs::path(depth_prior_dir) / "depth" / (stem + ".tiff"));
  }
  if (splat::UsesSparseDepth(branch) && !sparse_depth_dir.empty()) {
    tv.sparse_depth = read_depth(fs::path(sparse_depth_dir) / "sparse_depth" / (stem + ".tiff"));
  }
}

nlohmann::json CamerasJson(const std::vector<View>& views) {
  // INRIA's cameras.json: camera-to-world position and rotation.
  nlohmann::json out = nlohmann::json::array();
  for (size_t i = 0; i < views.size(); ++i) {
    const View& v = views[i];
    const Eigen::Matrix3d Rc2w = v.R.transpose();
    const Eigen::Vector3d c = v.Center();
    nlohmann::json rot = nlohmann::json::array();
    for (int r = 0; r < 3; ++r) rot.push_back({Rc2w(r, 0), Rc2w(r, 1), Rc2w(r, 2)});
    out.push_back({{"id", i}, {"img_name", v.name}, {"width", v.camera.width},
                   {"height", v.camera.height}, {"position", {c.x(), c.y(), c.z()}},
                   {"rotation", rot}, {"fx", v.camera.fx}, {"fy", v.camera.fy},
                   {"cx", v.camera.cx}, {"cy", v.camera.cy}});
  }
  return out;
}

std::string FormatSeconds(double s) {
  char buf[32];
  const int t = static_cast<int>(std::max(0.0, s));
  std::snprintf(buf, sizeof(buf), "%d:%02d:%02d", t / 3600, (t / 60) % 60, t % 60);
  return buf;
}

// The value following `--name` in argv, or "" (read before the options are registered:
// the schedule's defaults, shown by -h, depend on the run length and branch).
std::string PrescanOption(int argc, char** argv, const std::string& name) {
  for (int i = 1; i + 1 < argc; ++i) {
    if (argv[i] == "--" + name) return argv[i + 1];
  }
  return "";
}

// The derived schedule of `o.iterations` steps of `o.branch`, except what the user gave.
void ApplyDerivedSchedule(const OptionManager* options, TrainOptions& o) {
  splat::ApplySchedule(splat::DeriveSchedule(o.iterations, o.branch),
                       [options](const std::string& name) { return options && options->WasSet(name); }, o);
}

// Whether the run settled: the mean logged loss and the Gaussian count over the last
// tenth of the steps against the tenth before (from train_log.jsonl, so a resumed run
// reports the whole run).
nlohmann::json SettlingSummary(const std::filesystem::path& log_path, int iterations) {
  const int tenth = std::max(1, iterations / 10);
  double sum[2] = {0, 0};
  int count[2] = {0, 0};
  int64_t gaussians[2] = {0, 0};
  std::istringstream log(ReadFileToString(log_path));
  std::string line;
  while (std::getline(log, line)) {
    const auto j = nlohmann::json::parse(line, nullptr, false);
    if (j.is_discarded() || !j.contains("step") || !j.contains("loss")) continue;
    const int step = j["step"].get<int>();
    const int window = step > iterations - tenth ? 1 : step > iterations - 2 * tenth ? 0 : -1;
    if (window < 0) continue;
    sum[window] += j["loss"].get<double>();
    ++count[window];
    gaussians[window] = j.value("num_gaussians", int64_t(0));
  }
  if (count[0] == 0 || count[1] == 0) return nullptr;
  const double before = sum[0] / count[0], last = sum[1] / count[1];
  return {{"steps", {iterations - 2 * tenth + 1, iterations}}, {"loss_previous_tenth", before},
          {"loss_last_tenth", last}, {"loss_change", last / before - 1},
          {"gaussians_previous_tenth", gaussians[0]}, {"gaussians_last_tenth", gaussians[1]}};
}

int RunTrain(int argc, char** argv) {
  std::string scene_path, image_path, input_path, output_path, background = "white";
  std::string exclude_images;
  bool resume = false;
  int seed = 0, test_every = 0, log_every = 10, eval_every = 1000, checkpoint_every = 1000;
  int stop_at = 0;
  bool clean_targets = false;
  std::string target_path;
  int max_gaussians = 2000000, random_points = 100000, sh_degree = 3;
  std::string branch_name = "source", pseudo_clean_path, depth_prior_path, sparse_depth_path;
  TrainOptions o;
  splat::SmokeOptions& so = o.smoke;
  // Defaults of the schedule options as derived for this command line (-h shows them);
  // set again below from the parsed values. Malformed values are reported by Parse.
  try {
    const std::string branch_arg = PrescanOption(argc, argv, "Train.branch");
    if (!branch_arg.empty()) o.branch = splat::ParseTrainBranch(branch_arg);
    const std::string iterations_arg = PrescanOption(argc, argv, "Train.iterations");
    o.iterations = iterations_arg.empty() ? splat::DefaultIterations(o.branch) : std::stoi(iterations_arg);
  } catch (const std::exception&) {
    o.branch = splat::TrainBranch::kSource;
  }
  ApplyDerivedSchedule(nullptr, o);
  OptionManager options("train",
                        "Train a 3D Gaussian Splatting model (INRIA recipe on the CPU rasterizer). "
                        "Writes OUT/point_cloud.ply, cameras.json, options.json, train_log.jsonl.");
  options.AddDefault("scene_path", &scene_path, "a RealX3D scene (instead of image_path + input_path)");
  options.AddDefault("image_path", &image_path, "folder of training images");
  options.AddDefault("input_path", &input_path, "COLMAP model folder or transforms .json");
  options.AddRequired("output_path", &output_path, "model folder (created)");
  options.AddDefault("resume", &resume, "continue from OUT/checkpoint.bin when present");
  options.AddDefault("Train.iterations", &o.iterations, "optimisation steps");
  options.AddDefault("Train.seed", &seed, "seed of view order, random init and splits");
  options.AddDefault("Train.sh_degree", &sh_degree, "maximum SH degree (0..3)");
  options.AddDefault("Train.background", &background, "white, black or r,g,b");
  options.AddDefault("Train.target_gamma", &o.target_gamma, "targets raised to this power (1 = off; the authors' augmentation: 0.5)");
  options.AddDefault("Train.lambda_dssim", &o.lambda_dssim, "SSIM weight of the loss");
  options.AddDefault("Train.lr_means", &o.lr_means, "initial position rate (* scene extent)");
  options.AddDefault("Train.lr_means_final", &o.lr_means_final, "final position rate (* scene extent)");
  options.AddDefault("Train.lr_sh_dc", &o.lr_sh_dc, "SH DC rate (higher SH: / lr_sh_rest_divisor)");
  options.AddDefault("Train.lr_sh_rest_divisor", &o.lr_sh_rest_divisor, "");
  options.AddDefault("Train.lr_opacity", &o.lr_opacity, "");
  options.AddDefault("Train.lr_scales", &o.lr_scales, "");
  options.AddDefault("Train.lr_quats", &o.lr_quats, "");
  options.AddDefault("Train.sh_increase_every", &o.sh_increase_every, "active SH degree +1 every N steps (derived: iterations / 10, at most 1000)");
  options.AddDefault("Train.densify", &o.densify, "adaptive density control");
  options.AddDefault("Train.densify_from", &o.densify_from, "first densification step (derived: min(500, iterations / 5))");
  options.AddDefault("Train.densify_until", &o.densify_until, "densification stops here (derived: min(15000, iterations / 2); the rest settles)");
  options.AddDefault("Train.densify_every", &o.densify_every, "steps between densifications (derived: iterations / 20 in [10, 100])");
  options.AddDefault("Train.densify_grad_threshold", &o.densify_grad_threshold, "view-space (NDC) gradient threshold");
  options.AddDefault("Train.percent_dense", &o.percent_dense, "clone below / split above this * extent");
  options.AddDefault("Train.opacity_reset_every", &o.opacity_reset_every, "0 = never (derived: iterations / 10 from 15,000 steps, else 0)");
  options.AddDefault("Train.prune_opacity", &o.prune_opacity, "");
  options.AddDefault("Train.max_gaussians", &max_gaussians,
                     "cap on the count (about " + std::to_string(splat::kBytesPerGaussian) + " bytes each while training)");
  options.AddDefault("Train.random_points", &random_points, "random initial Gaussians when the scene has no points");
  options.AddDefault("Train.exclude_images", &exclude_images, "a.jpg,b.jpg: kept out of training (become test views)");
  options.AddDefault("Train.test_every", &test_every, "N > 0: every N-th training view (0, N, 2N..) becomes a test view");
  options.AddDefault("Train.log_every", &log_every, "steps between train_log.jsonl lines");
  options.AddDefault("Train.eval_every", &eval_every, "steps between test-view PSNR evaluations (0: only at the end)");
  options.AddDefault("Train.checkpoint_every", &checkpoint_every, "steps between checkpoints (0: none)");
  options.AddDefault("Train.target_path", &target_path,
                     "folder whose images (same file names) replace the training targets, e.g. pseudo-clean frames "
                     "for a RealX3D --scene_path (cameras and points stay the scene's)");
  options.AddDefault("Train.clean_targets", &clean_targets,
                     "RealX3D scene: train on the clean val/ frames instead of the smoky train/ ones");
  options.AddDefault("Train.stop_at", &stop_at,
                     "> 0: stop after this step, writing only the checkpoint (an interruption, for --resume tests)");
  options.AddDefault("Train.branch", &branch_name,
                     "source (plain 3DGS) or a smoke-aware donor: ensemble_spatial, depth_prior, dual_depth, "
                     "depth_ensemble (donors default to 1000 iterations; dual_depth to seed 1)");
  options.AddDefault("Train.pseudo_clean_path", &pseudo_clean_path,
                     "donors: folder(s) of pseudo-clean frames (same file names), comma separated -> per-pixel geometric mean");
  options.AddDefault("Train.depth_prior_path", &depth_prior_path,
                     "depth_prior/dual_depth/depth_ensemble: DIR with DIR/depth/<stem>.tiff (camera z, 0 = invalid)");
  options.AddDefault("Train.sparse_depth_path", &sparse_depth_path,
                     "dual_depth: DIR with DIR/sparse_depth/<stem>.tiff (default: --Train.depth_prior_path)");
  options.AddDefault("Smoke.init_beta", &so.init_beta, "initial extinction beta (per view, learned)");
  options.AddDefault("Smoke.init_offset", &so.init_offset, "initial depth offset b (per view, learned)");
  options.AddDefault("Smoke.init_airlight", &so.init_airlight, "initial airlight A, all channels (per view, learned)");
  options.AddDefault("Smoke.min_transmission", &so.min_transmission, "T clamped to [this, 1]");
  options.AddDefault("Smoke.grid_size", &so.grid_size, "ensemble_spatial: cells per side of the transmission grid");
  options.AddDefault("Smoke.lr_beta", &so.lr_beta, "");
  options.AddDefault("Smoke.lr_offset", &so.lr_offset, "");
  options.AddDefault("Smoke.lr_airlight", &so.lr_airlight, "");
  options.AddDefault("Smoke.lr_grid", &so.lr_grid, "");
  options.AddDefault("Smoke.warmup", &so.warmup, "steps before the smoke parameters start to learn (derived: min(200, iterations / 5))");
  options.AddDefault("Smoke.min_beta", &so.min_beta, "floor of beta");
  options.AddDefault("Smoke.clean_prior_weight", &so.clean_prior_weight, "weight of the confidence-weighted L1 to the pseudo-clean frame");
  options.AddDefault("Smoke.confidence_floor", &so.confidence_floor, "floor of the confidence (1 - |pseudo_clean - smoky|)^2");
  options.AddDefault("Smoke.transmission_reg", &so.transmission_reg, "weight of mean(1 - T)");
  options.AddDefault("Smoke.airlight_reg", &so.airlight_reg, "weight of sum_c (A_c - 1)^2");
  options.AddDefault("Smoke.depth_prior_weight", &so.depth_prior_weight, "weight of L1(depth, depth prior)");
  options.AddDefault("Smoke.sparse_depth_weight", &so.sparse_depth_weight, "dual_depth: weight of L1(depth, sparse depth)");
  if (HandleHelp(options, argc, argv)) return 0;
  o.branch = splat::ParseTrainBranch(branch_name);
  if (!options.WasSet("Train.iterations")) o.iterations = splat::DefaultIterations(o.branch);
  // The schedule scales with the run length (train_schedule.h); explicit options win.
  ApplyDerivedSchedule(&options, o);
  if (!options.WasSet("Train.seed")) seed = static_cast<int>(splat::DefaultSeed(o.branch));
  const std::vector<std::string> pseudo_clean_dirs = SplitList(pseudo_clean_path);
  if (sparse_depth_path.empty()) sparse_depth_path = depth_prior_path;
  if (splat::IsSmokeAware(o.branch)) {
    if (pseudo_clean_dirs.empty() && so.clean_prior_weight > 0) {
      throw Error("--Train.branch " + branch_name + " needs --Train.pseudo_clean_path (or --Smoke.clean_prior_weight 0)");
    }
    if (splat::UsesDepthPrior(o.branch) && depth_prior_path.empty() && so.depth_prior_weight > 0) {
      throw Error("--Train.branch " + branch_name + " needs --Train.depth_prior_path (or --Smoke.depth_prior_weight 0)");
    }
  } else if (!pseudo_clean_dirs.empty() || !depth_prior_path.empty()) {
    throw Error("--Train.pseudo_clean_path / --Train.depth_prior_path are for the donor branches, not --Train.branch source");
  }
  if (!scene_path.empty() && (!image_path.empty() || !input_path.empty())) {
    throw Error("give either --scene_path or --image_path/--input_path, not both");
  }
  if (sh_degree < 0 || sh_degree > 3) throw Error("--Train.sh_degree must be 0..3");
  if (log_every <= 0) throw Error("--Train.log_every must be > 0");
  o.seed = static_cast<uint64_t>(seed);
  o.max_gaussians = max_gaussians;
  ParseColorOption("Train.background", background, o.background);
  o.Check();

  Scene scene = LoadSceneFromOptions(scene_path, image_path, input_path);
  for (const std::string& note : scene.notes) std::fprintf(stderr, "%s\n", note.c_str());
  if (clean_targets) {
    if (!scene.HasCleanTrain()) throw Error("--Train.clean_targets: the scene has no clean val/ frames");
    for (size_t i = 0; i < scene.train_views.size(); ++i) scene.train_views[i].image_path = scene.train_clean_paths[i];
  }
  if (!target_path.empty()) {
    if (clean_targets) throw Error("give --Train.target_path or --Train.clean_targets, not both");
    for (View& v : scene.train_views) {
      v.image_path = std::filesystem::path(target_path) / v.name;
      if (!std::filesystem::exists(v.image_path)) {
        throw FileError(v.image_path, "--Train.target_path has no image for training view " + v.name);
      }
    }
  }
  // Hold out views.
  const auto excluded = SplitList(exclude_images);
  std::set<std::string> exclude(excluded.begin(), excluded.end());
  std::vector<View> train, test = scene.test_views;
  std::set<std::string> found;
  for (size_t i = 0; i < scene.train_views.size(); ++i) {
    const View& v = scene.train_views[i];
    const bool out = exclude.count(v.name) || (test_every > 0 && i % size_t(test_every) == 0);
    if (exclude.count(v.name)) found.insert(v.name);
    (out ? test : train).push_back(v);
  }
  for (const std::string& name : exclude) {
    if (!found.count(name)) throw Error("--Train.exclude_images: no training view named '" + name + "'");
  }
  if (train.empty()) throw Error("no training views left after --Train.exclude_images / --Train.test_every");
  // Only test views whose images exist are evaluated.
  std::vector<View> eval_views;
  for (const View& v : test) {
    if (!v.image_path.empty() && std::filesystem::exists(v.image_path)) eval_views.push_back(v);
  }

  EnsureDirectory(output_path);
  const std::filesystem::path out(output_path);
  // A second smokegs process on the same model folder is refused, not interleaved.
  const WorkspaceLock workspace_lock(out);
  CheckOutputNotInsideInputFolders(out, {scene_path, image_path, input_path});

  std::vector<splat::TrainView> views;
  std::vector<splat::Camera> cameras;
  for (const View& v : train) {
    views.push_back(LoadTrainView(v));
    if (splat::IsSmokeAware(o.branch)) {
      LoadDonorPriors(v, pseudo_clean_dirs, depth_prior_path, sparse_depth_path, o.branch, views.back());
    }
    cameras.push_back(views.back().camera);
  }
  const float extent = splat::SceneExtent(cameras);

  splat::GaussianModel model;
  if (!scene.points.empty()) {
    std::vector<float> xyz, rgb;
    for (const SfmPoint& p : scene.points) {
      for (int c = 0; c < 3; ++c) {
        xyz.push_back(static_cast<float>(p.xyz[c]));
        rgb.push_back(p.rgb[c]);
      }
    }
    model = splat::ModelFromPoints(xyz, rgb, glue::MeanNeighbourDistance(xyz, 3), sh_degree);
    std::fprintf(stderr, "train: %zu Gaussians from SfM points, %zu train / %zu test views, extent %.3f\n",
                 model.size(), views.size(), test.size(), extent);
  } else {
    // Box of the camera centres and the points one extent in front of each camera.
    float lo[3] = {1e30f, 1e30f, 1e30f}, hi[3] = {-1e30f, -1e30f, -1e30f};
    for (const View& v : train) {
      const Eigen::Vector3d c = v.Center();
      const Eigen::Vector3d f = c + v.R.row(2).transpose() * extent;
      for (int k = 0; k < 3; ++k) {
        lo[k] = std::min({lo[k], float(c[k]), float(f[k])});
        hi[k] = std::max({hi[k], float(c[k]), float(f[k])});
      }
    }
    model = splat::RandomModel(size_t(random_points), lo, hi, sh_degree, o.seed);
    std::fprintf(stderr, "train: no SfM points; %zu random Gaussians in the camera bounds\n", model.size());
  }

  std::fprintf(stderr, "train: schedule: %s\n", splat::DescribeSchedule(o).c_str());
  const size_t initial_gaussians = model.size();
  splat::Trainer trainer(std::move(model), std::move(views), o, extent);
  const auto checkpoint = out / "checkpoint.bin";
  const bool resuming = resume && std::filesystem::exists(checkpoint);
  if (resuming) {
    trainer.LoadCheckpoint(checkpoint);
    std::fprintf(stderr, "train: resumed at step %d from %s\n", trainer.step(), checkpoint.string().c_str());
  }
  // A diverged run (non-finite loss or parameters) stops before writing anything more:
  // no point_cloud.ply, and the last good checkpoint stays as it is.
  int checkpoint_step = resuming ? trainer.step() : -1;
  auto save_checkpoint = [&] {
    trainer.SaveCheckpoint(checkpoint);
    checkpoint_step = trainer.step();
  };
  auto diverged = [&](const Error& e) {
    std::fprintf(stderr, "\n");
    return Error(std::string(e.what()) + "; " + (out / "point_cloud.ply").string() + " not written, " +
                 (checkpoint_step >= 0 ? "the last checkpoint " + checkpoint.string() + " (step " +
                                             std::to_string(checkpoint_step) + ") is kept"
                                       : "no checkpoint of this run was written"));
  };
  if (resuming && std::filesystem::exists(out / "train_log.jsonl")) {
    // Drop the lines of steps after the checkpoint (the interrupted run logged them).
    std::istringstream old(ReadFileToString(out / "train_log.jsonl"));
    std::string kept, line;
    while (std::getline(old, line)) {
      const auto j = nlohmann::json::parse(line, nullptr, false);
      if (!j.is_discarded() && j.contains("step") && j["step"].get<int>() <= trainer.step()) kept += line + "\n";
    }
    WriteFileAtomic(out / "train_log.jsonl", kept);
  }
  std::ofstream log(out / "train_log.jsonl", resuming ? std::ios::app : std::ios::trunc);
  if (!log) throw FileError(out / "train_log.jsonl", "cannot open for writing");

  splat::RasterContext eval_ctx;
  auto evaluate = [&]() -> double {
    if (eval_views.empty()) return std::nan("");
    double sum = 0;
    for (const View& v : eval_views) {
      const splat::TrainView tv = LoadTrainView(v);
      splat::RenderModel(trainer.model(), tv.camera, trainer.options().render, eval_ctx);
      RgbImage target = tv.image;
      if (o.target_gamma != 1.f) for (float& x : target.data) x = std::pow(std::max(x, 0.f), o.target_gamma);
      sum += splat::Psnr(eval_ctx.rgb.data(), target);
    }
    return sum / eval_views.size();
  };

  using Clock = std::chrono::steady_clock;
  const auto start = Clock::now();
  auto last_print = start;
  // A terminal gets one live line (\r, 4 updates a second); a pipe or file (the
  // pipeline's log.txt, a batch job's log) gets a plain line every 10 s and at each
  // evaluation, so that logs stay readable line by line.
  const bool live_progress = isatty(STDERR_FILENO) == 1;
  const double print_interval_s = live_progress ? 0.25 : 10.0;
  const int start_step = trainer.step();
  double loss_avg = 0, psnr_avg = 0;
  int avg_count = 0;
  double test_psnr = std::nan("");
  while (trainer.step() < o.iterations) {
    splat::StepStats s;
    try {
      s = trainer.Step();
    } catch (const Error& e) {
      throw diverged(e);
    }
    loss_avg += s.loss;
    psnr_avg += s.psnr;
    ++avg_count;
    const auto now = Clock::now();
    const double elapsed = std::chrono::duration<double>(now - start).count();
    const double its = (s.step - start_step) / std::max(elapsed, 1e-9);
    const bool last = s.step == o.iterations;
    const bool do_eval = last || (eval_every > 0 && s.step % eval_every == 0);
    if (do_eval) test_psnr = evaluate();
    if (s.step % log_every == 0 || last || do_eval) {
      nlohmann::json line = {{"step", s.step}, {"loss", loss_avg / avg_count},
                             {"psnr", psnr_avg / avg_count}, {"num_gaussians", s.num_gaussians},
                             {"it_per_s", its}, {"elapsed_s", elapsed},
                             {"eta_s", (o.iterations - s.step) / std::max(its, 1e-9)},
                             {"sh_degree", trainer.model().active_sh_degree}};
      if (splat::IsSmokeAware(o.branch)) {
        // The last step's smoke view: its parameters and loss terms.
        const splat::SmokeViewParams& p = trainer.smoke_params()[s.view];
        line["smoke"] = {{"view", s.view}, {"beta", p.beta}, {"offset", p.offset},
                         {"airlight", {p.airlight[0], p.airlight[1], p.airlight[2]}},
                         {"mean_transmission", s.mean_transmission}, {"clean_prior", s.clean_prior},
                         {"depth_prior_l1", s.depth_prior_l1}, {"sparse_depth_l1", s.sparse_depth_l1}};
      }
      if (do_eval && !std::isnan(test_psnr)) line["test_psnr"] = test_psnr;
      log << line.dump() << "\n" << std::flush;
    }
    if (std::chrono::duration<double>(now - last_print).count() > print_interval_s || last ||
        (do_eval && !live_progress)) {
      std::fprintf(stderr, "%sstep %d/%d  loss %.4f  PSNR %.2f  #G %zu  %.1f it/s  ETA %s",
                   live_progress ? "\r" : "", s.step,
                   o.iterations, loss_avg / avg_count, psnr_avg / avg_count, s.num_gaussians, its,
                   FormatSeconds((o.iterations - s.step) / std::max(its, 1e-9)).c_str());
      if (!std::isnan(test_psnr)) std::fprintf(stderr, "  test PSNR %.2f", test_psnr);
      std::fprintf(stderr, live_progress ? "   " : "\n");
      std::fflush(stderr);
      last_print = now;
    }
    if (s.step % log_every == 0) { loss_avg = psnr_avg = 0; avg_count = 0; }
    try {
      if (checkpoint_every > 0 && s.step % checkpoint_every == 0 && !last) save_checkpoint();
      if (stop_at > 0 && s.step >= stop_at && !last) save_checkpoint();
    } catch (const Error& e) {
      throw diverged(e);
    }
    if (stop_at > 0 && s.step >= stop_at && !last) {
      std::fprintf(stderr, "%strain: stopped at step %d (--Train.stop_at); continue with --resume 1\n",
                   live_progress ? "\n" : "", s.step);
      return 0;
    }
  }
  if (live_progress) std::fprintf(stderr, "\n");
  if (o.iterations == start_step) test_psnr = evaluate();
  try {
    trainer.model().Check();  // the last update may have left a non-finite parameter
  } catch (const Error& e) {
    throw diverged(Error("training diverged by step " + std::to_string(trainer.step()) + " (" + e.what() + ")"));
  }

  splat::WritePly(out / "point_cloud.ply", trainer.model());
  WriteFileAtomic(out / "cameras.json", CamerasJson(train).dump(1));
  nlohmann::json opts = options.Values();
  const nlohmann::json schedule = {{"iterations", o.iterations},
                                   {"densify_from", o.densify_from},
                                   {"densify_until", o.densify_until},
                                   {"densify_every", o.densify_every},
                                   {"densify_grad_threshold", o.densify_grad_threshold},
                                   {"opacity_reset_every", o.opacity_reset_every},
                                   {"sh_increase_every", o.sh_increase_every},
                                   {"lr_means", o.lr_means},
                                   {"lr_means_final", o.lr_means_final},
                                   {"smoke_warmup", o.smoke.warmup},
                                   {"text", splat::DescribeSchedule(o)}};
  nlohmann::json summary = {{"options", opts}, {"schedule", schedule}, {"scene_extent", extent},
                            {"num_gaussians", trainer.model().size()},
                            {"initial_gaussians", initial_gaussians},
                            {"train_views", train.size()}, {"test_views", test.size()}};
  nlohmann::json test_names = nlohmann::json::array();
  for (const View& v : test) test_names.push_back(v.name);
  summary["test_view_names"] = test_names;
  if (splat::IsSmokeAware(o.branch)) {
    // Learned smoke per training view (the test renders are the clean model only).
    nlohmann::json smoke = nlohmann::json::array();
    for (size_t i = 0; i < train.size(); ++i) {
      const splat::SmokeViewParams& p = trainer.smoke_params()[i];
      smoke.push_back({{"name", train[i].name}, {"beta", p.beta}, {"offset", p.offset},
                       {"airlight", {p.airlight[0], p.airlight[1], p.airlight[2]}}});
    }
    summary["smoke"] = smoke;
    summary["branch"] = branch_name;
  }
  if (!std::isnan(test_psnr)) summary["test_psnr"] = test_psnr;
  log.close();
  const nlohmann::json settling = SettlingSummary(out / "train_log.jsonl", o.iterations);
  if (!settling.is_null()) {
    summary["settling"] = settling;
    std::fprintf(stderr,
                 "train: settling: mean loss %.5f over the last tenth of the steps vs %.5f the tenth before "
                 "(%+.1f %%); %lld Gaussians (were %lld)\n",
                 settling["loss_last_tenth"].get<double>(), settling["loss_previous_tenth"].get<double>(),
                 100 * settling["loss_change"].get<double>(), settling["gaussians_last_tenth"].get<long long>(),
                 settling["gaussians_previous_tenth"].get<long long>());
  }
  WriteFileAtomic(out / "options.json", summary.dump(1));
  if (checkpoint_every > 0) trainer.SaveCheckpoint(checkpoint);
  std::fprintf(stderr, "train: %zu Gaussians -> %s", trainer.model().size(),
               (out / "point_cloud.ply").string().c_str());
  if (!std::isnan(test_psnr)) std::fprintf(stderr, " (test PSNR %.2f dB over %zu views)", test_psnr, eval_views.size());
  std::fprintf(stderr, "\n");
  return 0;
}

}  // namespace

SMOKEGS_REGISTER_COMMAND("train", "train a 3D Gaussian Splatting model (CPU)", RunTrain);

}  // namespace smokegs
