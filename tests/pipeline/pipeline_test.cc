#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>
#include <set>

#include "smokegs/eval/plots.h"
#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/image.h"
#include "smokegs/pipeline/batch.h"
#include "smokegs/pipeline/pipeline.h"
#include "smokegs/pipeline/report.h"
#include "smokegs/pipeline/stage.h"
#include "smokegs/splat/medium_deveil.h"
#include "test_util.h"

namespace smokegs::pipeline {
namespace {
namespace fs = std::filesystem;
using test::TempDir;

void Write(const fs::path& p, const std::string& text) {
  fs::create_directories(p.parent_path());
  std::ofstream(p) << text;
}

TEST(Stage, RunLoggedAppendsAndEchoes) {
  TempDir dir;
  std::string echoed;
  const ProcessStatus ok = RunLogged({"/bin/sh", "-c", "echo out; echo err >&2"}, dir / "sub/log.txt",
                                     [&](std::string_view t) { echoed += t; });
  EXPECT_TRUE(ok.Succeeded());
  EXPECT_GT(ok.peak_rss_bytes, 0);
  EXPECT_EQ(RunLogged({"/bin/sh", "-c", "exit 3"}, dir / "sub/log.txt").exit_code, 3);
  EXPECT_EQ(ReadFileToString(dir / "sub/log.txt"), "out\nerr\n");
  EXPECT_EQ(echoed, "out\nerr\n");
}

TEST(Stage, HashFollowsContentAndNames) {
  TempDir dir;
  Write(dir / "a/x.txt", "1");
  const std::string h1 = HashPaths({dir / "a"});
  EXPECT_EQ(h1, HashPaths({dir / "a"}));
  Write(dir / "a/x.txt", "2");
  const std::string h2 = HashPaths({dir / "a"});
  EXPECT_NE(h1, h2);
  Write(dir / "a/y.txt", "");
  EXPECT_NE(h2, HashPaths({dir / "a"}));
  EXPECT_NE(HashPaths({dir / "missing"}), HashPaths({dir / "missing2"}));
}

TEST(Stage, DecideAction) {
  const nlohmann::json complete = {{"key", "k"}, {"status", "complete"}};
  const nlohmann::json running = {{"key", "k"}, {"status", "running"}};
  EXPECT_EQ(DecideStageAction(complete, "k", false), StageAction::kSkip);
  EXPECT_EQ(DecideStageAction(complete, "other", false), StageAction::kFresh);
  EXPECT_EQ(DecideStageAction(complete, "k", true), StageAction::kFresh);
  EXPECT_EQ(DecideStageAction(running, "k", false), StageAction::kResume);
  EXPECT_EQ(DecideStageAction(nullptr, "k", false), StageAction::kFresh);
}

// /bin/sh stands in for the smokegs binary: each "command" is `-c SCRIPT`.
TEST(Stage, RunnerSkipsResumesAndRestarts) {
  TempDir dir;
  const fs::path ws = dir / "ws", counter = dir / "count";
  auto count_script = [&](const std::string& stage) {
    return "echo " + stage + " >> " + counter.string() + "; echo done > " + (ws / stage / "out.txt").string();
  };
  Write(dir / "input.txt", "v1");
  std::vector<Stage> stages = {
      {"a", {{"-c", count_script("a")}}, {}, {}, {dir / "input.txt"}, "first"},
      {"b", {{"-c", count_script("b")}}, {}, {"a"}, {}, "second"},
  };
  std::vector<std::string> lines;
  StageRunner runner(ws, "/bin/sh", [&](const std::string& l) { lines.push_back(l); }, {});
  runner.Run(stages, "");
  EXPECT_EQ(ReadFileToString(counter), "a\nb\n");
  // Unchanged: both skipped.
  auto records = runner.Run(stages, "");
  EXPECT_TRUE(records[0].skipped && records[1].skipped);
  EXPECT_EQ(ReadFileToString(counter), "a\nb\n");
  // Forced from b: only b reruns.
  runner.Run(stages, "b");
  EXPECT_EQ(ReadFileToString(counter), "a\nb\nb\n");
  // Input content changes: a reruns, and b (depends on a) too.
  Write(dir / "input.txt", "v2");
  runner.Run(stages, "");
  EXPECT_EQ(ReadFileToString(counter), "a\nb\nb\na\nb\n");
  // An interrupted stage (manifest still "running") is resumed in place: its folder is kept.
  auto manifest = StageRunner::ReadManifest(ws / "b");
  manifest["status"] = "running";
  WriteFileAtomic(ws / "b" / "manifest.json", manifest.dump());
  Write(ws / "b" / "partial.txt", "kept");
  records = runner.Run(stages, "");
  EXPECT_TRUE(records[0].skipped);
  EXPECT_FALSE(records[1].skipped);
  EXPECT_TRUE(fs::exists(ws / "b" / "partial.txt"));
  // Changed options clear the folder.
  stages[1].commands[0].push_back("extra");
  runner.Run(stages, "");
  EXPECT_FALSE(fs::exists(ws / "b" / "partial.txt"));
  EXPECT_THROW(runner.Run(stages, "nope"), Error);
}

TEST(Stage, UserFolderWithAStageNameIsNeverCleared) {
  TempDir dir;
  const fs::path ws = dir / "ws";
  Write(ws / "b" / "my_notes.txt", "the user's own file");
  EnsureDirectory(ws / "a");  // empty: as left by a kill before its manifest was written
  StageRunner runner(ws, "/bin/sh", {}, {});
  const std::vector<Stage> stages = {
      {"a", {{"-c", "echo a > " + (ws / "a" / "out.txt").string()}}, {}, {}, {}, ""},
      {"b", {{"-c", "true"}}, {}, {"a"}, {}, ""},
  };
  EXPECT_ERROR_CONTAINS(runner.Run(stages, ""), (ws / "b").string(), "not a SmokeGS stage folder");
  EXPECT_EQ(ReadFileToString(ws / "b" / "my_notes.txt"), "the user's own file");
  EXPECT_FALSE(fs::exists(ws / "a" / "out.txt"));  // refused before any stage ran
  fs::remove_all(ws / "b");
  runner.Run(stages, "");
  EXPECT_EQ(ReadFileToString(ws / "a" / "out.txt"), "a\n");
}

TEST(Stage, FailureNamesStageAndLog) {
  TempDir dir;
  StageRunner runner(dir / "ws", "/bin/sh", {}, {});
  EXPECT_ERROR_CONTAINS(runner.Run({{"broken", {{"-c", "echo boom >&2; exit 4"}}, {}, {}, {}, ""}}, ""), "broken",
                        "exit code 4", "log.txt");
  EXPECT_EQ(ReadFileToString(dir / "ws" / "broken" / "log.txt"), "boom\n");
  EXPECT_EQ(StageRunner::ReadManifest(dir / "ws" / "broken")["status"], "running");
}

TEST(Pipeline, PassThroughIsRoutedBySection) {
  PipelineOptions o;
  const auto rest = ExtractPassThrough(
      {"--workspace_path", "w", "--Train.seed", "3", "--Dehaze.gamma", "1", "--Pipeline.poses", "sfm"}, &o);
  EXPECT_EQ(rest, (std::vector<std::string>{"--workspace_path", "w", "--Pipeline.poses", "sfm"}));
  EXPECT_EQ(o.pass_through["Train"], (std::vector<std::string>{"--Train.seed", "3"}));
  EXPECT_EQ(o.pass_through["Dehaze"], (std::vector<std::string>{"--Dehaze.gamma", "1"}));
  EXPECT_THROW(ExtractPassThrough({"--Train.seed"}, &o), Error);
}

TEST(Pipeline, OptionsAreChecked) {
  TempDir dir;
  PipelineOptions o;
  o.workspace_path = (dir / "ws").string();
  EXPECT_THROW(o.Check(), Error);  // no input
  o.scene_path = (dir / "nothing").string();
  EXPECT_THROW(o.Check(), Error);  // not a scene
}

const Stage& StageNamed(const std::vector<Stage>& stages, const std::string& name) {
  for (const Stage& s : stages) {
    if (s.name == name) return s;
  }
  throw Error("no stage " + name);
}

size_t StageIndex(const std::vector<Stage>& stages, const std::string& name) {
  return size_t(&StageNamed(stages, name) - stages.data());
}

// The value after `key` in a stage's first command ("" if absent).
std::string ArgOf(const Stage& stage, const std::string& key) {
  const std::vector<std::string>& c = stage.commands.at(0);
  const auto it = std::find(c.begin(), c.end(), key);
  return it == c.end() || it + 1 == c.end() ? "" : *(it + 1);
}

// Three small frames in DIR/frames and no cameras, the workspace DIR/ws.
PipelineOptions FramesOnlyOptions(const TempDir& dir) {
  const RgbImage frame(8, 6, 0.5f);
  fs::create_directories(dir / "frames");
  for (int k = 0; k < 3; ++k) WritePng(dir / "frames" / ("f" + std::to_string(k) + ".png"), frame);
  PipelineOptions o;
  o.image_path = (dir / "frames").string();
  o.workspace_path = (dir / "ws").string();
  return o;
}

// Frames without cameras: SfM runs on a first DCP pass (an airlight per frame), and the
// models' pseudo-clean frames are made after it with the SfM model (haze lines), unless
// the user's --Dehaze options already settle the airlight.
TEST(Pipeline, FramesAreDehazedAgainWithTheSfmModel) {
  TempDir dir;
  PipelineOptions o = FramesOnlyOptions(dir);
  o.pseudo_clean = "dcp";  // the models train on the DCP frames themselves
  const std::string ws = o.workspace_path;

  std::vector<Stage> stages = BuildPipelineStages(o);
  EXPECT_LT(StageIndex(stages, "sfm_input"), StageIndex(stages, "sfm"));
  EXPECT_LT(StageIndex(stages, "sfm"), StageIndex(stages, "dehaze"));
  EXPECT_EQ(ArgOf(StageNamed(stages, "sfm_input"), "--Dehaze.airlight_scope"), "frame");
  EXPECT_EQ(ArgOf(StageNamed(stages, "sfm"), "--image_path"), ws + "/sfm_input/frames");
  const Stage& dehaze = StageNamed(stages, "dehaze");
  EXPECT_EQ(ArgOf(dehaze, "--Dehaze.sparse_path"), ws + "/sfm/colmap/sparse/0");
  EXPECT_EQ(ArgOf(dehaze, "--output_path"), ws + "/dehaze/frames");
  EXPECT_EQ(dehaze.depends_on, std::vector<std::string>{"sfm"});
  const Stage& source = StageNamed(stages, "source");
  EXPECT_EQ(ArgOf(source, "--image_path"), ws + "/dehaze/frames");
  EXPECT_NE(std::find(source.depends_on.begin(), source.depends_on.end(), "dehaze"), source.depends_on.end());

  // haze_lines asked for: the same plan, the first pass still per frame.
  o.pass_through["Dehaze"] = {"--Dehaze.airlight_scope", "haze_lines", "--Dehaze.gamma", "0.5"};
  stages = BuildPipelineStages(o);
  EXPECT_EQ(ArgOf(StageNamed(stages, "sfm_input"), "--Dehaze.airlight_scope"), "frame");
  EXPECT_EQ(ArgOf(StageNamed(stages, "sfm_input"), "--Dehaze.gamma"), "0.5");
  EXPECT_EQ(ArgOf(StageNamed(stages, "dehaze"), "--Dehaze.airlight_scope"), "haze_lines");

  // An airlight per frame, a given airlight or a given model: one pass, before SfM.
  for (const std::vector<std::string>& dehaze_args :
       {std::vector<std::string>{"--Dehaze.airlight_scope", "frame"},
        std::vector<std::string>{"--Dehaze.airlight", "0.9,0.9,0.9"},
        std::vector<std::string>{"--Dehaze.sparse_path", (dir / "model").string()}}) {
    o.pass_through["Dehaze"] = dehaze_args;
    stages = BuildPipelineStages(o);
    EXPECT_THROW(StageNamed(stages, "sfm_input"), Error) << dehaze_args[0];
    EXPECT_LT(StageIndex(stages, "dehaze"), StageIndex(stages, "sfm")) << dehaze_args[0];
    EXPECT_EQ(ArgOf(StageNamed(stages, "sfm"), "--image_path"), ws + "/dehaze/frames");
  }
}

// --Pipeline.pseudo_clean medium: a medium is fitted to the smoky frames (the DCP frames its
// prior) and the frames de-veiled with it; the source, refine and every donor then take the
// de-veiled frames where they took the DCP's.
TEST(Pipeline, PseudoCleanMediumDeveilsTheFramesBeforeTheSource) {
  TempDir dir;
  PipelineOptions o = FramesOnlyOptions(dir);
  o.pseudo_clean = "medium";
  o.deveil_iterations = 700;
  o.Check();
  const std::string ws = o.workspace_path;
  const std::vector<Stage> stages = BuildPipelineStages(o);
  const Stage& deveil = StageNamed(stages, "deveil");
  EXPECT_LT(StageIndex(stages, "dehaze"), StageIndex(stages, "deveil"));
  EXPECT_LT(StageIndex(stages, "deveil"), StageIndex(stages, "source"));
  ASSERT_EQ(deveil.commands.size(), 2u);
  EXPECT_EQ(ArgOf(deveil, "--Train.branch"), "medium");
  EXPECT_EQ(ArgOf(deveil, "--Train.pseudo_clean_path"), ws + "/dehaze/frames");
  EXPECT_EQ(ArgOf(deveil, "--image_path"), (dir / "frames").string());  // the smoky frames
  EXPECT_EQ(ArgOf(deveil, "--Train.iterations"), std::to_string(o.deveil_iterations));
  const std::vector<std::string>& run = deveil.commands[1];
  ASSERT_EQ(run.at(0), "deveil");
  EXPECT_EQ(*(std::find(run.begin(), run.end(), "--output_path") + 1), ws + "/deveil/frames");
  EXPECT_NE(std::find(deveil.depends_on.begin(), deveil.depends_on.end(), "dehaze"), deveil.depends_on.end());
  // The DCP frames give the detail above --Deveil.detail_sigma px; at 0 the deveil command gets no detail frames.
  auto detail_path = [&](const std::vector<std::string>& value) {
    o.pass_through["Deveil"] = value;
    const std::vector<std::string> cmd = StageNamed(BuildPipelineStages(o), "deveil").commands[1];
    const auto it = std::find(cmd.begin(), cmd.end(), "--Deveil.detail_path");
    return it == cmd.end() ? std::string("(none)") : *(it + 1);
  };
  EXPECT_EQ(detail_path({}), splat::DeveilOptions{}.detail_sigma > 0 ? ws + "/dehaze/frames" : "(none)");
  EXPECT_EQ(detail_path({"--Deveil.detail_sigma", "0"}), "(none)");
  EXPECT_EQ(detail_path({"--Deveil.detail_sigma", "3"}), ws + "/dehaze/frames");
  EXPECT_EQ(detail_path({"--Deveil.detail_sigma", "3", "--Deveil.detail_path", "/x"}), "/x");
  o.pass_through.erase("Deveil");

  const Stage& source = StageNamed(stages, "source");
  EXPECT_EQ(ArgOf(source, "--image_path"), ws + "/deveil/frames");
  EXPECT_NE(std::find(source.depends_on.begin(), source.depends_on.end(), "deveil"), source.depends_on.end());
  EXPECT_EQ(ArgOf(StageNamed(stages, "refine"), "--image_path"), ws + "/deveil/frames");
  EXPECT_EQ(ArgOf(StageNamed(stages, "sfm"), "--image_path"), ws + "/sfm_input/frames");  // SfM keeps the DCP's
  // The medium donor is the deveil stage's medium, rendered; no second medium is trained.
  const Stage& medium = StageNamed(stages, "donors/medium");
  ASSERT_EQ(medium.commands.size(), 1u);
  EXPECT_EQ(medium.commands[0].at(0), "render");
  EXPECT_EQ(ArgOf(medium, "--model_path"), ws + "/deveil/model");
  EXPECT_EQ(medium.depends_on, std::vector<std::string>{"deveil"});
  EXPECT_EQ(ArgOf(StageNamed(stages, "final"), "--reference_paths"), ws + "/donors/medium/render/rgb");
  // Held-out frames are scored with the model that rendered the donor.
  o.holdout_every = 4;
  EXPECT_EQ(ArgOf(StageNamed(BuildPipelineStages(o), "holdout"), "--model_path"), ws + "/deveil/model");
  o.holdout_every = 0;
  // Trained again, and every other donor, a donor learns from the de-veiled frames.
  o.medium_donor = "train";
  o.donors = {"medium", "ensemble_spatial", "depth_ensemble"};
  const std::vector<Stage> trained = BuildPipelineStages(o);
  for (const std::string& donor : o.donors) {
    const std::string prior = ArgOf(StageNamed(trained, "donors/" + donor), "--Train.pseudo_clean_path");
    EXPECT_EQ(prior.substr(0, (ws + "/deveil/frames").size()), ws + "/deveil/frames") << donor;
  }
  EXPECT_EQ(ArgOf(StageNamed(trained, "donors/medium"), "--output_path"), ws + "/donors/medium/model");
  o.medium_donor = "both";
  EXPECT_THROW(o.Check(), Error);
  o.medium_donor = "deveil";

  // A model trained against another background is rendered against it when de-veiling.
  o.pass_through["Train"] = {"--Train.background", "black"};
  const std::vector<std::string> on_black = StageNamed(BuildPipelineStages(o), "deveil").commands[1];
  ASSERT_NE(std::find(on_black.begin(), on_black.end(), "--Deveil.background"), on_black.end());
  EXPECT_EQ(*(std::find(on_black.begin(), on_black.end(), "--Deveil.background") + 1), "black");
  o.pass_through.erase("Train");

  // The method's plan has no deveil stage; an unknown value is refused.
  o.pseudo_clean = "dcp";
  EXPECT_THROW(StageNamed(BuildPipelineStages(o), "deveil"), Error);
  EXPECT_EQ(ArgOf(StageNamed(BuildPipelineStages(o), "source"), "--image_path"), ws + "/dehaze/frames");
  EXPECT_EQ(ArgOf(StageNamed(BuildPipelineStages(o), "donors/medium"), "--Train.branch"), "medium");  // trained
  o.pseudo_clean = "haze_lines";
  EXPECT_THROW(o.Check(), Error);
}

TEST(Report, Base64) {
  EXPECT_EQ(Base64(""), "");
  EXPECT_EQ(Base64("f"), "Zg==");
  EXPECT_EQ(Base64("fo"), "Zm8=");
  EXPECT_EQ(Base64("foobar"), "Zm9vYmFy");
}

TEST(Report, BatchSummaryMeans) {
  TempDir dir;
  auto summary = [](double ours, double vanilla) {
    return nlohmann::json{{"methods",
                           {{{"name", "final"}, {"PSNR", ours}, {"SSIM", 0.5}},
                            {{"name", "vanilla"}, {"PSNR", vanilla}, {"SSIM", 0.25}}}}}
        .dump();
  };
  Write(dir / "ws/a/eval/summary.json", summary(20, 15));
  Write(dir / "ws/b/eval/summary.json", summary(30, 20));
  const auto table = WriteBatchSummary({{"a", dir / "ws/a"}, {"b", dir / "ws/b"}, {"c", dir / "ws/c"}}, dir / "out");
  EXPECT_DOUBLE_EQ(table["mean"]["final"]["PSNR"].get<double>(), 25.0);
  EXPECT_DOUBLE_EQ(table["mean"]["vanilla"]["PSNR"].get<double>(), 17.5);
  EXPECT_EQ(table["missing"], nlohmann::json::array({"c"}));
  for (const char* f : {"summary.md", "summary.csv", "psnr_per_scene.svg", "psnr_per_scene.png", "report.html"}) {
    EXPECT_TRUE(fs::exists(dir / "out" / f)) << f;
  }
  EXPECT_NE(ReadFileToString(dir / "out/summary.md").find("| **mean** | 25.00 | 0.5000 | 17.50 | 0.2500 |"),
            std::string::npos)
      << ReadFileToString(dir / "out/summary.md");
}

TEST(Batch, SlurmScriptRunsOneScenePerTask) {
  TempDir dir;
  BatchOptions o;
  o.scenes_root = (dir / "scenes").string();
  o.workspace_root = (dir / "ws").string();
  o.pipeline_args = {"--Pipeline.iterations", "100"};
  const std::string script = SlurmScript(o, "/opt/smokegs", {dir / "scenes/a", dir / "scenes/b"});
  EXPECT_NE(script.find("--array=0-$(( ${#SCENES[@]} - 1 ))"), std::string::npos);
  EXPECT_NE(script.find("  'a'\n  'b'\n"), std::string::npos) << script;
  EXPECT_NE(script.find("--dependency=afterany"), std::string::npos);
  EXPECT_NE(script.find("'--Pipeline.iterations' '100'"), std::string::npos);
  EXPECT_NE(script.find("--summarize_only 1"), std::string::npos);
  EXPECT_NE(script.find("--cpus-per-task=8 --mem=24G --time=12:00:00 --output="), std::string::npos) << script;
  // The script is valid bash.
  WriteFileAtomic(dir / "run.sh", script);
  EXPECT_EQ(test::RunCommand("bash -n " + (dir / "run.sh").string()), 0);
  // Resources per task (--Slurm.*); the real submission is the slurm_end_to_end test.
  o.slurm = {2, "4G", "01:30:00", "short"};
  EXPECT_NO_THROW(o.Check());
  const std::string small = SlurmScript(o, "/opt/smokegs", {dir / "scenes/a"});
  EXPECT_NE(small.find("--cpus-per-task=2 --mem=4G --time=01:30:00 --partition=short --output="), std::string::npos)
      << small;
  EXPECT_NE(small.find("--time=00:30:00 --partition=short --output="), std::string::npos) << small;
  o.slurm.mem = "4G; rm -rf /";
  EXPECT_ERROR_CONTAINS(o.Check(), "character sbatch does not take");
  o.slurm = {};
  o.slurm.cpus_per_task = 0;
  EXPECT_ERROR_CONTAINS(o.Check(), "--Slurm.cpus_per_task");
}

// End to end on the tiny synthetic scene with few iterations: the restored views carry the
// test names, every method is evaluated, a second run skips everything, and the report is
// self-contained.
TEST(PipelineCli, TinySceneEndToEndAndRerunSkips) {
  TempDir dir;
  const std::string bin = test::SmokegsBinary();
  ASSERT_EQ(test::RunCommand(bin + " synthesize_scene --output_path " + (dir / "scene").string() +
                             " --preset tiny --seed 1 > /dev/null 2>&1"),
            0);
  const std::string cmd = bin + " pipeline --scene_path " + (dir / "scene/SmokeRoom").string() + " --workspace_path " +
                          (dir / "ws").string() +
                          " --Pipeline.iterations 150 --Pipeline.donor_iterations 60 --Pipeline.pseudo_clean dcp "
                          "--Pipeline.donors ensemble_spatial,depth_ensemble --Pipeline.baselines vanilla "
                          "--Pipeline.quiet 1 "
                          "--Train.eval_every 0";
  std::string out;
  ASSERT_EQ(test::RunCommand(cmd, &out), 0) << out;
  for (const auto& entry : fs::directory_iterator(dir / "scene/SmokeRoom/test")) {
    EXPECT_TRUE(fs::exists(dir / "ws/final" / entry.path().filename())) << entry.path().filename();
  }
  const auto summary = nlohmann::json::parse(ReadFileToString(dir / "ws/eval/summary.json"));
  std::set<std::string> names;
  for (const auto& m : summary["methods"]) names.insert(m["name"].get<std::string>());
  for (const char* n :
       {"final", "source", "donor_ensemble_spatial", "donor_depth_ensemble", "donor_pool", "vanilla", "oracle"}) {
    EXPECT_TRUE(names.count(n)) << n;
  }
  EXPECT_TRUE(summary.contains("psnr_gain_over_vanilla"));
  // The schedule scales with the run: even 60-step donors densify (the fixed INRIA
  // schedule started at step 500), then settle.
  for (const char* donor : {"ensemble_spatial", "depth_ensemble"}) {
    const auto model = nlohmann::json::parse(ReadFileToString(dir / "ws/donors" / donor / "model/options.json"));
    EXPECT_GT(model["num_gaussians"].get<int64_t>(), model["initial_gaussians"].get<int64_t>()) << donor;
    EXPECT_EQ(model["schedule"]["densify_until"].get<int>(), 30) << donor;
    EXPECT_TRUE(model.contains("settling")) << donor;
  }
  // The colour diagnostic reads the references: evaluated, and labelled as such wherever
  // it is shown (never a bare method row).
  ASSERT_TRUE(names.count("color_oracle"));
  for (const auto& m : summary["methods"]) {
    EXPECT_EQ(m.contains("diagnostic"), m["name"] == "color_oracle") << m.dump();
  }
  for (const auto& entry : fs::directory_iterator(dir / "scene/SmokeRoom/test")) {
    EXPECT_TRUE(fs::exists(dir / "ws/diagnostics/color_oracle" / entry.path().filename())) << entry.path().filename();
  }
  const std::string md = ReadFileToString(dir / "ws/eval/summary.md");
  EXPECT_NE(md.find("| color_oracle (diagnostic) |"), std::string::npos) << md;
  EXPECT_NE(md.find("reads the clean references"), std::string::npos) << md;
  // The benchmark scorer's SSIM convention is the default, and the table says so.
  EXPECT_EQ(summary["ssim_convention"], "torchmetrics");
  EXPECT_NE(md.find("SSIM: torchmetrics convention"), std::string::npos) << md;
  const std::string html = ReadFileToString(dir / "ws/report/report.html");
  EXPECT_NE(html.find("color_oracle (diagnostic)"), std::string::npos);
  EXPECT_NE(html.find("it is not a result"), std::string::npos);
  EXPECT_NE(html.find("<svg"), std::string::npos);
  // The stage table's "what" column says what each stage did.
  EXPECT_NE(html.find("<td>dark channel prior on the smoky frames</td>"), std::string::npos);
  EXPECT_NE(html.find("data:image/jpeg;base64,"), std::string::npos);
  EXPECT_EQ(html.find("src=\"/"), std::string::npos);  // nothing linked from disk
  const std::string final_before = ReadFileToString(dir / "ws/eval/summary.json");
  ASSERT_EQ(test::RunCommand(cmd, &out), 0) << out;
  EXPECT_EQ(out.find(": running"), std::string::npos) << out;
  EXPECT_NE(out.find("up to date, skipped"), std::string::npos) << out;
  EXPECT_EQ(ReadFileToString(dir / "ws/eval/summary.json"), final_before);
  // A changed harmonize option reruns only the final stage and what follows it.
  ASSERT_EQ(test::RunCommand(cmd + " --Harmonize.blur_sigma 0", &out), 0) << out;
  EXPECT_NE(out.find("final: running"), std::string::npos) << out;
  EXPECT_EQ(out.find("source: running"), std::string::npos) << out;
  // A second pipeline on the same workspace is refused while the first holds it.
  const WorkspaceLock held(dir / "ws");
  EXPECT_NE(test::RunCommand(cmd, &out), 0);
  EXPECT_NE(out.find("pid"), std::string::npos) << out;
}

// The 3D medium (issue 17) as the source and as a donor, with the hold-out check: the
// medium's renders of the held-out training cameras are its re-smoked prediction.
TEST(PipelineCli, MediumAsSourceAndDonorWithHoldout) {
  TempDir dir;
  const std::string bin = test::SmokegsBinary();
  ASSERT_EQ(test::RunCommand(bin + " synthesize_scene --output_path " + (dir / "scene").string() +
                             " --preset tiny --seed 2 > /dev/null 2>&1"),
            0);
  const std::string cmd = bin + " pipeline --scene_path " + (dir / "scene/SmokeRoom").string() + " --workspace_path " +
                          (dir / "ws").string() +
                          " --Pipeline.source medium --Pipeline.pseudo_clean medium --Pipeline.deveil_iterations 60 "
                          "--Pipeline.iterations 120 "
                          "--Pipeline.donor_iterations 60 "
                          "--Pipeline.donors ensemble_spatial,medium --Pipeline.holdout_every 3 --Pipeline.quiet 1 "
                          "--Train.eval_every 0 --Medium.grid_size 12";
  std::string out;
  ASSERT_EQ(test::RunCommand(cmd, &out), 0) << out;
  // The medium donor is the deveil stage's model (--Pipeline.medium_donor deveil): not trained again.
  EXPECT_FALSE(fs::exists(dir / "ws/donors/medium/model"));
  for (const char* model : {"source/model", "deveil/model"}) {
    const auto options = nlohmann::json::parse(ReadFileToString(dir / "ws" / model / "options.json"));
    EXPECT_EQ(options["branch"], "medium") << model;
    EXPECT_EQ(options["medium"]["grid_size"], 12) << model;  // --Medium.* reached the trainer
    EXPECT_TRUE(fs::exists(dir / "ws" / model / "medium.bin")) << model;
  }
  EXPECT_FALSE(fs::exists(dir / "ws/donors/ensemble_spatial/model/medium.bin"));
  // The de-veiled frames: one per training frame, named as the frames, each the frame with
  // the deveil model's veil removed (recomputed here from `render` of its training views).
  const auto deveil = nlohmann::json::parse(ReadFileToString(dir / "ws/deveil/frames/deveil.json"));
  const fs::path frames = dir / "scene/SmokeRoom/train";
  ASSERT_EQ(deveil["frames"].size(), ListImageFiles(frames).size());
  ASSERT_EQ(test::RunCommand(bin + " render --model_path " + (dir / "ws/deveil/model").string() + " --input_path " +
                             (dir / "scene/SmokeRoom").string() + " --Render.split train --output_path " +
                             (dir / "train_render").string() + " > /dev/null 2>&1"),
            0);
  for (const auto& f : deveil["frames"]) {
    const std::string name = f["name"], stem = fs::path(name).stem().string();
    EXPECT_GT(f["mean_transmission"].get<double>(), 0.0);
    EXPECT_LE(f["mean_transmission"].get<double>(), 1.0);
    splat::MediumRender r{ReadImage(dir / "train_render/rgb" / (stem + ".png")),
                          ReadImage(dir / "train_render/smoky" / (stem + ".png")),
                          {},
                          ReadFloatTiff(dir / "train_render/transmission" / (stem + ".tiff"))};
    const RgbImage expected = splat::DeveilFrame(ReadImage(frames / name), r, 1.f, splat::DeveilOptions{});

    const RgbImage written = ReadImage(dir / "ws/deveil/frames" / name);
    ASSERT_EQ(written.data.size(), expected.data.size()) << name;
    const RgbImage smoky = ReadImage(frames / name);
    double diff = 0, veil = 0;
    for (size_t i = 0; i < written.data.size(); ++i) {
      diff += std::abs(written.data[i] - expected.data[i]);
      veil += std::abs(written.data[i] - smoky.data[i]);
    }
    EXPECT_LT(diff / double(written.data.size()), 0.02) << name;  // 8-bit renders and frames
    EXPECT_GT(veil, 3 * diff) << name;                            // the veil was taken off
  }
  // A model without a medium, or an output inside the scene, is refused by name.
  const std::string deveil_cmd = bin + " deveil --scene_path " + (dir / "scene/SmokeRoom").string() + " --model_path ";
  EXPECT_NE(test::RunCommand(deveil_cmd + (dir / "ws/donors/ensemble_spatial/model").string() + " --output_path " +
                                 (dir / "dv").string(),
                             &out),
            0);
  EXPECT_NE(out.find("medium.bin"), std::string::npos) << out;
  EXPECT_NE(test::RunCommand(deveil_cmd + (dir / "ws/deveil/model").string() + " --output_path " +
                                 (dir / "scene/SmokeRoom/dv").string(),
                             &out),
            0);
  EXPECT_FALSE(fs::exists(dir / "scene/SmokeRoom/dv"));
  // The DCP frames' detail above 2 px; a detail folder without the frame is refused by the file's name.
  const std::string detail = deveil_cmd + (dir / "ws/deveil/model").string() + " --Deveil.detail_sigma 2";
  ASSERT_EQ(test::RunCommand(detail + " --Deveil.detail_min_side 0 --output_path " + (dir / "dvd").string() +
                                 " --Deveil.detail_path " + (dir / "ws/dehaze/frames").string(),
                             &out),
            0)
      << out;
  const auto detail_json = nlohmann::json::parse(ReadFileToString(dir / "dvd/deveil.json"));
  EXPECT_EQ(detail_json["Deveil.detail_sigma"].get<double>(), 2.0);
  EXPECT_TRUE(detail_json["frames"][0]["detail"].get<bool>());
  // Frames smaller than --Deveil.detail_min_side keep their own detail: the plain de-veiled frames.
  ASSERT_EQ(
      test::RunCommand(
          deveil_cmd + (dir / "ws/deveil/model").string() + " --output_path " + (dir / "dv_plain").string(), &out),
      0)
      << out;
  ASSERT_EQ(test::RunCommand(detail + " --output_path " + (dir / "dvs").string() + " --Deveil.detail_path " +
                                 (dir / "ws/dehaze/frames").string() + " --Deveil.detail_min_side 100000",
                             &out),
            0)
      << out;
  EXPECT_FALSE(nlohmann::json::parse(ReadFileToString(dir / "dvs/deveil.json"))["frames"][0]["detail"].get<bool>());
  for (const auto& entry : fs::directory_iterator(dir / "dvs")) {
    if (entry.path().extension() == ".json") continue;
    EXPECT_EQ(ReadFileToString(entry.path()), ReadFileToString(dir / "dv_plain" / entry.path().filename()))
        << entry.path();
  }
  size_t detailed = 0;
  for (const auto& entry : fs::directory_iterator(dir / "ws/deveil/frames")) {
    if (entry.path().extension() == ".json") continue;
    EXPECT_TRUE(fs::exists(dir / "dvd" / entry.path().filename())) << entry.path();
    ++detailed;
  }
  EXPECT_GT(detailed, 0u);
  fs::create_directories(dir / "no_detail");
  EXPECT_NE(test::RunCommand(detail + " --Deveil.detail_min_side 0 --output_path " + (dir / "dvd2").string() +
                                 " --Deveil.detail_path " + (dir / "no_detail").string(),
                             &out),
            0);
  EXPECT_NE(out.find("no_detail"), std::string::npos) << out;
  const auto source_manifest = nlohmann::json::parse(ReadFileToString(dir / "ws/source/manifest.json"));
  EXPECT_NE(source_manifest["commands"][0].dump().find("deveil/frames"), std::string::npos);
  // render writes the re-smoked views and their transmission for a model with a medium.
  size_t smoky = 0;
  for (const auto& entry : fs::directory_iterator(dir / "ws/donors/medium/render/rgb")) {
    const std::string stem = entry.path().stem().string();
    EXPECT_TRUE(fs::exists(dir / "ws/donors/medium/render/smoky" / (stem + ".png"))) << stem;
    EXPECT_TRUE(fs::exists(dir / "ws/donors/medium/render/transmission" / (stem + ".tiff"))) << stem;
    ++smoky;
  }
  EXPECT_GT(smoky, 0u);
  const auto holdout = nlohmann::json::parse(ReadFileToString(dir / "ws/holdout/results.json"));
  ASSERT_EQ(holdout["donors"].size(), 2u);
  for (const auto& d : holdout["donors"]) {
    EXPECT_GT(d["smoky_psnr"].get<double>(), 10.0) << d.dump();
    if (d["name"] == "medium") {
      EXPECT_EQ(d["views"][0]["nearest_train_view"], "(3D medium)");
    }
  }
  const auto summary = nlohmann::json::parse(ReadFileToString(dir / "ws/eval/summary.json"));
  std::set<std::string> names;
  for (const auto& m : summary["methods"]) names.insert(m["name"].get<std::string>());
  EXPECT_TRUE(names.count("donor_medium"));
  EXPECT_TRUE(names.count("final"));
  ASSERT_EQ(test::RunCommand(bin + " medium_info --model_path " + (dir / "ws/source/model").string(), &out), 0) << out;
  EXPECT_NE(out.find("Airlight:"), std::string::npos) << out;
  EXPECT_NE(out.find("Mean optical depth:"), std::string::npos) << out;
  // Against the synthetic scene's true extinction (the generator's metres are the model's units).
  ASSERT_EQ(test::RunCommand(bin + " medium_info --model_path " + (dir / "ws/source/model").string() +
                                 " --MediumInfo.extinction_path " + (dir / "scene/SmokeRoom").string(),
                             &out),
            0)
      << out;
  EXPECT_NE(out.find("Density vs reference:"), std::string::npos) << out;
  EXPECT_EQ(out.find("nan"), std::string::npos) << out;
  EXPECT_NE(
      test::RunCommand(bin + " medium_info --model_path " + (dir / "ws/donors/ensemble_spatial/model").string(), &out),
      0);
  EXPECT_NE(out.find("medium.bin"), std::string::npos) << out;
  EXPECT_NE(test::RunCommand(cmd + " --Pipeline.source vggt", &out), 0);
  EXPECT_NE(out.find("--Pipeline.source"), std::string::npos) << out;
}

TEST(PipelineCli, BadInputsAreClearErrors) {
  TempDir dir;
  const std::string bin = test::SmokegsBinary();
  std::string out;
  EXPECT_NE(test::RunCommand(bin + " pipeline --workspace_path " + (dir / "ws").string() + " --scene_path " +
                                 (dir / "none").string(),
                             &out),
            0);
  EXPECT_NE(out.find("not a RealX3D-layout scene"), std::string::npos) << out;
  EXPECT_NE(test::RunCommand(bin + " pipeline --workspace_path w --image_path x", &out), 0);
  EXPECT_NE(out.find("--input_path"), std::string::npos) << out;
  EXPECT_NE(test::RunCommand(
                bin + " batch --scenes_root " + dir.path().string() + " --workspace_root " + (dir / "../ws_b").string(),
                &out),
            0);
  EXPECT_NE(out.find("no RealX3D scenes"), std::string::npos) << out;
}

}  // namespace
}  // namespace smokegs::pipeline
