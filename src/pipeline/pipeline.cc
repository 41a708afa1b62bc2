#include "smokegs/pipeline/pipeline.h"

#include <algorithm>
#include <set>

#include "smokegs/harmonize/harmonize.h"
#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/image.h"
#include "smokegs/io/layout.h"
#include "smokegs/io/scene.h"
#include "smokegs/io/view_names.h"
#include "smokegs/pipeline/report.h"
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

bool HasPassThrough(const PipelineOptions& o, const std::string& key) {
  const std::string section = key.substr(2, key.find('.') - 2);
  const auto it = o.pass_through.find(section);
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
  static const std::vector<std::string> sections = {"Dehaze", "SfM",    "Train",     "Smoke", "DepthPrior",
                                                    "Refine", "Render", "Harmonize", "Eval",  "Align"};
  return sections;
}

namespace {
std::string SectionOf(const std::string& arg) {
  const size_t dot = arg.find('.');
  return (arg.rfind("--", 0) == 0 && dot != std::string::npos) ? arg.substr(2, dot - 2) : "";
}
}  // namespace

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

void PipelineOptions::Check() const {
  if (workspace_path.empty()) throw Error("--workspace_path is required");
  if (HasScene() == (!image_path.empty() || !input_path.empty())) {
    throw Error("give either --scene_path (a RealX3D scene) or --image_path + --input_path (a COLMAP workspace)");
  }
  if (!HasScene() && (image_path.empty() || input_path.empty())) {
    throw Error("a COLMAP workspace needs both --image_path and --input_path");
  }
  if (HasScene() && !IsRealX3DScene(scene_path)) {
    throw FileError(scene_path, "not a RealX3D-layout scene (needs train/ and transforms_*.json or sparse/0)");
  }
  if (poses != "given" && poses != "sfm") throw Error("--Pipeline.poses must be given or sfm, not '" + poses + "'");
  if (refine != "auto" && refine != "on" && refine != "off") {
    throw Error("--Pipeline.refine must be auto, on or off, not '" + refine + "'");
  }
  const std::vector<std::string> known = splat::DonorBranchNames();
  for (const std::string& d : donors) {
    if (std::find(known.begin(), known.end(), d) == known.end()) {
      throw Error("--Pipeline.donors: unknown donor '" + d + "' (" + splat::JoinNames(known) + ")");
    }
  }
  for (const std::string& b : baselines) {
    if (b != "vanilla" && b != "oracle") throw Error("--Pipeline.baselines: unknown baseline '" + b + "' (vanilla, oracle)");
  }
  if (iterations <= 0 || donor_iterations <= 0) throw Error("--Pipeline iteration counts must be > 0");
  if (checkpoint_every <= 0) throw Error("--Pipeline.checkpoint_every must be > 0");
  const fs::path ws(workspace_path);
  CheckOutputNotInsideInputFolders(ws, {scene_path, image_path, input_path});
}

std::vector<Stage> BuildPipelineStages(const PipelineOptions& o) {
  const fs::path ws(o.workspace_path);
  const fs::path scene(o.scene_path);
  std::vector<Stage> stages;
  auto path = [&](const std::string& rel) { return (ws / rel).string(); };

  // Scene facts.
  std::vector<View> test_views;
  bool has_clean_train = false;
  fs::path reference_dir;
  fs::path train_images;
  fs::path cameras;  // the training cameras' model (or JSON), for refine and priors
  std::vector<fs::path> inputs, clean_inputs;  // hashed by content: the smoky frames + cameras; the clean frames
  if (o.HasScene()) {
    const Scene s = LoadRealX3DScene(scene);
    test_views = s.test_views;
    has_clean_train = s.HasCleanTrain();
    if (s.HasTestImages()) reference_dir = scene / "test";
    train_images = scene / "train";
    cameras = fs::exists(scene / "sparse" / "0") ? scene / "sparse" / "0" : scene / "transforms_train.json";
    inputs = {scene / "train", scene / "transforms_train.json", scene / "transforms_test.json", scene / "sparse"};
    if (has_clean_train) clean_inputs = {scene / "val", scene / "transforms_val.json"};
  } else {
    test_views = LoadCameraSet(o.input_path);
    if (!o.reference_path.empty()) reference_dir = o.reference_path;
    train_images = o.image_path;
    cameras = o.input_path;
    inputs = {o.image_path, o.input_path};
  }
  if (test_views.empty()) throw Error("the scene has no test cameras to restore");
  const std::string test_cameras = o.HasScene() ? scene.string() : o.input_path;
  const bool refine = o.refine == "on" || (o.refine == "auto" && o.poses == "sfm");

  // 1. Pseudo-clean frames.
  const std::string pseudo_clean = path("dehaze/frames");
  stages.push_back({"dehaze", {Args{"dehaze", "--image_path", train_images.string(), "--output_path", pseudo_clean}},
                    {}, {}, inputs, "dark channel prior on the smoky frames"});
  Append(stages.back().commands[0], Section(o, "Dehaze"));
  const bool ensemble = std::any_of(o.donors.begin(), o.donors.end(),
                                    [](const std::string& d) { return DonorTraits(d).ensemble_prior; });
  std::string ensemble_clean = pseudo_clean;
  if (ensemble) {
    Stage st{"dehaze_ensemble", {}, {}, {"dehaze"}, {}, "DCP variants (patch 7 and 31) for the depth_ensemble clean prior"};
    for (int patch : {7, 31}) {
      Args a{"dehaze", "--image_path", train_images.string(), "--output_path", path("dehaze_ensemble/p" + std::to_string(patch))};
      Append(a, Section(o, "Dehaze", {"--Dehaze.patch_size"}));
      Append(a, {"--Dehaze.patch_size", std::to_string(patch)});
      st.commands.push_back(a);
      ensemble_clean += "," + path("dehaze_ensemble/p" + std::to_string(patch));
    }
    stages.push_back(st);
  }

  // 2. Poses: the given ones, or SfM on the pseudo-clean frames aligned to them.
  Args smoky_scene_args, clean_scene_args;  // training-view sets of the trainers
  std::string pose_stage = "dehaze";
  if (o.poses == "sfm") {
    Stage st{"sfm", {}, {}, {"dehaze"}, {}, "COLMAP SfM on the pseudo-clean frames, Sim3 to the given cameras"};
    Args sfm{"sfm", "--image_path", pseudo_clean, "--workspace_path", path("sfm/colmap")};
    Append(sfm, Section(o, "SfM"));
    Args align{"model_aligner", "--input_path", path("sfm/colmap/sparse/0"), "--ref_path", cameras.string(),
               "--output_path", path("sfm/aligned")};
    Append(align, Section(o, "Align"));
    st.commands = {sfm, align};
    stages.push_back(st);
    cameras = ws / "sfm" / "aligned";
    pose_stage = "sfm";
  }
  auto scene_args = [&](bool smoky) -> Args {
    if (o.HasScene() && o.poses == "given" && cameras != ws / "refine" / "sparse") {
      Args a{"--scene_path", scene.string()};
      if (!smoky) Append(a, {"--Train.target_path", pseudo_clean});
      return a;
    }
    return {"--image_path", smoky ? train_images.string() : pseudo_clean, "--input_path", cameras.string()};
  };
  clean_scene_args = scene_args(false);

  auto train_and_render = [&](const std::string& name, Args train_args, int iterations, const std::vector<std::string>& deps,
                              const std::string& summary, const std::set<std::string>& drop_train = {},
                              const std::vector<fs::path>& stage_inputs = {}) {
    Args train{"train", "--output_path", path(name + "/model"), "--resume", "1"};
    Append(train, train_args);
    Append(train, Section(o, "Train", drop_train));
    if (!HasPassThrough(o, "--Train.iterations") || drop_train.count("--Train.iterations")) {
      Append(train, {"--Train.iterations", std::to_string(iterations)});
    }
    if (!HasPassThrough(o, "--Train.checkpoint_every")) Append(train, {"--Train.checkpoint_every", std::to_string(o.checkpoint_every)});
    Args render{"render", "--model_path", path(name + "/model"), "--input_path", test_cameras, "--output_path", path(name + "/" + layout::kRender)};
    Append(render, Section(o, "Render"));
    stages.push_back({name, {train, render}, {}, deps, stage_inputs, summary});
  };

  // 3. The sharp source model on the pseudo-clean frames.
  train_and_render("source", clean_scene_args, o.iterations, {pose_stage}, "clean-only 3DGS on the pseudo-clean frames");

  // 4. Camera refinement against the source model (Ceres).
  std::string cameras_stage = pose_stage;
  if (refine) {
    Args r{"refine", "--model_path", path("source/model"), "--image_path", pseudo_clean, "--input_path", cameras.string(),
           "--output_path", path("refine"), "--Refine.jacobian", "analytic"};
    Append(r, Section(o, "Refine", {"--Refine.jacobian"}));
    stages.push_back({"refine", {r}, {}, {"source"}, {}, "photometric camera + exposure refinement (Ceres)"});
    cameras = ws / "refine" / "sparse";
    cameras_stage = "refine";
  }
  smoky_scene_args = scene_args(true);

  // 5. Depth priors: Embree ray casting of the source model, sparse COLMAP depth.
  const bool any_depth = std::any_of(o.donors.begin(), o.donors.end(),
                                     [](const std::string& d) { return DonorTraits(d).depth_prior; });
  if (any_depth) {
    Args d{"depth_prior", "--model_path", path("source/model"), "--input_path",
           cameras == scene / "transforms_train.json" ? scene.string() : cameras.string(), "--output_path", path("priors")};
    if (cameras == scene / "transforms_train.json") Append(d, {"--DepthPrior.split", "train"});
    Append(d, Section(o, "DepthPrior"));
    stages.push_back({"priors", {d}, {}, {"source", cameras_stage}, {}, "ray-cast depth of the source model + sparse depth"});
  }

  // 6. Donors: smoke-aware branches on the raw smoky frames.
  std::vector<fs::path> donor_renders;
  for (const std::string& branch : o.donors) {
    Args a = smoky_scene_args;
    const splat::TrainBranchTraits& traits = DonorTraits(branch);
    Append(a, {"--Train.branch", branch, "--Train.pseudo_clean_path", traits.ensemble_prior ? ensemble_clean : pseudo_clean});
    std::vector<std::string> deps = {"source", cameras_stage};
    if (traits.depth_prior) {
      Append(a, {"--Train.depth_prior_path", path("priors")});
      deps.push_back("priors");
    }
    if (traits.ensemble_prior) deps.push_back("dehaze_ensemble");
    Args smoke = Section(o, "Smoke");
    Append(a, smoke);
    train_and_render("donors/" + branch, a, o.donor_iterations, deps, "donor " + branch + " (smoke-aware)",
                     {"--Train.iterations", "--Train.seed", "--Train.branch"});
    donor_renders.push_back(layout::RenderRgbDir(ws / "donors" / branch));
  }
  std::vector<std::string> donor_stages;
  for (const std::string& b : o.donors) donor_stages.push_back("donors/" + b);
  if (!donor_renders.empty()) {
    stages.push_back({"donor_pool", {}, [donor_renders](const fs::path& dir) { WriteDonorPool(donor_renders, dir); },
                      donor_stages, {}, "geometric mean of the donors' test renders"});
  }

  // 7. Harmonization -> WS/final/ (names as the scene's test images).
  {
    std::string refs;
    for (const fs::path& d : donor_renders) refs += (refs.empty() ? "" : ",") + d.string();
    Args h{"harmonize", "--source_path", layout::RenderRgbDir(ws / "source").string(), "--reference_paths", refs, "--output_path", path("final")};
    Append(h, Section(o, "Harmonize"));
    std::vector<std::string> deps = donor_stages;
    deps.push_back("source");
    stages.push_back({"final", {h}, [test_views](const fs::path& dir) { RenameToTestNames(dir, test_views); }, deps, {},
                      "LAB Reinhard harmonization against the donor ensemble"});
  }

  // 7b. Diagnostic that READS THE REFERENCE (never a result): the source render
  // Reinhard-transferred to the clean test view's own LAB statistics, through the same
  // blur and JPEG as final. final vs color_oracle shows how much of the remaining error
  // is global colour, i.e. what a perfect clean-colour estimate would give.
  if (!reference_dir.empty()) {
    Args h{"harmonize", "--source_path", layout::RenderRgbDir(ws / "source").string(), "--reference_paths", reference_dir.string(),
           "--output_path", path(kColorOracleStage)};
    // The clean view is the only "donor" here: the veil test must not drop it.
    Append(h, Section(o, "Harmonize", {"--Harmonize.include_source", "--Harmonize.min_donor_contrast"}));
    Append(h, {"--Harmonize.include_source", "0"});
    stages.push_back({kColorOracleStage, {h}, [test_views](const fs::path& dir) { RenameToTestNames(dir, test_views); },
                      {"source"}, {reference_dir},
                      "DIAGNOSTIC (reads the clean references): source render with the reference's LAB statistics"});
  }

  // 8. Baselines.
  std::vector<std::pair<std::string, std::string>> evaluated = {{"final", path("final")}, {"source", layout::RenderRgbDir(ws / "source").string()}};
  for (const std::string& b : o.donors) evaluated.push_back({"donor_" + b, layout::RenderRgbDir(ws / "donors" / b).string()});
  if (!donor_renders.empty()) evaluated.push_back({"donor_pool", (ws / "donor_pool" / layout::kRgb).string()});
  if (!reference_dir.empty()) evaluated.push_back({"color_oracle", path(kColorOracleStage)});
  std::set<std::string> baselines(o.baselines.begin(), o.baselines.end());
  if (baselines.count("vanilla") && has_clean_train) baselines.insert("oracle");
  // "vanilla" adds the oracle only when clean frames exist; asking for it without them is an error.
  if (baselines.count("oracle") && !has_clean_train) {
    throw Error("--Pipeline.baselines oracle needs a RealX3D scene with clean val/ frames");
  }
  std::vector<fs::path> oracle_inputs = inputs;
  oracle_inputs.insert(oracle_inputs.end(), clean_inputs.begin(), clean_inputs.end());
  for (const std::string& b : {std::string("vanilla"), std::string("oracle")}) {
    if (!baselines.count(b)) continue;
    Args a = o.HasScene() ? Args{"--scene_path", scene.string()} : Args{"--image_path", train_images.string(), "--input_path", cameras.string()};
    if (b == "oracle") Append(a, {"--Train.clean_targets", "1"});
    // Baselines use the given cameras (or the SfM ones), not the pseudo-clean frames.
    const std::vector<std::string> deps = o.poses == "sfm" ? std::vector<std::string>{"sfm"} : std::vector<std::string>{};
    train_and_render("baselines/" + b, a, o.iterations, deps,
                     b == "vanilla" ? "baseline: plain 3DGS on the smoky frames" : "oracle: 3DGS on the clean frames",
                     {}, b == "oracle" ? oracle_inputs : inputs);
    evaluated.push_back({b, layout::RenderRgbDir(ws / "baselines" / b).string()});
  }

  // 9. Evaluation against the clean references.
  std::vector<std::string> all_before;
  for (const Stage& s : stages) all_before.push_back(s.name);
  if (!reference_dir.empty()) {
    Stage st{"eval", {}, {}, all_before, {reference_dir}, "PSNR / SSIM / LPIPS against the clean test views"};
    for (const auto& [name, pred] : evaluated) {
      Args e{"evaluate", "--pred_path", pred, "--ref_path", reference_dir.string(), "--output_path", path("eval/" + name),
             "--Eval.scene_name", name};
      if (!o.lpips_model.empty()) Append(e, {"--Eval.lpips_model", o.lpips_model});
      Append(e, Section(o, "Eval", {"--Eval.scene_name"}));
      st.commands.push_back(e);
    }
    std::vector<std::string> names;
    for (const auto& p : evaluated) names.push_back(p.first);
    st.in_process = [names, ws](const fs::path&) { WriteEvalSummary(ws, names); };
    stages.push_back(st);
    all_before.push_back("eval");
  }

  // 10. Report.
  {
    const std::string scene_name = o.HasScene() ? scene.filename().string() : fs::path(o.image_path).parent_path().filename().string();
    std::vector<std::pair<std::string, fs::path>> panels;
    for (const auto& [name, pred] : evaluated) panels.push_back({name, pred});
    stages.push_back({"report", {}, [ws, scene_name, panels, reference_dir](const fs::path& dir) {
                        WriteSceneReport(ws, scene_name, panels, reference_dir, dir / "report.html");
                      },
                      all_before, {}, "self-contained HTML report"});
  }
  return stages;
}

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
  return result;
}

}  // namespace smokegs::pipeline
