#include "smokegs/splat/train_run.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <string>

#include <nlohmann/json.hpp>

#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/geometric_mean.h"
#include "smokegs/io/image.h"
#include "smokegs/io/layout.h"
#include "smokegs/io/scene.h"
#include "smokegs/io/view.h"
#include "smokegs/splat/ply.h"
#include "smokegs/splat/train_schedule.h"
#include "third_party_glue/flann/knn.h"

namespace smokegs::splat {
namespace {

TrainView LoadTrainView(const View& view) {
  TrainView tv;
  tv.name = view.name;
  tv.camera = Camera::FromView(view);
  tv.image = ReadImage(view.image_path);
  const std::string mismatch =
      CameraSizeMismatch("image", tv.image.width, tv.image.height, view.camera.width, view.camera.height);
  if (!mismatch.empty()) throw FileError(view.image_path, mismatch);
  return tv;
}

// A per-view float map (depth, transmission) at `path`, `not_found` the error when it is
// missing; a size other than the camera's is an error naming the file.
FloatImage ReadViewMap(const std::filesystem::path& path, const std::string& what, const std::string& not_found,
                       const Camera& camera) {
  if (!std::filesystem::exists(path)) throw FileError(path, not_found);
  FloatImage map = ReadFloatTiff(path);
  const std::string mismatch = CameraSizeMismatch(what, map.width, map.height, camera.width, camera.height);
  if (!mismatch.empty()) throw FileError(path, mismatch);
  return map;
}

// Donor inputs of one view: the pseudo-clean frame (geometric mean over the folders, e.g.
// DCP variants) and the depth maps, matched by image file name / stem.
void LoadDonorPriors(const View& view, const std::vector<std::string>& pseudo_clean_dirs,
                     const std::string& depth_prior_dir, const std::string& sparse_depth_dir, TrainBranch branch,
                     TrainView& tv) {
  namespace fs = std::filesystem;
  const fs::path file_name = fs::path(view.image_path).filename();
  const std::string stem = fs::path(view.name).stem().string();
  std::vector<RgbImage> variants;
  for (const std::string& dir : pseudo_clean_dirs) {
    fs::path path = fs::path(dir) / file_name;
    if (!fs::exists(path)) path = fs::path(dir) / view.name;
    if (!fs::exists(path))
      throw FileError(fs::path(dir) / file_name, "pseudo-clean frame of view " + view.name + " not found");
    variants.push_back(ReadImage(path));
    const std::string mismatch = CameraSizeMismatch("pseudo-clean frame", variants.back().width, variants.back().height,
                                                    tv.camera.width, tv.camera.height);
    if (!mismatch.empty()) throw FileError(path, mismatch);
  }
  if (variants.size() == 1) tv.pseudo_clean = std::move(variants.front());
  if (variants.size() > 1) {
    std::vector<const RgbImage*> pointers;
    for (const RgbImage& v : variants) pointers.push_back(&v);
    tv.pseudo_clean = GeometricMean(pointers);  // the depth_ensemble clean prior
  }
  auto read_depth = [&](const fs::path& path) {
    return ReadViewMap(path, "depth map", "depth map of view " + view.name + " not found", tv.camera);
  };
  if (UsesDepthPrior(branch) && !depth_prior_dir.empty()) {
    tv.depth_prior = read_depth(layout::DepthFile(depth_prior_dir, stem));
  }
  if (UsesSparseDepth(branch) && !sparse_depth_dir.empty()) {
    tv.sparse_depth = read_depth(layout::SparseDepthFile(sparse_depth_dir, stem));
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
    out.push_back({{"id", i},
                   {"img_name", v.name},
                   {"width", v.camera.width},
                   {"height", v.camera.height},
                   {"position", {c.x(), c.y(), c.z()}},
                   {"rotation", rot},
                   {"fx", v.camera.fx},
                   {"fy", v.camera.fy},
                   {"cx", v.camera.cx},
                   {"cy", v.camera.cy}});
  }
  return out;
}

// Training and test views: the scene's test views plus the held-out training views.
struct ViewSplit {
  std::vector<View> train, test;
  std::vector<View> eval;  // test views whose images exist (the evaluated ones)
};

ViewSplit SplitViews(const Scene& scene, const TrainRunOptions& r) {
  const std::set<std::string> exclude(r.exclude_images.begin(), r.exclude_images.end());
  ViewSplit split;
  split.test = scene.test_views;
  std::set<std::string> found;
  for (size_t i = 0; i < scene.train_views.size(); ++i) {
    const View& v = scene.train_views[i];
    const bool out = exclude.count(v.name) || (r.test_every > 0 && i % size_t(r.test_every) == 0);
    if (exclude.count(v.name)) found.insert(v.name);
    (out ? split.test : split.train).push_back(v);
  }
  for (const std::string& name : exclude) {
    if (!found.count(name)) throw Error("--Train.exclude_images: no training view named '" + name + "'");
  }
  if (split.train.empty()) throw Error("no training views left after --Train.exclude_images / --Train.test_every");
  for (const View& v : split.test) {
    if (!v.image_path.empty() && std::filesystem::exists(v.image_path)) split.eval.push_back(v);
  }
  return split;
}

// The scene with the training targets the options ask for (clean frames or a folder).
Scene LoadTargets(const TrainRunOptions& r) {
  Scene scene = LoadSceneFromOptions(r.scene_path, r.image_path, r.input_path);
  if (r.clean_targets) {
    if (!scene.HasCleanTrain()) throw Error("--Train.clean_targets: the scene has no clean val/ frames");
    for (size_t i = 0; i < scene.train_views.size(); ++i) scene.train_views[i].image_path = scene.train_clean_paths[i];
  }
  if (!r.target_path.empty()) {
    for (View& v : scene.train_views) {
      v.image_path = std::filesystem::path(r.target_path) / v.name;
      if (!std::filesystem::exists(v.image_path)) {
        throw FileError(v.image_path, "--Train.target_path has no image for training view " + v.name);
      }
    }
  }
  return scene;
}

// SfM points with INRIA's nearest-neighbour scales, or (no points) random Gaussians in
// the box of the camera centres and the points one extent in front of each camera.
GaussianModel InitialModel(const Scene& scene, const std::vector<View>& train, float extent, const TrainRunOptions& r,
                           const TrainProgress& progress, size_t test_views) {
  if (!scene.points.empty()) {
    std::vector<float> xyz, rgb;
    for (const SfmPoint& p : scene.points) {
      for (int c = 0; c < 3; ++c) {
        xyz.push_back(static_cast<float>(p.xyz[c]));
        rgb.push_back(p.rgb[c]);
      }
    }
    GaussianModel model = ModelFromPoints(xyz, rgb, glue::MeanNeighbourDistance(xyz, 3), r.sh_degree);
    char line[160];
    std::snprintf(line, sizeof line, "train: %zu Gaussians from SfM points, %zu train / %zu test views, extent %.3f",
                  model.size(), train.size(), test_views, extent);
    if (progress.note) progress.note(line);
    return model;
  }
  float lo[3] = {1e30f, 1e30f, 1e30f}, hi[3] = {-1e30f, -1e30f, -1e30f};
  for (const View& v : train) {
    const Eigen::Vector3d c = v.Center();
    const Eigen::Vector3d f = c + v.R.row(2).transpose() * extent;
    for (int k = 0; k < 3; ++k) {
      lo[k] = std::min({lo[k], float(c[k]), float(f[k])});
      hi[k] = std::max({hi[k], float(c[k]), float(f[k])});
    }
  }
  GaussianModel model = RandomModel(size_t(r.random_points), lo, hi, r.sh_degree, r.train.seed);
  if (progress.note)
    progress.note("train: no SfM points; " + std::to_string(model.size()) + " random Gaussians in the camera bounds");
  return model;
}

// Drops the log lines of steps after `step` (an interrupted run logged them).
void TruncateLog(const std::filesystem::path& log_path, int step) {
  std::istringstream old(ReadFileToString(log_path));
  std::string kept, line;
  while (std::getline(old, line)) {
    const auto j = nlohmann::json::parse(line, nullptr, false);
    if (!j.is_discarded() && j.contains("step") && j["step"].get<int>() <= step) kept += line + "\n";
  }
  WriteFileAtomic(log_path, kept);
}

// Mean PSNR of the model's renders of the test views against their (gamma-mapped) images.
double EvaluateViews(const Trainer& trainer, const std::vector<View>& views, float target_gamma, RasterContext& ctx) {
  if (views.empty()) return std::nan("");
  double sum = 0;
  for (const View& v : views) {
    const TrainView tv = LoadTrainView(v);
    RenderModel(trainer.model(), tv.camera, trainer.options().render, ctx);
    RgbImage target = tv.image;
    if (target_gamma != 1.f)
      for (float& x : target.data) x = std::pow(std::max(x, 0.f), target_gamma);
    sum += Psnr(ctx.rgb.data(), target);
  }
  return sum / views.size();
}

void FillReport(const StepStats& s, double mean_loss, double mean_psnr, double it_per_s, TrainStepReport& report) {
  report.step = s.step;
  report.loss = mean_loss;
  report.psnr = mean_psnr;
  report.num_gaussians = s.num_gaussians;
  report.it_per_s = it_per_s;
  report.eta_s = (report.iterations - s.step) / std::max(it_per_s, 1e-9);
  report.last = s.step == report.iterations;
}

nlohmann::json LogLine(const StepStats& s, const TrainStepReport& report, double elapsed, const Trainer& trainer,
                       const TrainOptions& o) {
  nlohmann::json line = {{"step", s.step},
                         {"loss", report.loss},
                         {"psnr", report.psnr},
                         {"num_gaussians", s.num_gaussians},
                         {"it_per_s", report.it_per_s},
                         {"elapsed_s", elapsed},
                         {"eta_s", report.eta_s},
                         {"sh_degree", trainer.model().active_sh_degree}};
  if (!o.resolution.stages.empty()) line["downscale"] = s.downscale;
  if (UsesMedium(o.branch)) {
    // The shared medium and the last step's view.
    const MediumGrid& g = trainer.medium();
    const MediumView& v = trainer.medium_views()[s.view];
    line["medium"] = {{"view", s.view},
                      {"airlight", {g.airlight[0], g.airlight[1], g.airlight[2]}},
                      {"exposure", std::exp(v.log_exposure)},
                      {"mean_optical_depth", v.mean_optical_depth},
                      {"mean_transmission", s.mean_transmission},
                      {"clean_prior", s.clean_prior}};
  } else if (IsSmokeAware(o.branch)) {
    // The last step's smoke view: its parameters and loss terms.
    const SmokeViewParams& p = trainer.smoke_params()[s.view];
    line["smoke"] = {{"view", s.view},
                     {"beta", p.beta},
                     {"offset", p.offset},
                     {"airlight", {p.airlight[0], p.airlight[1], p.airlight[2]}},
                     {"mean_transmission", s.mean_transmission},
                     {"clean_prior", s.clean_prior},
                     {"depth_prior_l1", s.depth_prior_l1},
                     {"sparse_depth_l1", s.sparse_depth_l1}};
  }
  if (report.evaluated && !std::isnan(report.test_psnr)) line["test_psnr"] = report.test_psnr;
  return line;
}

// T^power of the view's transmission map (layout::TransmissionFile), unnormalised.
FloatImage TransmissionWeight(const View& view, const std::string& dir, float power, const Camera& camera) {
  const std::filesystem::path path = layout::TransmissionFile(dir, std::filesystem::path(view.name).stem().string());
  FloatImage t =
      ReadViewMap(path, "transmission map",
                  "--Train.transmission_path has no transmission map for training view " + view.name, camera);
  for (float& v : t.data) {
    if (!std::isfinite(v)) throw FileError(path, "transmission map has a non-finite value");
    v = std::pow(std::clamp(v, 0.f, 1.f), power);
  }
  return t;
}

// Every view's weights divided by their mean over all the views' pixels.
void NormaliseLossWeights(std::vector<TrainView>& views, const std::string& dir) {
  double sum = 0, count = 0;
  for (const TrainView& v : views) {
    for (float w : v.loss_weight.data) sum += w;
    count += double(v.loss_weight.data.size());
  }
  if (!(sum > 0)) throw FileError(dir, "--Train.transmission_path: every transmission map is 0");
  const float scale = float(count / sum);
  for (TrainView& v : views) {
    for (float& w : v.loss_weight.data) w *= scale;
  }
}

// Every training view with its target, (donors) its priors and (with a transmission path)
// its loss weights.
std::vector<TrainView> LoadTrainViews(const std::vector<View>& train, const TrainRunOptions& r) {
  std::vector<TrainView> views;
  for (const View& v : train) {
    views.push_back(LoadTrainView(v));
    if (IsSmokeAware(r.train.branch)) {
      LoadDonorPriors(v, r.pseudo_clean_dirs, r.depth_prior_path, r.sparse_depth_path, r.train.branch, views.back());
    }
    if (!r.transmission_path.empty()) {
      views.back().loss_weight = TransmissionWeight(v, r.transmission_path, r.transmission_power, views.back().camera);
    }
  }
  if (!r.transmission_path.empty()) NormaliseLossWeights(views, r.transmission_path);
  return views;
}

nlohmann::json RunSummary(const TrainRunOptions& r, const Trainer& trainer, const ViewSplit& split, float extent,
                          size_t initial_gaussians, double test_psnr) {
  const TrainOptions& o = r.train;
  nlohmann::json opts = r.recorded_options;
  const nlohmann::json schedule = {{"iterations", o.iterations},
                                   {"densify_from", o.densify_from},
                                   {"densify_until", o.densify_until},
                                   {"densify_every", o.densify_every},
                                   {"densify_grad_threshold", o.densify_grad_threshold},
                                   {"densify_reference_side", o.densify_reference_side},
                                   {"opacity_reset_every", o.opacity_reset_every},
                                   {"sh_increase_every", o.sh_increase_every},
                                   {"lr_means", o.lr_means},
                                   {"lr_means_final", o.lr_means_final},
                                   {"smoke_warmup", o.smoke.warmup},
                                   {"resolution_schedule", FormatResolutionStages(o.resolution.stages)},
                                   {"coarse_min_side", o.resolution.min_side},
                                   {"text", DescribeSchedule(o)}};
  nlohmann::json summary = {{"options", opts},
                            {"schedule", schedule},
                            {"scene_extent", extent},
                            {"num_gaussians", trainer.model().size()},
                            {"initial_gaussians", initial_gaussians},
                            {"train_views", split.train.size()},
                            {"test_views", split.test.size()}};
  nlohmann::json test_names = nlohmann::json::array();
  for (const View& v : split.test) test_names.push_back(v.name);
  summary["test_view_names"] = test_names;
  if (UsesMedium(o.branch)) {
    const MediumGrid& g = trainer.medium();
    const MediumStats st = ComputeMediumStats(g);
    nlohmann::json views = nlohmann::json::array();
    for (size_t i = 0; i < split.train.size(); ++i) {
      const MediumView& v = trainer.medium_views()[i];
      views.push_back({{"name", split.train[i].name},
                       {"exposure", std::exp(v.log_exposure)},
                       {"mean_optical_depth", v.mean_optical_depth}});
    }
    summary["medium"] = {{"file", kMediumFileName},
                         {"grid_size", g.size},
                         {"ray_samples", o.medium.ray_samples},
                         {"lattice_stride", o.medium.lattice_stride},
                         {"linearize", o.medium.linearize},
                         {"per_gaussian", o.medium.per_gaussian},
                         {"box_origin", {g.origin[0], g.origin[1], g.origin[2]}},
                         {"box_extent", {g.extent[0], g.extent[1], g.extent[2]}},
                         {"airlight", {g.airlight[0], g.airlight[1], g.airlight[2]}},
                         {"airlight_field_size", g.airlight_field_size},
                         {"mean_sigma", st.mean_sigma},
                         {"max_sigma", st.max_sigma},
                         {"views", views}};
    summary["branch"] = TrainBranchName(o.branch);
  } else if (IsSmokeAware(o.branch)) {
    // Learned smoke per training view (the test renders are the clean model only).
    nlohmann::json smoke = nlohmann::json::array();
    for (size_t i = 0; i < split.train.size(); ++i) {
      const SmokeViewParams& p = trainer.smoke_params()[i];
      smoke.push_back({{"name", split.train[i].name},
                       {"beta", p.beta},
                       {"offset", p.offset},
                       {"airlight", {p.airlight[0], p.airlight[1], p.airlight[2]}}});
    }
    summary["smoke"] = smoke;
    summary["branch"] = TrainBranchName(o.branch);
  }
  if (!std::isnan(test_psnr)) summary["test_psnr"] = test_psnr;
  return summary;
}

}  // namespace

nlohmann::json SettlingSummary(const std::filesystem::path& log_path, int iterations) {
  const int tenth = std::max(1, iterations / 10);
  double sum[2] = {0, 0};
  int count[2] = {0, 0};
  int64_t gaussians[2] = {0, 0};
  int downscale[2] = {1, 1};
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
    downscale[window] = std::max(downscale[window], j.value("downscale", 1));  // the coarsest in the window
  }
  if (count[0] == 0 || count[1] == 0) return nullptr;
  const double before = sum[0] / count[0], last = sum[1] / count[1];
  return {{"steps", {iterations - 2 * tenth + 1, iterations}},
          {"loss_previous_tenth", before},
          {"loss_last_tenth", last},
          {"loss_change", last / before - 1},
          {"gaussians_previous_tenth", gaussians[0]},
          {"gaussians_last_tenth", gaussians[1]},
          {"downscale_previous_tenth", downscale[0]},
          {"downscale_last_tenth", downscale[1]}};
}

std::string SettlingNote(const nlohmann::json& settling) {
  char line[256];
  std::snprintf(line, sizeof line,
                "train: settling: mean loss %.5f over the last tenth of the steps vs %.5f the tenth before "
                "(%+.1f %%); %lld Gaussians (were %lld)",
                settling["loss_last_tenth"].get<double>(), settling["loss_previous_tenth"].get<double>(),
                100 * settling["loss_change"].get<double>(), settling["gaussians_last_tenth"].get<long long>(),
                settling["gaussians_previous_tenth"].get<long long>());
  std::string note = line;
  const int coarse = settling.value("downscale_previous_tenth", 1), fine = settling.value("downscale_last_tenth", 1);
  if (coarse != fine) {
    note += "; the tenth before trained at 1/" + std::to_string(coarse) + " size, the last at 1/" +
            std::to_string(fine) + ", so the losses are not comparable";
  }
  return note;
}

void TrainRunOptions::Check() const {
  const std::string branch = TrainBranchName(train.branch);
  if (IsSmokeAware(train.branch)) {
    if (pseudo_clean_dirs.empty() && train.CleanPriorWeight() > 0) {
      throw Error("--Train.branch " + branch + " needs --Train.pseudo_clean_path (or " +
                  train.CleanPriorWeightOption() + " 0)");
    }
    if (UsesDepthPrior(train.branch) && depth_prior_path.empty() && train.smoke.depth_prior_weight > 0) {
      throw Error("--Train.branch " + branch + " needs --Train.depth_prior_path (or --Smoke.depth_prior_weight 0)");
    }
  } else if (!pseudo_clean_dirs.empty() || !depth_prior_path.empty()) {
    throw Error(
        "--Train.pseudo_clean_path / --Train.depth_prior_path are for the donor branches, not --Train.branch source");
  }
  if (!transmission_path.empty() && IsSmokeAware(train.branch)) {
    throw Error("--Train.transmission_path weights the source branch's loss, not --Train.branch " + branch + "'s");
  }
  if (!(transmission_power > 0) || !std::isfinite(transmission_power)) {
    throw Error("--Train.transmission_power must be > 0");
  }
  if (!scene_path.empty() && (!image_path.empty() || !input_path.empty())) {
    throw Error("give either --scene_path or --image_path/--input_path, not both");
  }
  if (output_path.empty()) throw Error("--output_path is required");
  if (clean_targets && !target_path.empty()) throw Error("give --Train.target_path or --Train.clean_targets, not both");
  if (sh_degree < 0 || sh_degree > 3) throw Error("--Train.sh_degree must be 0..3");
  if (log_every <= 0) throw Error("--Train.log_every must be > 0");
  train.Check();
}

TrainRunResult RunTraining(const TrainRunOptions& r, const TrainProgress& progress) {
  r.Check();
  const TrainOptions& o = r.train;
  const Scene scene = LoadTargets(r);
  if (progress.note)
    for (const std::string& note : scene.notes) progress.note(note);
  const ViewSplit split = SplitViews(scene, r);

  EnsureDirectory(r.output_path);
  const std::filesystem::path out(r.output_path);
  // A second smokegs process on the same model folder is refused, not interleaved.
  const WorkspaceLock workspace_lock(out);
  CheckOutputNotInsideInputFolders(out, {r.scene_path, r.image_path, r.input_path});

  std::vector<TrainView> views = LoadTrainViews(split.train, r);
  std::vector<Camera> cameras;
  for (const TrainView& v : views) cameras.push_back(v.camera);
  const float extent = SceneExtent(cameras);
  GaussianModel model = InitialModel(scene, split.train, extent, r, progress, split.test.size());
  if (progress.note) progress.note("train: schedule: " + DescribeSchedule(o));
  const size_t initial_gaussians = model.size();
  Trainer trainer(std::move(model), std::move(views), o, extent);
  const auto checkpoint = out / "checkpoint.bin";
  const bool resuming = r.resume && std::filesystem::exists(checkpoint);
  if (resuming) {
    trainer.LoadCheckpoint(checkpoint);
    if (progress.note) {
      progress.note("train: resumed at step " + std::to_string(trainer.step()) + " from " + checkpoint.string());
    }
  }
  // A diverged run (non-finite loss or parameters) stops before writing anything more:
  // no point_cloud.ply, and the last good checkpoint stays as it is.
  int checkpoint_step = resuming ? trainer.step() : -1;
  auto save_checkpoint = [&] {
    trainer.SaveCheckpoint(checkpoint);
    checkpoint_step = trainer.step();
  };
  auto diverged = [&](const Error& e) {
    return Error(std::string(e.what()) + "; " + (out / "point_cloud.ply").string() + " not written, " +
                 (checkpoint_step >= 0 ? "the last checkpoint " + checkpoint.string() + " (step " +
                                             std::to_string(checkpoint_step) + ") is kept"
                                       : "no checkpoint of this run was written"));
  };
  const auto log_path = out / "train_log.jsonl";
  if (resuming && std::filesystem::exists(log_path)) TruncateLog(log_path, trainer.step());
  std::ofstream log(log_path, resuming ? std::ios::app : std::ios::trunc);
  if (!log) throw FileError(log_path, "cannot open for writing");

  TrainRunResult result;
  result.eval_views = split.eval.size();
  RasterContext eval_ctx;
  using Clock = std::chrono::steady_clock;
  const auto start = Clock::now();
  const int start_step = trainer.step();
  double loss_sum = 0, psnr_sum = 0;
  int count = 0;
  TrainStepReport report;
  report.iterations = o.iterations;
  while (trainer.step() < o.iterations) {
    StepStats s;
    try {
      s = trainer.Step();
    } catch (const Error& e) {
      throw diverged(e);
    }
    loss_sum += s.loss;
    psnr_sum += s.psnr;
    ++count;
    const double elapsed = std::chrono::duration<double>(Clock::now() - start).count();
    FillReport(s, loss_sum / count, psnr_sum / count, (s.step - start_step) / std::max(elapsed, 1e-9), report);
    report.evaluated = report.last || (r.eval_every > 0 && s.step % r.eval_every == 0);
    if (report.evaluated) report.test_psnr = EvaluateViews(trainer, split.eval, o.target_gamma, eval_ctx);
    if (s.step % r.log_every == 0 || report.last || report.evaluated) {
      log << LogLine(s, report, elapsed, trainer, o).dump() << "\n" << std::flush;
    }
    if (progress.step) progress.step(report);
    if (s.step % r.log_every == 0) {
      loss_sum = psnr_sum = 0;
      count = 0;
    }
    const bool stop = r.stop_at > 0 && s.step >= r.stop_at && !report.last;
    try {
      if ((r.checkpoint_every > 0 && s.step % r.checkpoint_every == 0 && !report.last) || stop) save_checkpoint();
    } catch (const Error& e) {
      throw diverged(e);
    }
    if (stop) {
      result.stopped = true;
      result.step = s.step;
      return result;
    }
  }
  if (o.iterations == start_step) report.test_psnr = EvaluateViews(trainer, split.eval, o.target_gamma, eval_ctx);
  try {
    trainer.model().Check();  // the last update may have left a non-finite parameter
  } catch (const Error& e) {
    throw diverged(Error("training diverged by step " + std::to_string(trainer.step()) + " (" + e.what() + ")"));
  }

  WritePly(out / "point_cloud.ply", trainer.model());
  if (UsesMedium(o.branch)) {
    MediumFile medium{trainer.medium(), {}, trainer.medium_views()};
    for (const View& v : split.train) medium.view_names.push_back(v.name);
    WriteMediumFile(out / kMediumFileName, medium);
  }
  WriteFileAtomic(out / "cameras.json", CamerasJson(split.train).dump(1));
  nlohmann::json summary = RunSummary(r, trainer, split, extent, initial_gaussians, report.test_psnr);
  log.close();
  const nlohmann::json settling = SettlingSummary(log_path, o.iterations);
  if (!settling.is_null()) {
    summary["settling"] = settling;
    if (progress.note) progress.note(SettlingNote(settling));
  }
  WriteFileAtomic(out / "options.json", summary.dump(1));
  if (r.checkpoint_every > 0) trainer.SaveCheckpoint(checkpoint);
  result.step = trainer.step();
  result.num_gaussians = trainer.model().size();
  result.test_psnr = report.test_psnr;
  result.ply_path = (out / "point_cloud.ply").string();
  return result;
}

MediumOptions MediumCompositeOptions(const std::filesystem::path& model_dir) {
  const std::filesystem::path path = model_dir / "options.json";
  MediumOptions options;
  nlohmann::json doc;
  try {
    doc = nlohmann::json::parse(ReadFileToString(path));
  } catch (const nlohmann::json::exception& e) {
    throw FileError(path, std::string("not valid JSON: ") + e.what());
  }
  if (!doc.contains("medium") || !doc["medium"].is_object()) return options;
  const nlohmann::json& m = doc["medium"];
  try {
    options.ray_samples = m.value("ray_samples", options.ray_samples);
    options.lattice_stride = m.value("lattice_stride", options.lattice_stride);
    options.linearize = m.value("linearize", options.linearize);
    options.per_gaussian = m.value("per_gaussian", options.per_gaussian);
    options.Check();
  } catch (const std::exception& e) {
    throw FileError(path, std::string("bad \"medium\" block: ") + e.what());
  }
  return options;
}

}  // namespace smokegs::splat
