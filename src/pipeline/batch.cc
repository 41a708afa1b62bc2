#include "smokegs/pipeline/batch.h"

#include <sys/wait.h>

#include <algorithm>
#include <cctype>
#include <future>
#include <mutex>
#include <sstream>
#include <thread>

#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/scene.h"
#include "smokegs/pipeline/report.h"
#include "smokegs/pipeline/stage.h"

namespace smokegs::pipeline {
namespace fs = std::filesystem;

namespace {

std::string ShellQuote(const std::string& s) {
  std::string out = "'";
  for (char c : s) out += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return out + "'";
}

std::vector<std::pair<std::string, fs::path>> SceneWorkspaces(const BatchOptions& o) {
  std::vector<std::pair<std::string, fs::path>> out;
  for (const fs::path& scene : FindScenes(o.scenes_root)) {
    out.push_back(
        {fs::relative(scene, o.scenes_root).string(), SceneWorkspace(o.scenes_root, o.workspace_root, scene)});
  }
  return out;
}

}  // namespace

std::vector<fs::path> FindScenes(const fs::path& root) {
  if (!fs::is_directory(root)) throw FileError(root, "--scenes_root is not a folder");
  std::vector<fs::path> scenes;
  if (IsRealX3DScene(root)) scenes.push_back(root);
  for (const auto& entry : fs::directory_iterator(root)) {
    if (!entry.is_directory()) continue;
    if (IsRealX3DScene(entry.path())) {
      scenes.push_back(entry.path());
      continue;
    }
    for (const auto& inner : fs::directory_iterator(entry.path())) {
      if (inner.is_directory() && IsRealX3DScene(inner.path())) scenes.push_back(inner.path());
    }
  }
  std::sort(scenes.begin(), scenes.end());
  if (scenes.empty())
    throw FileError(root, "no RealX3D scenes (train/ + transforms_*.json or sparse/0) found here or one level down");
  return scenes;
}

fs::path SceneWorkspace(const fs::path& scenes_root, const fs::path& workspace_root, const fs::path& scene) {
  const fs::path rel = fs::relative(scene, scenes_root);
  return rel == "." ? workspace_root / scene.filename() : workspace_root / rel;
}

void BatchOptions::Check() const {
  if (scenes_root.empty() || workspace_root.empty()) throw Error("--scenes_root and --workspace_root are required");
  if (jobs <= 0) throw Error("--jobs must be > 0");
  if (slurm.cpus_per_task <= 0) throw Error("--Slurm.cpus_per_task must be > 0");
  for (const std::string* value : {&slurm.mem, &slurm.time, &slurm.partition}) {
    // These go into the script unquoted after '='; keep them to sbatch's own syntax.
    for (char c : *value) {
      if (!(std::isalnum(static_cast<unsigned char>(c)) || c == ':' || c == '-' || c == '_' || c == '.')) {
        throw Error("--Slurm.mem / time / partition: '" + *value + "' has a character sbatch does not take");
      }
    }
  }
  if (slurm.mem.empty() || slurm.time.empty()) throw Error("--Slurm.mem and --Slurm.time must not be empty");
  if (fs::exists(scenes_root)) CheckOutputNotInsideInput(workspace_root, scenes_root);
}

std::vector<BatchSceneResult> RunBatch(const BatchOptions& o, const fs::path& smokegs,
                                       const std::function<void(const std::string&)>& log) {
  o.Check();
  const auto scenes = FindScenes(o.scenes_root);
  EnsureDirectory(o.workspace_root);
  std::vector<BatchSceneResult> results(scenes.size());
  std::mutex mutex;
  size_t next = 0;
  auto worker = [&]() {
    for (;;) {
      size_t i;
      {
        std::lock_guard<std::mutex> guard(mutex);
        if (next >= scenes.size()) return;
        i = next++;
        if (log)
          log("batch: scene " + std::to_string(i + 1) + "/" + std::to_string(scenes.size()) + " " + scenes[i].string());
      }
      BatchSceneResult& r = results[i];
      r.scene = scenes[i];
      r.workspace = SceneWorkspace(o.scenes_root, o.workspace_root, scenes[i]);
      std::vector<std::string> argv = {smokegs.string(),   "pipeline",         "--scene_path",
                                       scenes[i].string(), "--workspace_path", r.workspace.string()};
      argv.insert(argv.end(), o.pipeline_args.begin(), o.pipeline_args.end());
      const fs::path log_path = r.workspace / "pipeline.log";
      try {
        const ProcessStatus p = RunLogged(argv, log_path);
        r.seconds = p.seconds;
        r.ok = p.Succeeded();
        if (!r.ok) r.error = "pipeline " + p.Describe() + ", see " + log_path.string();
      } catch (const std::exception& e) {
        r.error = e.what();
      }
      std::lock_guard<std::mutex> guard(mutex);
      if (log) {
        char buf[64];
        std::snprintf(buf, sizeof(buf), " (%.0f s)", r.seconds);
        log("batch: " + fs::relative(scenes[i], o.scenes_root).string() +
            (r.ok ? ": done" + std::string(buf) : ": FAILED: " + r.error));
      }
    }
  };
  std::vector<std::thread> threads;
  for (int t = 0; t < std::min<int>(o.jobs, int(scenes.size())); ++t) threads.emplace_back(worker);
  for (std::thread& t : threads) t.join();
  SummarizeBatch(o);
  return results;
}

void SummarizeBatch(const BatchOptions& o) {
  WriteBatchSummary(SceneWorkspaces(o), fs::path(o.workspace_root) / "summary");
}

std::string SlurmScript(const BatchOptions& o, const fs::path& smokegs, const std::vector<fs::path>& scenes) {
  std::ostringstream s;
  std::string extra;
  for (const std::string& a : o.pipeline_args) extra.append(" ").append(ShellQuote(a));
  std::string partition;
  if (!o.slurm.partition.empty()) partition.append(" --partition=").append(o.slurm.partition);
  s << "#!/usr/bin/env bash\n"
       "# SmokeGS batch on Slurm: one scene per array task, then a summarise job.\n"
       "# Submit from a login node with:  bash THIS_FILE   (edit the #SBATCH resources first)\n"
       "# Each task runs `smokegs pipeline` in its own workspace; re-submitting resumes\n"
       "# finished and interrupted scenes (stage manifests).\n"
       "set -euo pipefail\n"
       "SMOKEGS="
    << ShellQuote(fs::absolute(smokegs).string())
    << "\n"
       "SCENES_ROOT="
    << ShellQuote(fs::absolute(o.scenes_root).string())
    << "\n"
       "WORKSPACE_ROOT="
    << ShellQuote(fs::absolute(o.workspace_root).string())
    << "\n"
       "SCENES=(\n";
  for (const fs::path& scene : scenes) s << "  " << ShellQuote(fs::relative(scene, o.scenes_root).string()) << "\n";
  s << ")\n"
       "if [ -z \"${SLURM_ARRAY_TASK_ID:-}\" ] && [ \"${1:-}\" != summarize ]; then\n"
       "  mkdir -p \"$WORKSPACE_ROOT/slurm\"\n"
       "  array=$(sbatch --parsable --job-name=smokegs --array=0-$(( ${#SCENES[@]} - 1 )) \\\n"
       "    --cpus-per-task="
    << o.slurm.cpus_per_task << " --mem=" << o.slurm.mem << " --time=" << o.slurm.time << partition
    << " --output=\"$WORKSPACE_ROOT/slurm/%A_%a.log\" \"$0\")\n"
       "  sbatch --job-name=smokegs-summary --dependency=afterany:\"$array\" --cpus-per-task=1 --mem=2G \\\n"
       "    --time=00:30:00"
    << partition
    << " --output=\"$WORKSPACE_ROOT/slurm/summary_%j.log\" \"$0\" summarize\n"
       "  echo \"submitted array $array (${#SCENES[@]} scenes) and its summary\"\n"
       "  exit 0\n"
       "fi\n"
       "if [ \"${1:-}\" = summarize ]; then\n"
       "  exec \"$SMOKEGS\" batch --scenes_root \"$SCENES_ROOT\" --workspace_root \"$WORKSPACE_ROOT\" --summarize_only "
       "1\n"
       "fi\n"
       "SCENE=\"${SCENES[$SLURM_ARRAY_TASK_ID]}\"\n"
       "exec \"$SMOKEGS\" pipeline --scene_path \"$SCENES_ROOT/$SCENE\" --workspace_path \"$WORKSPACE_ROOT/$SCENE\""
    << extra << "\n";
  return s.str();
}

}  // namespace smokegs::pipeline
