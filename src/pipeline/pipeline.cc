#include "smokegs/pipeline/pipeline.h"

#include <algorithm>
#include <map>
#include <set>

#include "smokegs/harmonize/harmonize.h"
#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/image.h"
#include "smokegs/io/layout.h"
#include "smokegs/io/options.h"
#include "smokegs/io/scene.h"
#include "smokegs/io/video.h"
#include "smokegs/io/view_names.h"
#include "smokegs/pipeline/holdout.h"
#include "smokegs/pipeline/report.h"
#include "smokegs/splat/medium_deveil.h"
#include "smokegs/splat/train_smoke.h"

namespace smokegs::pipeline {
namespace fs = std::filesystem;
using Args = std::vector<std::string>;

namespace {

const std::string kColorOracleStage = "diagnostics/color_oracle";
// The donors' traits come from the trainer's branch table (splat/train_smoke.h).
const splat::TrainBranchTraits& DonorTraits(const std::string& branch) {
  return splat::Traits(splat::ParseTrainBranch(branch));
}

void Append(Args& to, const Args& from) { to.insert(to.end(), from.begin(), from.end()); }

// Pass-through args of `section`, without the keys in `drop`.
Args Section(const PipelineOptions& o, const std::string& section, const std::set<std::string>& drop = {}) {
  Args out;
  const auto it = o.pass_through.find(section);
  if (it == o.pass_through.end()) return out;
  for (size_t i = 0; i + 1 < it->second.size(); i += 2) {
    if (drop.count(it->second[i])) continue;
    out.push_back(it->second[i]);
    out.push_back(it->second[i + 1]);
  }
  return out;
}

// "--Dehaze.gamma" -> "Dehaze" ("" when arg is not --Section.option).
std::string SectionOf(const std::string& arg) {
  const size_t dot = arg.find('.');
  return (arg.rfind("--", 0) == 0 && dot != std::string::npos) ? arg.substr(2, dot - 2) : "";
}

// The value of pass-through option `key` (the last one given), or `fallback`.
std::string PassThroughValue(const PipelineOptions& o, const std::string& key, const std::string& fallback) {
  std::string value = fallback;
  const Args args = Section(o, SectionOf(key));
  for (size_t i = 0; i + 1 < args.size(); i += 2) {
    if (args[i] == key) value = args[i + 1];
  }
  return value;
}

// --Deveil.detail_sigma as the deveil command will read it (a malformed value counts as set:
// the command names it).
float DetailSigma(const PipelineOptions& o) {
  const std::string value =
      PassThroughValue(o, "--Deveil.detail_sigma", std::to_string(splat::DeveilOptions{}.detail_sigma));
  try {
    return std::stof(value);
  } catch (const std::exception&) {
    return 1.f;
  }
}

bool HasPassThrough(const PipelineOptions& o, const std::string& key) {
  const auto it = o.pass_through.find(SectionOf(key));
  if (it == o.pass_through.end()) return false;
  for (size_t i = 0; i < it->second.size(); i += 2) {
    if (it->second[i] == key) return true;
  }
  return false;
}

// Copies the harmonized views to the scene's test image names (0005.jpg -> 0005.JPG).
void RenameToTestNames(const fs::path& dir, const std::vector<View>& test_views) {
  const auto produced = IndexImagesByViewKey(dir);
  for (const View& v : test_views) {
    const auto it = produced.find(ViewKey(v.name));
    if (it == produced.end()) throw FileError(dir, "no harmonized image for test view " + v.name);
    fs::path wanted = dir / v.name;
    if (LowerExtension(wanted) != LowerExtension(it->second)) {
      wanted = dir / (StripImageExtensions(v.name) + it->second.extension().string());
    }
    if (wanted != it->second) fs::rename(it->second, wanted);
  }
}

// Per-pixel geometric mean of the donors' renders of every view -> dir/rgb/<view>.png.
void WriteDonorPool(const std::vector<fs::path>& render_dirs, const fs::path& dir) {
  std::vector<std::map<std::string, fs::path>> indexed;
  for (const fs::path& d : render_dirs) indexed.push_back(IndexImagesByViewKey(d));
  EnsureDirectory(dir / layout::kRgb);
  for (const auto& [key, first_path] : indexed.front()) {
    std::vector<RgbImage> images;
    for (size_t k = 0; k < indexed.size(); ++k) {
      const auto it = indexed[k].find(key);
      if (it == indexed[k].end()) throw FileError(render_dirs[k], "no render of view " + key);
      images.push_back(ReadImage(it->second));
    }
    std::vector<const RgbImage*> pointers;
    for (const RgbImage& im : images) pointers.push_back(&im);
    WriteImage(layout::RgbFile(dir, StripImageExtensions(first_path.filename().string())), GeometricMean(pointers));
  }
}

}  // namespace

const std::vector<std::string>& PassThroughSections() {
  static const std::vector<std::string> sections = {"Video",  "Dehaze",     "SfM",    "Train",  "Smoke",
                                                    "Medium", "DepthPrior", "Refine", "Render", "Harmonize",
                                                    "Eval",   "Align",      "Path",   "Deveil"};
  return sections;
}

bool IsPassThroughOption(const std::string& arg) {
  const std::string section = SectionOf(arg);
  const auto& known = PassThroughSections();
  return !section.empty() && std::find(known.begin(), known.end(), section) != known.end();
}

std::vector<std::string> ExtractPassThrough(const std::vector<std::string>& args, PipelineOptions* options) {
  std::vector<std::string> rest;
  for (size_t i = 0; i < args.size(); ++i) {
    const std::string& a = args[i];
    if (!IsPassThroughOption(a)) {
      rest.push_back(a);
      continue;
    }
    const std::string section = SectionOf(a);
    if (i + 1 >= args.size()) throw Error("option " + a + " needs a value");
    options->pass_through[section].push_back(a);
    options->pass_through[section].push_back(args[++i]);
  }
  return rest;
}

const EnumTable<PoseSource>& PoseSources() {
  static const EnumTable<PoseSource> table = {{PoseSource::kGiven, "given"}, {PoseSource::kSfm, "sfm"}};
  return table;
}

const EnumTable<RefineMode>& RefineModes() {
  static const EnumTable<RefineMode> table = {
      {RefineMode::kAuto, "auto"}, {RefineMode::kOn, "on"}, {RefineMode::kOff, "off"}};
  return table;
}

InputKind PipelineOptions::Input() const {
  if (HasScene()) return InputKind::kScene;
  if (!video_path.empty()) return InputKind::kVideo;
  return input_path.empty() ? InputKind::kFrames : InputKind::kColmapWorkspace;
}

void PipelineOptions::Check() const {
  if (workspace_path.empty()) throw Error("--workspace_path is required");
  if (HasScene() + !image_path.empty() + !video_path.empty() != 1) {
    throw Error(
        "give one input: --scene_path (a RealX3D scene), --image_path (smoky frames; + --input_path for their "
        "COLMAP model) or --video_path (a smoky video)");
  }
  if (!input_path.empty() && image_path.empty()) {
    throw Error("--input_path (a COLMAP model) needs --image_path (its smoky images)");
  }
  if (HasScene() && !IsRealX3DScene(scene_path)) {
    throw FileError(scene_path, "not a RealX3D-layout scene (needs train/ and transforms_*.json or sparse/0)");
  }
  if (Input() == InputKind::kFrames && !fs::is_directory(image_path)) {
    throw FileError(image_path, "no such folder of frames (with --input_path it is a COLMAP workspace's images)");
  }
  if (Input() == InputKind::kVideo && !fs::is_regular_file(video_path)) {
    throw FileError(video_path, "no such video file");
  }
  if (PosesFromFrames() && poses == PoseSource::kSfm) {
    throw Error("--Pipeline.poses sfm aligns SfM to given cameras; frames without cameras always get SfM poses");
  }
  if (!(output_fps >= 0)) throw Error("--Pipeline.output_fps must be >= 0");
  if (PosesFromFrames()) {
    // Distortion would send SfM's undistorted frames one way and the trainers' frames another.
    const auto sfm = pass_through.find("SfM");
    for (size_t i = 0; sfm != pass_through.end() && i + 1 < sfm->second.size(); i += 2) {
      const std::string& model = sfm->second[i + 1];
      if (sfm->second[i] == "--SfM.camera_model" && model != "PINHOLE" && model != "SIMPLE_PINHOLE") {
        throw Error("--SfM.camera_model " + model +
                    ": frames without cameras need a pinhole model (PINHOLE, SIMPLE_PINHOLE); undistort the "
                    "frames first (smokegs undistort)");
      }
    }
  }
  if (source != "source" && source != "medium") {
    throw Error("--Pipeline.source must be source (the method) or medium, not " + source);
  }
  if (pseudo_clean != "dcp" && pseudo_clean != "medium") {
    throw Error("--Pipeline.pseudo_clean must be dcp (the method) or medium, not " + pseudo_clean);
  }
  if (medium_donor != "deveil" && medium_donor != "train") {
    throw Error("--Pipeline.medium_donor must be deveil (the deveil stage's medium) or train, not " + medium_donor);
  }
  const std::vector<std::string> known = splat::DonorBranchNames();
  for (const std::string& d : donors) {
    if (std::find(known.begin(), known.end(), d) == known.end()) {
      throw Error("--Pipeline.donors: unknown donor '" + d + "' (" + JoinNames(known) + ")");
    }
  }
  for (const std::string& b : baselines) {
    if (b != "vanilla" && b != "oracle")
      throw Error("--Pipeline.baselines: unknown baseline '" + b + "' (vanilla, oracle)");
  }
  if (iterations <= 0 || donor_iterations <= 0 || deveil_iterations <= 0) {
    throw Error("--Pipeline iteration counts must be > 0");
  }
  if (checkpoint_every <= 0) throw Error("--Pipeline.checkpoint_every must be > 0");
  if (holdout_every < 0 || holdout_every == 1) {
    throw Error("--Pipeline.holdout_every must be 0 (off) or >= 2 (every N-th frame held out)");
  }
  if (holdout_every > 0 && donors.empty()) throw Error("--Pipeline.holdout_every needs a donor (--Pipeline.donors)");
  const fs::path ws(workspace_path);
  CheckOutputNotInsideInputFolders(ws, {scene_path, image_path, input_path});
}

fs::path SfmSummaryPath(const fs::path& workspace) { return workspace / "sfm" / "colmap" / "sfm_summary.json"; }

namespace {

// The scene's facts a pipeline needs, from a RealX3D scene or a COLMAP workspace.
struct SceneFacts {
  std::vector<View> test_views;
  bool has_clean_train = false;
  fs::path reference_dir;  // clean test views (empty: nothing to evaluate against)
  fs::path train_images;
  fs::path cameras;                            // the training cameras' model (or JSON), for refine and priors
  std::vector<fs::path> inputs, clean_inputs;  // hashed by content: the smoky frames + cameras; the clean frames
  std::string test_cameras;                    // what render's --input_path reads
  bool frames_only = false;                    // no cameras given: SfM poses, every registered frame restored
};

// A folder of frames from one camera: at least three images, all of one size.
void CheckFramesFolder(const fs::path& dir) {
  const std::vector<fs::path> files = ListImageFiles(dir);
  if (files.size() < 3) {
    throw FileError(dir, "holds " + std::to_string(files.size()) + " image(s); SfM needs at least 3 frames");
  }
  std::map<std::string, fs::path> keys;
  for (const fs::path& f : files) {
    const auto [it, fresh] = keys.emplace(ViewKey(f.filename().string()), f);
    if (!fresh) throw FileError(f, "has the same name stem as " + it->second.filename().string() + ": one view each");
  }
  int width0 = 0, height0 = 0;
  ReadImageSize(files.front(), &width0, &height0);
  for (const fs::path& f : files) {
    int width = 0, height = 0;
    ReadImageSize(f, &width, &height);
    if (width != width0 || height != height0) {
      throw FileError(f, "is " + std::to_string(width) + "x" + std::to_string(height) + " but " +
                             files.front().filename().string() + " is " + std::to_string(width0) + "x" +
                             std::to_string(height0) + ": the frames of one camera need one size");
    }
  }
}

SceneFacts ReadSceneFacts(const PipelineOptions& o) {
  SceneFacts f;
  if (o.HasScene()) {
    const fs::path scene(o.scene_path);
    const Scene s = LoadRealX3DScene(scene);
    f.test_views = s.test_views;
    f.has_clean_train = s.HasCleanTrain();
    if (s.HasTestImages()) f.reference_dir = scene / "test";
    f.train_images = scene / "train";
    f.cameras = fs::exists(scene / "sparse" / "0") ? scene / "sparse" / "0" : scene / "transforms_train.json";
    f.inputs = {scene / "train", scene / "transforms_train.json", scene / "transforms_test.json", scene / "sparse"};
    if (f.has_clean_train) f.clean_inputs = {scene / "val", scene / "transforms_val.json"};
    f.test_cameras = scene.string();
  } else if (o.PosesFromFrames()) {
    // The views to restore are the frames SfM registers, known once the sfm stage ran.
    const fs::path ws(o.workspace_path);
    f.frames_only = true;
    if (o.Input() == InputKind::kFrames) CheckFramesFolder(o.image_path);
    f.train_images = o.Input() == InputKind::kVideo ? ws / "frames" / "images" : fs::path(o.image_path);
    f.cameras = ws / "sfm" / "colmap" / "sparse" / "0";
    f.test_cameras = f.cameras.string();
    f.inputs = {o.Input() == InputKind::kVideo ? o.video_path : o.image_path};
    if (!o.reference_path.empty()) f.reference_dir = o.reference_path;
    return f;
  } else {
    f.test_views = LoadCameraSet(o.input_path);
    if (!o.reference_path.empty()) f.reference_dir = o.reference_path;
    f.train_images = o.image_path;
    f.cameras = o.input_path;
    f.inputs = {o.image_path, o.input_path};
    f.test_cameras = o.input_path;
  }
  if (f.test_views.empty()) throw Error("the scene has no test cameras to restore");
  return f;
}

// restored.mp4's frame rate: the option, else the rate of the video's kept frames, else 10.
double RestoredVideoFps(const PipelineOptions& o) {
  if (o.output_fps > 0) return o.output_fps;
  const fs::path frames_json = fs::path(o.workspace_path) / "frames" / "images" / "frames.json";
  if (o.Input() == InputKind::kVideo && fs::exists(frames_json)) {
    const double fps = ReadJsonFile(frames_json).value("output_fps", 0.0);
    if (fps > 0) return fps;
  }
  return 10;
}

// The report's title: the scene, the video's stem, or the frames' folder.
std::string SceneName(const PipelineOptions& o) {
  switch (o.Input()) {
    case InputKind::kScene: return fs::path(o.scene_path).filename().string();
    case InputKind::kVideo: return fs::path(o.video_path).stem().string();
    case InputKind::kFrames: {
      fs::path dir = fs::absolute(o.image_path).lexically_normal();
      if (dir.filename().empty()) dir = dir.parent_path();
      return dir.filename() == "images" || dir.filename() == "train" ? dir.parent_path().filename().string()
                                                                     : dir.filename().string();
    }
    case InputKind::kColmapWorkspace: break;
  }
  return fs::path(o.image_path).parent_path().filename().string();
}

bool AnyDonor(const PipelineOptions& o, bool splat::TrainBranchTraits::*trait) {
  return std::any_of(o.donors.begin(), o.donors.end(), [&](const std::string& d) { return DonorTraits(d).*trait; });
}

// Train options a donor sets itself (its step count, seed and branch), not the user's.
const std::set<std::string> kDonorOwnedTrainOptions = {"--Train.iterations", "--Train.seed", "--Train.branch"};

// Builds the stage list in pipeline order, one method per stage. Later stages read what
// earlier ones decided (the cameras in use and the stage that produced them).
class StagePlan {
 public:
  StagePlan(const PipelineOptions& o, SceneFacts facts)
      : o_(o), ws_(o.workspace_path), scene_(o.scene_path), facts_(std::move(facts)), cameras_(facts_.cameras) {}

  std::vector<Stage> Build() && {
    if (o_.Input() == InputKind::kVideo) AddFrames();
    if (dehaze_after_sfm_) {
      AddSfmInput();
      AddSfm();
      AddDehaze();
    } else {
      AddDehaze();
      if (sfm_poses_) AddSfm();
    }
    if (o_.pseudo_clean == "medium") AddDeveil();
    if (AnyDonor(o_, &splat::TrainBranchTraits::ensemble_prior)) AddDehazeEnsemble();
    AddSource();
    if (o_.refine == RefineMode::kOn || (o_.refine == RefineMode::kAuto && sfm_poses_)) AddRefine();
    if (AnyDonor(o_, &splat::TrainBranchTraits::depth_prior)) AddPriors();
    for (const std::string& branch : o_.donors) AddDonor(branch);
    if (!donor_renders_.empty()) AddDonorPool();
    if (o_.holdout_every > 0) AddHoldout();
    AddFinal();
    if (facts_.frames_only) AddFlythrough();
    if (!facts_.reference_dir.empty()) AddColorOracle();
    AddBaselines();
    if (!facts_.reference_dir.empty()) AddEval();
    AddReport();
    return std::move(stages_);
  }

 private:
  std::string Path(const std::string& rel) const { return (ws_ / rel).string(); }
  fs::path SourceRenders() const { return layout::RenderRgbDir(ws_ / "source"); }
  std::vector<std::string> StageNames() const {
    std::vector<std::string> names;
    for (const Stage& s : stages_) names.push_back(s.name);
    return names;
  }

  // A trainer's training-view set: the scene itself while its own cameras are used,
  // else the frames + the cameras in use (SfM-aligned or refined).
  Args SceneArgs(bool smoky) const {
    if (o_.HasScene() && o_.poses == PoseSource::kGiven && cameras_ != ws_ / "refine" / "sparse") {
      Args a{"--scene_path", scene_.string()};
      if (!smoky) Append(a, {"--Train.target_path", targets_});
      return a;
    }
    return {"--image_path", smoky ? facts_.train_images.string() : targets_, "--input_path", cameras_.string()};
  }

  // 0. A video's frames: the sharpest of each window, in time order.
  void AddFrames() {
    Args a{"extract_frames", "--video_path", o_.video_path, "--output_path", facts_.train_images.string()};
    Append(a, Section(o_, "Video"));
    stages_.push_back({.name = "frames",
                       .commands = {a},
                       .inputs = facts_.inputs,
                       .summary = "frames of the video, the sharpest of each window"});
  }

  // Frames without cameras have no COLMAP model until SfM ran, and the airlight from the
  // haze lines (the default's first choice) needs one: such frames are dehazed twice, once
  // with an airlight per frame for SfM, then with the SfM model for the models' targets.
  static bool DehazeAfterSfm(const PipelineOptions& o, const SceneFacts& facts) {
    const std::string scope = PassThroughValue(o, "--Dehaze.airlight_scope", "auto");
    return facts.frames_only && (scope == "auto" || scope == "haze_lines") && !HasPassThrough(o, "--Dehaze.airlight") &&
           !HasPassThrough(o, "--Dehaze.sparse_path");
  }

  // 1. Pseudo-clean frames (after SfM when dehaze_after_sfm_, with its model's haze lines).
  void AddDehaze() {
    Args a{"dehaze", "--image_path", facts_.train_images.string(), "--output_path", pseudo_clean_};
    Append(a, Section(o_, "Dehaze"));
    std::vector<std::string> deps;
    if (o_.Input() == InputKind::kVideo) deps.push_back("frames");
    if (dehaze_after_sfm_) {
      Append(a, {"--Dehaze.sparse_path", Path("sfm/colmap/sparse/0")});
      deps.push_back("sfm");
    }
    stages_.push_back({.name = "dehaze",
                       .commands = {a},
                       .depends_on = deps,
                       .inputs = facts_.inputs,
                       .summary = dehaze_after_sfm_ ? "dark channel prior on the smoky frames, airlight from the SfM "
                                                      "model's haze lines"
                                                    : "dark channel prior on the smoky frames"});
  }

  // 1'. (dehaze_after_sfm_) The frames SfM runs on: the dark channel prior with an airlight
  // per frame (the user's other --Dehaze options).
  void AddSfmInput() {
    Args a{"dehaze", "--image_path", facts_.train_images.string(), "--output_path", sfm_images_};
    Append(a, Section(o_, "Dehaze", {"--Dehaze.airlight_scope"}));
    Append(a, {"--Dehaze.airlight_scope", "frame"});
    std::vector<std::string> deps;
    if (o_.Input() == InputKind::kVideo) deps.push_back("frames");
    stages_.push_back({.name = sfm_images_stage_,
                       .commands = {a},
                       .depends_on = deps,
                       .inputs = facts_.inputs,
                       .summary = "dark channel prior (an airlight per frame) on the smoky frames, for SfM"});
  }

  void AddDehazeEnsemble() {
    Stage st{.name = "dehaze_ensemble",
             .depends_on = {"dehaze"},
             .summary = "DCP variants (patch 7 and 31) for the depth_ensemble clean prior"};
    ensemble_clean_ = targets_;  // the models' clean targets, then the DCP variants
    for (int patch : {7, 31}) {
      const std::string out = Path("dehaze_ensemble/p" + std::to_string(patch));
      Args a{"dehaze", "--image_path", facts_.train_images.string(), "--output_path", out};
      Append(a, Section(o_, "Dehaze", {"--Dehaze.patch_size"}));
      Append(a, {"--Dehaze.patch_size", std::to_string(patch)});
      st.commands.push_back(a);
      ensemble_clean_ += "," + out;
    }
    stages_.push_back(st);
  }

  // 2. Poses: SfM on the pseudo-clean frames, aligned to the given cameras (if any).
  void AddSfm() {
    Args sfm{"sfm", "--image_path", sfm_images_, "--workspace_path", Path("sfm/colmap")};
    Append(sfm, Section(o_, "SfM"));
    if (facts_.frames_only) {
      stages_.push_back({.name = "sfm",
                         .commands = {sfm},
                         .depends_on = {sfm_images_stage_},
                         .summary = "COLMAP SfM on the pseudo-clean frames: the poses of every registered frame"});
      cameras_ = facts_.cameras;
      pose_stage_ = cameras_stage_ = "sfm";
      return;
    }
    Args align{"model_aligner",   "--input_path",  Path("sfm/colmap/sparse/0"), "--ref_path",
               cameras_.string(), "--output_path", Path("sfm/aligned")};
    Append(align, Section(o_, "Align"));
    stages_.push_back({.name = "sfm",
                       .commands = {sfm, align},
                       .depends_on = {sfm_images_stage_},
                       .summary = "COLMAP SfM on the pseudo-clean frames, Sim3 to the given cameras"});
    cameras_ = ws_ / "sfm" / "aligned";
    pose_stage_ = cameras_stage_ = "sfm";
  }

  // A trainer run into WS/<name>/model (resumable, checkpointed).
  Args TrainArgs(const std::string& name, const Args& train_args, int iterations,
                 const std::set<std::string>& drop_train) const {
    Args train{"train", "--output_path", Path(name + "/model"), "--resume", "1"};
    Append(train, train_args);
    Append(train, Section(o_, "Train", drop_train));
    if (!HasPassThrough(o_, "--Train.iterations") || drop_train.count("--Train.iterations")) {
      Append(train, {"--Train.iterations", std::to_string(iterations)});
    }
    if (!HasPassThrough(o_, "--Train.checkpoint_every")) {
      Append(train, {"--Train.checkpoint_every", std::to_string(o_.checkpoint_every)});
    }
    if (o_.holdout_every > 0) Append(train, {"--Train.test_every", std::to_string(o_.holdout_every)});
    return train;
  }

  // 3. (and the donors, baselines) A trainer run and its render of the test cameras.
  void AddTrainAndRender(const std::string& name, const Args& train_args, int iterations,
                         const std::vector<std::string>& deps, const std::string& summary,
                         const std::set<std::string>& drop_train = {}, const std::vector<fs::path>& stage_inputs = {}) {
    const Args train = TrainArgs(name, train_args, iterations, drop_train);
    stages_.push_back({.name = name,
                       .commands = {train, TestRenderArgs(Path(name + "/model"), name)},
                       .depends_on = deps,
                       .inputs = stage_inputs,
                       .summary = summary});
  }

  // A model's render of the test cameras into WS/<name>/render.
  Args TestRenderArgs(const std::string& model, const std::string& name) const {
    Args render{"render",
                "--model_path",
                model,
                "--input_path",
                facts_.test_cameras,
                "--output_path",
                Path(name + "/" + layout::kRender)};
    Append(render, Section(o_, "Render"));
    return render;
  }

  // The poses, and the pseudo-clean frames where they are made after the poses.
  std::vector<std::string> SourceDeps() const {
    std::vector<std::string> deps = {pose_stage_};
    if (dehaze_after_sfm_) deps.push_back("dehaze");
    if (deveil_stage_) deps.push_back("deveil");
    return deps;
  }

  // 2b. (--Pipeline.pseudo_clean medium) The models' clean targets: a medium fitted to the
  // smoky frames (the DCP frames its weak prior), then the frames
  // de-veiled with its smoke. The source and every later stage train on these instead.
  void AddDeveil() {
    Args a = SceneArgs(true);
    Append(a, {"--Train.branch", "medium", "--Train.pseudo_clean_path", pseudo_clean_});
    Append(a, Section(o_, "Smoke"));
    Append(a, Section(o_, "Medium"));
    const Args train = TrainArgs("deveil", a, o_.deveil_iterations, kDonorOwnedTrainOptions);
    Args deveil{"deveil", "--model_path", Path("deveil/model"), "--output_path", Path("deveil/frames")};
    Append(deveil, SceneArgs(true));
    Append(deveil, Section(o_, "Deveil"));
    // The DCP frames supply the detail above --Deveil.detail_sigma px, where that is > 0.
    if (DetailSigma(o_) != 0.f && !HasPassThrough(o_, "--Deveil.detail_path")) {
      Append(deveil, {"--Deveil.detail_path", pseudo_clean_});
    }
    // The renders must see the background the medium was trained against.
    if (HasPassThrough(o_, "--Train.background") && !HasPassThrough(o_, "--Deveil.background")) {
      Append(deveil, {"--Deveil.background", PassThroughValue(o_, "--Train.background", "white")});
    }
    std::vector<std::string> deps = SourceDeps();
    if (std::find(deps.begin(), deps.end(), "dehaze") == deps.end()) deps.push_back("dehaze");
    stages_.push_back({.name = "deveil",
                       .commands = {train, deveil},
                       .depends_on = deps,
                       .summary = "the smoky frames de-veiled with a 3D smoke medium fitted to them"});
    targets_ = Path("deveil/frames");
    deveil_stage_ = true;
  }

  // 3a. The source model: clean-only 3DGS on the pseudo-clean frames (the method), or the
  // medium branch on the smoky frames with the pseudo-clean frames as its prior.
  void AddSource() {
    if (o_.source == "source") {
      AddTrainAndRender("source", SceneArgs(false), o_.iterations, SourceDeps(),
                        "clean-only 3DGS on the pseudo-clean frames");
      return;
    }
    Args a = SceneArgs(true);
    Append(a, {"--Train.branch", o_.source, "--Train.pseudo_clean_path", targets_});
    Append(a, Section(o_, "Smoke"));
    Append(a, Section(o_, "Medium"));
    AddTrainAndRender("source", a, o_.iterations, SourceDeps(),
                      o_.source + " model on the smoky frames (clean render = the source)", {"--Train.branch"});
  }

  // 4. Camera refinement against the source model (Ceres).
  void AddRefine() {
    Args r{"refine",          "--model_path",  Path("source/model"), "--image_path",      targets_,  "--input_path",
           cameras_.string(), "--output_path", Path("refine"),       "--Refine.jacobian", "analytic"};
    Append(r, Section(o_, "Refine", {"--Refine.jacobian"}));
    stages_.push_back({.name = "refine",
                       .commands = {r},
                       .depends_on = {"source"},
                       .summary = "photometric camera + exposure refinement (Ceres)"});
    cameras_ = ws_ / "refine" / "sparse";
    cameras_stage_ = "refine";
  }

  // 5. Depth priors: Embree ray casting of the source model, sparse COLMAP depth.
  void AddPriors() {
    const bool json_cameras = cameras_ == scene_ / "transforms_train.json";
    Args d{"depth_prior",
           "--model_path",
           Path("source/model"),
           "--input_path",
           json_cameras ? scene_.string() : cameras_.string(),
           "--output_path",
           Path("priors")};
    if (json_cameras) Append(d, {"--DepthPrior.split", "train"});
    Append(d, Section(o_, "DepthPrior"));
    stages_.push_back({.name = "priors",
                       .commands = {d},
                       .depends_on = {"source", cameras_stage_},
                       .summary = "ray-cast depth of the source model + sparse depth"});
  }

  // 6. A donor: a smoke-aware branch on the raw smoky frames.
  void AddDonor(const std::string& branch) {
    if (branch == "medium" && deveil_stage_ && o_.medium_donor == "deveil") return AddDeveilDonor();
    const splat::TrainBranchTraits& traits = DonorTraits(branch);
    Args a = SceneArgs(true);
    Append(a,
           {"--Train.branch", branch, "--Train.pseudo_clean_path", traits.ensemble_prior ? ensemble_clean_ : targets_});
    std::vector<std::string> deps = {"source", cameras_stage_};
    if (traits.depth_prior) {
      Append(a, {"--Train.depth_prior_path", Path("priors")});
      deps.push_back("priors");
    }
    if (traits.ensemble_prior) deps.push_back("dehaze_ensemble");
    Append(a, Section(o_, "Smoke"));
    if (traits.medium) Append(a, Section(o_, "Medium"));
    AddTrainAndRender("donors/" + branch, a, o_.donor_iterations, deps, "donor " + branch + " (smoke-aware)",
                      kDonorOwnedTrainOptions);
    AddDonorOutputs(branch, ws_ / "donors" / branch / "model");
  }

  // 6'. (--Pipeline.medium_donor deveil) The medium donor is the deveil stage's medium: its
  // clean render at the test cameras, no second medium trained (as good, measured: README).
  void AddDeveilDonor() {
    const std::string name = "donors/medium";
    stages_.push_back({.name = name,
                       .commands = {TestRenderArgs(Path("deveil/model"), name)},
                       .depends_on = {"deveil"},
                       .summary = "donor medium: the deveil stage's medium, rendered"});
    AddDonorOutputs("medium", ws_ / "deveil" / "model");
  }

  void AddDonorOutputs(const std::string& branch, const fs::path& model) {
    donor_renders_.push_back(layout::RenderRgbDir(ws_ / "donors" / branch));
    donor_stages_.push_back("donors/" + branch);
    donor_models_[branch] = model;
  }

  void AddDonorPool() {
    stages_.push_back({.name = "donor_pool",
                       .in_process = [renders = donor_renders_](const fs::path& dir) { WriteDonorPool(renders, dir); },
                       .depends_on = donor_stages_,
                       .summary = "geometric mean of the donors' test renders"});
  }

  // 6b. Hold-out check: each donor renders the training cameras; its held-out frames are
  // re-smoked with the nearest training frame's learned smoke and scored (no reference).
  void AddHoldout() {
    // The cameras the donors trained with (a scene's trainers load the scene's train split).
    const bool scene_cameras = o_.HasScene() && o_.poses == PoseSource::kGiven && cameras_ != ws_ / "refine" / "sparse";
    const fs::path cameras = scene_cameras ? scene_ : cameras_;
    const std::string split = scene_cameras ? "train" : "test";
    Stage st{.name = "holdout",
             .depends_on = donor_stages_,
             .summary = "held-out frames re-smoked from the donors vs the real smoky frames (smoky_psnr)"};
    std::vector<HoldoutDonor> donors;
    for (const std::string& b : o_.donors) {
      const fs::path renders = ws_ / "holdout" / "renders" / b;
      Args render{"render",       "--model_path",   donor_models_.at(b).string(),
                  "--input_path", cameras.string(), "--Render.split",
                  split,          "--output_path",  renders.string()};
      Append(render, Section(o_, "Render", {"--Render.split", "--Render.images"}));
      st.commands.push_back(render);
      donors.push_back({b, donor_models_.at(b), renders});
    }
    st.in_process = [donors, cameras, split, smoky = facts_.train_images](const fs::path& dir) {
      EvaluateHoldout(donors, cameras, split, smoky, dir);
    };
    stages_.push_back(st);
  }

  // 7. Harmonization -> WS/final/ (names as the scene's test images).
  void AddFinal() {
    std::string refs;
    for (const fs::path& d : donor_renders_) {
      if (!refs.empty()) refs += ',';
      refs += d.string();
    }
    Args h{"harmonize",     "--source_path", SourceRenders().string(), "--reference_paths", refs,
           "--output_path", Path("final")};
    Append(h, Section(o_, "Harmonize"));
    std::vector<std::string> deps = donor_stages_;
    deps.push_back("source");
    stages_.push_back({.name = "final",
                       .commands = {h},
                       .in_process =
                           [views = facts_.test_views, frames_only = facts_.frames_only, cameras = facts_.test_cameras,
                            o = o_](const fs::path& dir) {
                             if (!frames_only) return RenameToTestNames(dir, views);
                             RenameToTestNames(dir, LoadCameraSet(cameras));
                             WriteVideo(ListImageFiles(dir), dir / "restored.mp4", RestoredVideoFps(o));
                           },
                       .depends_on = deps,
                       .key_extra = facts_.frames_only ? "output_fps " + std::to_string(o_.output_fps) : "",
                       .summary = "LAB Reinhard harmonization against the donor ensemble"});
  }

  // 7a. Frames without cameras: a fly-through along the capture, the smoky input beside it,
  // in the restored frames' colours.
  void AddFlythrough() {
    Args r{"render_path",
           "--model_path",
           Path("source/model"),
           "--input_path",
           cameras_.string(),
           "--output_path",
           Path("flythrough"),
           "--image_path",
           facts_.train_images.string(),
           "--Path.side_by_side",
           "1",
           "--Path.color_path",
           Path("final")};
    Append(r, Section(o_, "Path", {"--Path.side_by_side", "--Path.color_path"}));
    stages_.push_back({.name = "flythrough",
                       .commands = {r},
                       .depends_on = {"final", cameras_stage_},
                       .summary = "fly-through along the capture (spline through the poses), smoky input beside"});
  }

  // 7b. Diagnostic that READS THE REFERENCE (never a result): the source render
  // Reinhard-transferred to the clean test view's own LAB statistics, through the same
  // blur and JPEG as final. final vs color_oracle shows how much of the remaining error
  // is global colour, i.e. what a perfect clean-colour estimate would give.
  void AddColorOracle() {
    Args h{"harmonize",
           "--source_path",
           SourceRenders().string(),
           "--reference_paths",
           facts_.reference_dir.string(),
           "--output_path",
           Path(kColorOracleStage)};
    // The clean view is the only "donor" here: the veil test must not drop it.
    Append(h, Section(o_, "Harmonize", {"--Harmonize.include_source", "--Harmonize.min_donor_contrast"}));
    Append(h, {"--Harmonize.include_source", "0"});
    stages_.push_back(
        {.name = kColorOracleStage,
         .commands = {h},
         .in_process = [views = facts_.test_views](const fs::path& dir) { RenameToTestNames(dir, views); },
         .depends_on = {"source"},
         .inputs = {facts_.reference_dir},
         .summary = "DIAGNOSTIC (reads the clean references): source render with the reference's LAB statistics"});
  }

  // 8. Baselines: plain 3DGS on the smoky frames, and on the clean ones (oracle).
  void AddBaselines() {
    std::set<std::string> baselines(o_.baselines.begin(), o_.baselines.end());
    // "vanilla" adds the oracle only when clean frames exist; asking for it without them is an error.
    if (baselines.count("vanilla") && facts_.has_clean_train) baselines.insert("oracle");
    if (baselines.count("oracle") && !facts_.has_clean_train) {
      throw Error("--Pipeline.baselines oracle needs a RealX3D scene with clean val/ frames");
    }
    std::vector<fs::path> oracle_inputs = facts_.inputs;
    oracle_inputs.insert(oracle_inputs.end(), facts_.clean_inputs.begin(), facts_.clean_inputs.end());
    for (const std::string& b : {std::string("vanilla"), std::string("oracle")}) {
      if (!baselines.count(b)) continue;
      Args a = o_.HasScene() ? Args{"--scene_path", scene_.string()}
                             : Args{"--image_path", facts_.train_images.string(), "--input_path", cameras_.string()};
      if (b == "oracle") Append(a, {"--Train.clean_targets", "1"});
      // Baselines use the given cameras (or the SfM ones), not the pseudo-clean frames.
      // ... which are refine's once it ran (a scene's trainers read the scene's own).
      const bool own_cameras = o_.HasScene() && !sfm_poses_;
      const std::vector<std::string> deps = own_cameras || cameras_stage_ == "dehaze"
                                                ? std::vector<std::string>{}
                                                : std::vector<std::string>{cameras_stage_};
      AddTrainAndRender(
          "baselines/" + b, a, o_.iterations, deps,
          b == "vanilla" ? "baseline: plain 3DGS on the smoky frames" : "oracle: 3DGS on the clean frames", {},
          b == "oracle" ? oracle_inputs : facts_.inputs);
      baselines_.push_back(b);
    }
  }

  // The rendered methods, in the order of the tables: name -> folder of its test views.
  std::vector<std::pair<std::string, std::string>> Evaluated() const {
    std::vector<std::pair<std::string, std::string>> out = {{"final", Path("final")},
                                                            {"source", SourceRenders().string()}};
    for (const std::string& b : o_.donors)
      out.push_back({"donor_" + b, layout::RenderRgbDir(ws_ / "donors" / b).string()});
    if (!donor_renders_.empty()) out.push_back({"donor_pool", (ws_ / "donor_pool" / layout::kRgb).string()});
    if (!facts_.reference_dir.empty()) out.push_back({"color_oracle", Path(kColorOracleStage)});
    for (const std::string& b : baselines_) out.push_back({b, layout::RenderRgbDir(ws_ / "baselines" / b).string()});
    return out;
  }

  // 9. Evaluation against the clean references.
  void AddEval() {
    Stage st{.name = "eval",
             .depends_on = StageNames(),
             .inputs = {facts_.reference_dir},
             .summary = "PSNR / SSIM / LPIPS against the clean test views"};
    std::vector<std::string> names;
    for (const auto& [name, pred] : Evaluated()) {
      Args e{
          "evaluate",           "--pred_path",       pred, "--ref_path", facts_.reference_dir.string(), "--output_path",
          Path("eval/" + name), "--Eval.scene_name", name};
      if (!o_.lpips_model.empty()) Append(e, {"--Eval.lpips_model", o_.lpips_model});
      // Frames SfM left out have no restoration (they are reported by name instead).
      if (facts_.frames_only && !HasPassThrough(o_, "--Eval.allow_missing")) Append(e, {"--Eval.allow_missing", "1"});
      Append(e, Section(o_, "Eval", {"--Eval.scene_name"}));
      st.commands.push_back(e);
      names.push_back(name);
    }
    st.in_process = [names, ws = ws_, holdout = o_.holdout_every > 0](const fs::path&) {
      WriteEvalSummary(ws, names, holdout ? ws / "holdout" / "results.json" : fs::path());
    };
    stages_.push_back(st);
  }

  // 10. Report.
  void AddReport() {
    const std::string scene_name = SceneName(o_);
    std::vector<std::pair<std::string, fs::path>> panels;
    for (const auto& [name, pred] : Evaluated()) panels.push_back({name, pred});
    SceneReportMedia media;
    if (facts_.frames_only) media = {facts_.train_images, ws_ / "flythrough", {}};
    if (sfm_poses_) media.sfm_summary = SfmSummaryPath(ws_);
    if (o_.holdout_every > 0) media.holdout_results = ws_ / "holdout" / "results.json";
    stages_.push_back({.name = "report",
                       .in_process =
                           [ws = ws_, scene_name, panels, refs = facts_.reference_dir, media](const fs::path& dir) {
                             WriteSceneReport(ws, scene_name, panels, refs, dir / "report.html", media);
                           },
                       .depends_on = StageNames(),
                       .summary = "self-contained HTML report"});
  }

  const PipelineOptions& o_;
  const fs::path ws_, scene_;
  const SceneFacts facts_;
  const bool sfm_poses_ = o_.poses == PoseSource::kSfm || facts_.frames_only;
  const std::string pseudo_clean_ = Path("dehaze/frames");
  const bool dehaze_after_sfm_ = DehazeAfterSfm(o_, facts_);
  const std::string sfm_images_stage_ = dehaze_after_sfm_ ? "sfm_input" : "dehaze";  // the frames SfM runs on
  const std::string sfm_images_ = dehaze_after_sfm_ ? Path("sfm_input/frames") : pseudo_clean_;
  std::string targets_ = pseudo_clean_;  // the models' clean targets (deveil/frames after AddDeveil)
  bool deveil_stage_ = false;
  std::map<std::string, fs::path> donor_models_;  // donor branch -> its model folder
  std::string ensemble_clean_;                    // the clean prior of the depth_ensemble donor
  fs::path cameras_;                              // the cameras in use (given, SfM-aligned, refined)
  std::string pose_stage_ = "dehaze";             // the stage that produced the poses
  std::string cameras_stage_ = "dehaze";          // ... and the cameras in use
  std::vector<fs::path> donor_renders_;
  std::vector<std::string> donor_stages_, baselines_;
  std::vector<Stage> stages_;
};

}  // namespace

std::vector<Stage> BuildPipelineStages(const PipelineOptions& o) { return StagePlan(o, ReadSceneFacts(o)).Build(); }

PipelineResult RunPipeline(const PipelineOptions& options, const fs::path& smokegs,
                           const std::function<void(const std::string&)>& log,
                           const std::function<void(std::string_view)>& echo) {
  options.Check();
  EnsureDirectory(options.workspace_path);
  const WorkspaceLock lock(options.workspace_path);
  const std::vector<Stage> stages = BuildPipelineStages(options);
  StageRunner runner(options.workspace_path, smokegs, log, echo);
  PipelineResult result;
  result.stages = runner.Run(stages, options.from_stage);
  const fs::path ws(options.workspace_path);
  result.final_dir = ws / "final";
  result.report_path = ws / "report" / "report.html";
  if (fs::exists(ws / "eval" / "summary.json")) result.summary_path = ws / "eval" / "summary.json";
  // Only what this run's stages made (a workspace may hold files of an earlier configuration).
  if (options.holdout_every > 0 && fs::exists(ws / "holdout" / "results.json")) {
    result.holdout_path = ws / "holdout" / "results.json";
  }
  if ((options.PosesFromFrames() || options.poses == PoseSource::kSfm) && fs::exists(SfmSummaryPath(ws))) {
    result.sfm_summary_path = SfmSummaryPath(ws);
    const nlohmann::json sfm = ReadJsonFile(result.sfm_summary_path);
    result.unregistered_frames = sfm.value("unregistered", std::vector<std::string>{});
  }
  return result;
}

}  // namespace smokegs::pipeline
