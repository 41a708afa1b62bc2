// Many scenes: every RealX3D scene under a root runs through `smokegs pipeline` (up to
// `jobs` at once, each in its own workspace), then one summary table, bar chart and HTML
// report; or a Slurm job-array script that does the same on a cluster.
#pragma once

#include <filesystem>
#include <functional>
#include <string>
#include <vector>

namespace smokegs::pipeline {

// RealX3D scenes directly under `root` or one level deeper (root/<group>/<scene>),
// sorted; throws when there is none.
std::vector<std::filesystem::path> FindScenes(const std::filesystem::path& root);

// Workspace of a scene: workspace_root/<path of the scene relative to scenes_root>.
std::filesystem::path SceneWorkspace(const std::filesystem::path& scenes_root,
                                     const std::filesystem::path& workspace_root, const std::filesystem::path& scene);

// What each array task of the Slurm script asks for (sbatch's --cpus-per-task, --mem,
// --time, --partition; an empty partition: the cluster's default).
struct SlurmResources {
  int cpus_per_task = 8;
  std::string mem = "24G";
  std::string time = "12:00:00";
  std::string partition;
};

struct BatchOptions {
  std::string scenes_root, workspace_root;
  int jobs = 1;
  std::vector<std::string> pipeline_args;  // passed to every `smokegs pipeline`
  SlurmResources slurm;
  void Check() const;
};

struct BatchSceneResult {
  std::filesystem::path scene, workspace;
  bool ok = false;
  std::string error;  // the failing pipeline's exit and log path
  double seconds = 0;
};

// Runs the scenes (each a `smokegs pipeline` child process; log in WS/pipeline.log),
// then writes the summary into workspace_root/summary/. A failed scene does not stop the
// others; it is reported.
std::vector<BatchSceneResult> RunBatch(const BatchOptions& options, const std::filesystem::path& smokegs,
                                       const std::function<void(const std::string&)>& log);

// Writes the summary (table, chart, report) of whatever scenes have finished.
void SummarizeBatch(const BatchOptions& options);

// A Slurm script: an array job, one scene per task, and a dependent summarise job.
// Submitting it (`bash FILE` on the login node) runs `sbatch` twice.
std::string SlurmScript(const BatchOptions& options, const std::filesystem::path& smokegs,
                        const std::vector<std::filesystem::path>& scenes);

}  // namespace smokegs::pipeline
