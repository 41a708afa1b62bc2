// smokegs pipeline: the whole method on one scene, as resumable workspace stages, and
// smokegs batch: many scenes, a summary table/chart/report, or a Slurm script.
#include <cmath>
#include <cstdio>
#include <iostream>

#include "../command.h"
#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/options.h"
#include "smokegs/io/process.h"
#include "smokegs/pipeline/batch.h"
#include "smokegs/pipeline/pipeline.h"
#include "smokegs/pipeline/report.h"

namespace smokegs {
namespace {

std::string PassThroughHelp() {
  std::string sections;
  for (const std::string& s : pipeline::PassThroughSections())
    sections += (sections.empty() ? "--" : ", --") + s + ".*";
  return sections;
}

// One line per donor branch of the trainer's table.
std::string DonorHelp() {
  std::string help;
  for (const splat::TrainBranchTraits& t : splat::TrainBranches()) {
    if (t.smoke_aware) help += std::string(help.empty() ? "" : "\n") + t.name + ": " + t.summary;
  }
  return help;
}

void LogLine(const std::string& line) { std::fprintf(stderr, "== %s\n", line.c_str()); }

int RunPipelineCommand(int argc, char** argv) {
  pipeline::PipelineOptions o;
  std::string donors = JoinNames(o.donors, ","), baselines;
  bool quiet = false;
  OptionManager options(
      "pipeline",
      "The whole method on one scene: dehaze -> [sfm] -> source 3DGS -> [refine] -> depth priors -> donors ->\n"
      "donor pool -> harmonized final views (WS/final/) -> [baselines] -> evaluation -> WS/report/report.html.\n"
      "Without cameras (--image_path alone, or --video_path) the poses come from COLMAP SfM on the dehazed\n"
      "frames and every registered frame is restored: WS/final/<frame name> and WS/final/restored.mp4.\n"
      "Each stage has its folder in the workspace with a manifest; re-running skips finished stages and resumes\n"
      "an interrupted one. Stage options pass through: " +
          PassThroughHelp() + " (e.g. --Dehaze.gamma 0.5).");
  options.AddDefault("scene_path", &o.scene_path, "a RealX3D-layout scene (train/ smoky frames, test cameras)");
  options.AddDefault("image_path", &o.image_path,
                     "or a folder of smoky frames (alone: SfM poses; with --input_path: a COLMAP workspace)");
  options.AddDefault("input_path", &o.input_path, "... the images' COLMAP model folder (its views are restored)");
  options.AddDefault("video_path", &o.video_path,
                     "or a smoky video (--Video.every/fps/max_frames: which frames; --Video.max_side: their size)");
  options.AddDefault("reference_path", &o.reference_path,
                     "clean references to evaluate against (file names as the restored views)");
  options.AddRequired("workspace_path", &o.workspace_path, "workspace folder (created; resumable)");
  options.AddDefault("Pipeline.poses", &o.poses, pipeline::PoseSources(),
                     "given, or sfm (COLMAP on the dehazed frames, Sim3 to the given cameras)");
  options.AddDefault("Pipeline.refine", &o.refine, pipeline::RefineModes(),
                     "camera refinement: auto (with sfm poses), on, off");
  options.AddDefault("Pipeline.donors", &donors, "donor branches, comma separated (empty: none):\n" + DonorHelp());
  options.AddDefault("Pipeline.source", &o.source,
                     "source model: source (clean-only 3DGS on the pseudo-clean frames, the method) or medium "
                     "(one 3D smoke medium fitted on the smoky frames; its clean render is the source)");
  options.AddDefault("Pipeline.pseudo_clean", &o.pseudo_clean,
                     "the models' clean targets: medium (the smoky frames de-veiled with a 3D smoke medium fitted "
                     "to them for --Pipeline.deveil_iterations steps, the DCP frames its prior) or dcp (the dark "
                     "channel prior's frames, the method's; its donors: --Pipeline.donors "
                     "ensemble_spatial,depth_prior,dual_depth,depth_ensemble)");
  options.AddDefault("Pipeline.medium_donor", &o.medium_donor,
                     "with --Pipeline.pseudo_clean medium, the medium donor: deveil (the deveil stage's medium, "
                     "rendered; no second medium trained) or train (a new medium on the de-veiled frames, "
                     "--Pipeline.donor_iterations steps)");
  options.AddDefault("Pipeline.baselines", &baselines,
                     "vanilla (plain 3DGS on the smoky frames, + the clean oracle when val/ exists), oracle");
  options.AddDefault("Pipeline.iterations", &o.iterations, "source model and baselines (--Train.iterations overrides)");
  options.AddDefault("Pipeline.donor_iterations", &o.donor_iterations, "each donor");
  options.AddDefault("Pipeline.deveil_iterations", &o.deveil_iterations,
                     "the medium of --Pipeline.pseudo_clean medium (its clean render degrades with longer training, "
                     "its de-veiled frames too: README)");
  options.AddDefault("Pipeline.lpips_model", &o.lpips_model,
                     "LPIPS AlexNet ONNX (scripts/export_lpips_onnx.py); empty: no LPIPS");
  options.AddDefault("Pipeline.from_stage", &o.from_stage, "rerun from this stage (e.g. donors/depth_prior, final)");
  options.AddDefault("Pipeline.checkpoint_every", &o.checkpoint_every, "trainers' checkpoint period (steps)");
  options.AddDefault("Pipeline.holdout_every", &o.holdout_every,
                     "N >= 2: every N-th training frame left out of training; the donors' renders of it, re-smoked "
                     "with the nearest frame's learned smoke, are scored against it (WS/holdout, smoky_psnr)");
  options.AddDefault("Pipeline.output_fps", &o.output_fps,
                     "frame rate of WS/final/restored.mp4 (0: the video's kept-frame rate; 10 for frames)");
  options.AddDefault("Pipeline.quiet", &quiet, "do not echo the stage commands' output (it is in WS/<stage>/log.txt)");
  std::vector<std::string> args(argv + 1, argv + argc);
  args = pipeline::ExtractPassThrough(args, &o);
  if (!options.Parse(args)) {
    std::cout << options.Help();
    return 0;
  }
  o.donors = SplitList(donors);
  o.baselines = SplitList(baselines);
  const auto echo = [quiet](std::string_view text) {
    if (!quiet) std::fwrite(text.data(), 1, text.size(), stderr);
  };
  const pipeline::PipelineResult r = pipeline::RunPipeline(o, SelfExecutable(), LogLine, echo);
  double seconds = 0;
  for (const auto& s : r.stages) seconds += s.skipped ? 0 : s.seconds;
  std::fprintf(stderr, "pipeline: finished (%.1f s this run); restored views in %s\n", seconds, r.final_dir.c_str());
  if (!r.unregistered_frames.empty()) {
    std::fprintf(stderr, "pipeline: %zu frame(s) SfM did not register, not restored: %s\n",
                 r.unregistered_frames.size(), JoinNames(r.unregistered_frames, ", ").c_str());
  }
  if (!r.holdout_path.empty()) {
    const auto holdout = ReadJsonFile(r.holdout_path);
    const double psnr =
        holdout.value("smoky_psnr", nlohmann::json()).is_number() ? holdout["smoky_psnr"].get<double>() : NAN;
    std::fprintf(stderr, "pipeline: hold-out check (no reference): smoky_psnr %.2f dB over the donors, see %s\n", psnr,
                 r.holdout_path.c_str());
  }
  if (!r.summary_path.empty()) {
    std::cout << pipeline::FormatSummaryTable(nlohmann::json::parse(ReadFileToString(r.summary_path)));
  }
  std::fprintf(stderr, "report: %s\n", r.report_path.c_str());
  return 0;
}

int RunBatchCommand(int argc, char** argv) {
  pipeline::BatchOptions o;
  std::string emit_slurm;
  bool summarize_only = false;
  OptionManager options(
      "batch",
      "Run `smokegs pipeline` on every RealX3D scene under --scenes_root (up to --jobs at once), then\n"
      "write WORKSPACE_ROOT/summary/{summary.md,summary.csv,summary.json,psnr_per_scene.svg,png,report.html}.\n"
      "Pipeline options (--Pipeline.*, " +
          PassThroughHelp() + ") pass to every scene.");
  options.AddRequired("scenes_root", &o.scenes_root, "folder of scenes (or of groups of scenes)");
  options.AddRequired("workspace_root", &o.workspace_root, "one workspace per scene is created under it");
  options.AddDefault("jobs", &o.jobs, "scenes run at once");
  options.AddDefault("emit_slurm", &emit_slurm, "write a Slurm job-array script to this file instead of running");
  options.AddDefault("summarize_only", &summarize_only, "only (re)write the summary of finished scenes");
  options.AddDefault("Slurm.cpus_per_task", &o.slurm.cpus_per_task, "--emit_slurm: cores of each scene's task");
  options.AddDefault("Slurm.mem", &o.slurm.mem, "--emit_slurm: memory of each scene's task (sbatch --mem)");
  options.AddDefault("Slurm.time", &o.slurm.time, "--emit_slurm: time limit of each scene's task (sbatch --time)");
  options.AddDefault("Slurm.partition", &o.slurm.partition, "--emit_slurm: partition (empty: the cluster's default)");
  std::vector<std::string> args(argv + 1, argv + argc), own;
  for (size_t i = 0; i < args.size(); ++i) {
    const bool forwarded = args[i].rfind("--Pipeline.", 0) == 0 || pipeline::IsPassThroughOption(args[i]);
    if (forwarded && i + 1 < args.size()) {
      o.pipeline_args.push_back(args[i]);
      o.pipeline_args.push_back(args[++i]);
    } else {
      own.push_back(args[i]);
    }
  }
  if (!options.Parse(own)) {
    std::cout << options.Help();
    return 0;
  }
  o.Check();
  if (!emit_slurm.empty()) {
    const auto scenes = pipeline::FindScenes(o.scenes_root);
    WriteFileAtomic(emit_slurm, pipeline::SlurmScript(o, SelfExecutable(), scenes));
    std::fprintf(stderr, "wrote %s (%zu scenes); submit with: bash %s\n", emit_slurm.c_str(), scenes.size(),
                 emit_slurm.c_str());
    return 0;
  }
  if (summarize_only) {
    pipeline::SummarizeBatch(o);
  } else {
    const auto results = pipeline::RunBatch(o, SelfExecutable(), LogLine);
    int failed = 0;
    for (const auto& r : results) failed += !r.ok;
    if (failed)
      std::fprintf(stderr, "batch: %d of %zu scenes failed (see their pipeline.log)\n", failed, results.size());
  }
  const std::filesystem::path summary = std::filesystem::path(o.workspace_root) / "summary";
  std::cout << ReadFileToString(summary / "summary.md");
  std::fprintf(stderr, "report: %s\n", (summary / "report.html").c_str());
  return 0;
}

}  // namespace

SMOKEGS_REGISTER_COMMAND("pipeline", "the whole method on one scene (resumable stages, report)", RunPipelineCommand);
SMOKEGS_REGISTER_COMMAND("batch", "the pipeline on every scene under a folder, summary table; or a Slurm script",
                         RunBatchCommand);

}  // namespace smokegs
