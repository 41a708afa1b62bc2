// The end-to-end method as workspace stages (stage.h), each a few `smokegs` commands:
//
//   dehaze [+ dehaze_ensemble] -> [sfm] -> [deveil] -> source -> [refine] -> priors -> donors/<branch>
//   -> donor_pool -> final (harmonized test views) -> [baselines/<name>] -> [eval] -> report
//
// Inputs: a RealX3D-layout scene (train/ smoky frames, test cameras, optional val/ and
// test/ clean references, optional sparse/0), a COLMAP workspace (smoky images + model;
// the model's own views are restored), or no cameras at all: a folder of smoky frames or
// a smoky video (frames extracted, the sharpest of each window). Without cameras the
// poses come from COLMAP SfM on the pseudo-clean frames (no Sim3: the SfM frame is the
// scene's), every registered frame is restored (WS/final/<frame name> + restored.mp4)
// and the frames SfM left out are reported by name:
//
//   [frames] -> dehaze -> sfm -> source -> refine -> priors -> donors -> ... -> final Options of the stage commands
//   pass
// through by section (--Train.*, --Dehaze.*, ...), see PassThroughSections().
#pragma once

#include <filesystem>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "smokegs/io/enum_table.h"
#include "smokegs/pipeline/stage.h"
#include "smokegs/splat/train_smoke.h"

namespace smokegs::pipeline {

enum class PoseSource { kGiven, kSfm };      // the given cameras | COLMAP SfM on the dehazed frames, Sim3 to them
enum class RefineMode { kAuto, kOn, kOff };  // auto: on with SfM poses
const EnumTable<PoseSource>& PoseSources();  // "given", "sfm"
const EnumTable<RefineMode>& RefineModes();  // "auto", "on", "off"

enum class InputKind { kScene, kColmapWorkspace, kFrames, kVideo };

struct PipelineOptions {
  std::string scene_path;      // RealX3D scene, or:
  std::string image_path;      // smoky frames (alone: poses by SfM; with input_path: a COLMAP workspace)
  std::string input_path;      //   + model (folder) of those images
  std::string video_path;      // or a smoky video (frames extracted, poses by SfM)
  std::string reference_path;  // optional clean references (file names as the images / frames)
  double output_fps = 0;       // restored.mp4 (no cameras given): 0 = the video's kept-frame rate, 10 for frames
  std::string workspace_path;
  PoseSource poses = PoseSource::kGiven;
  RefineMode refine = RefineMode::kAuto;
  std::vector<std::string> donors = splat::DefaultDonorBranchNames();  // the branch table's default donors
  std::string source = "source";  // the source model's branch: source (the method) or medium
  // The models' clean targets: medium (the smoky frames de-veiled with a medium fitted to
  // them, splat/medium_deveil.h; the default) or dcp (the dark channel prior's frames, the
  // method's).
  std::string pseudo_clean = "medium";
  // With pseudo_clean medium, the medium donor: deveil (the deveil stage's medium, rendered at
  // the test cameras; no second medium trained) or train (a medium trained again, on the
  // de-veiled frames, for --Pipeline.donor_iterations steps).
  std::string medium_donor = "deveil";
  std::vector<std::string> baselines;  // vanilla (+ oracle when clean frames exist), oracle
  int iterations = 5000;               // source model and baselines (the method's 5,000)
  int donor_iterations = 1000;         // each donor (the authors' donor recipe)
  int deveil_iterations = 1000;        // the medium of --Pipeline.pseudo_clean medium
  std::string lpips_model;             // ONNX for LPIPS in the evaluation (empty: LPIPS null)
  std::string from_stage;              // restart point (that stage and every later one rerun)
  int checkpoint_every = 250;          // trainers' checkpoint period (resume granularity)
  int holdout_every = 0;  // > 0: every N-th training frame left out of training, re-smoked and scored (holdout.h)
  // Stage options by section ("Train" -> {"--Train.seed", "3", ...}).
  std::map<std::string, std::vector<std::string>> pass_through;
  void Check() const;
  bool HasScene() const { return !scene_path.empty(); }
  InputKind Input() const;
  bool PosesFromFrames() const { return Input() == InputKind::kFrames || Input() == InputKind::kVideo; }
};

// Sections a pipeline passes to its stage commands.
const std::vector<std::string>& PassThroughSections();

// True for "--<Section>.<key>" of a pass-through section.
bool IsPassThroughOption(const std::string& arg);

// Moves every `--<Section>.<key> <value>` of a pass-through section out of `args` into
// options->pass_through (so the pipeline's own parser sees only its options).
std::vector<std::string> ExtractPassThrough(const std::vector<std::string>& args, PipelineOptions* options);

// The stages for these options (pure: reads the scene's layout, runs nothing).
std::vector<Stage> BuildPipelineStages(const PipelineOptions& options);

struct PipelineResult {
  std::vector<StageRecord> stages;
  std::filesystem::path final_dir, report_path, summary_path;  // summary: eval/summary.json, if evaluated
  std::filesystem::path sfm_summary_path;                      // WS/sfm/colmap/sfm_summary.json, if SfM ran
  std::vector<std::string> unregistered_frames;                // frames SfM left out (not restored)
  std::filesystem::path holdout_path;                          // WS/holdout/results.json, if held out
};

// Where the SfM stage of a workspace writes its summary.
std::filesystem::path SfmSummaryPath(const std::filesystem::path& workspace);

// Runs (or resumes) the pipeline with `smokegs` as the stage binary.
PipelineResult RunPipeline(const PipelineOptions& options, const std::filesystem::path& smokegs,
                           const std::function<void(const std::string&)>& log,
                           const std::function<void(std::string_view)>& echo);

}  // namespace smokegs::pipeline
