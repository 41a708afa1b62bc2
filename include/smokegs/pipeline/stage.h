// Workspace stages: each stage owns WS/<name>/ and records in WS/<name>/manifest.json
// the commands it ran, a key (hash of the commands, of the content of its outside inputs
// and of the keys of the stages it depends on), its status, wall time and peak memory.
//
//   complete + same key   -> skipped (outputs reused)
//   running  + same key   -> re-run in place (an interrupted stage; trainers resume from
//                            their checkpoints, everything else rewrites atomically)
//   other key, or forced  -> the folder is cleared and the stage runs from scratch
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "smokegs/io/process.h"

namespace smokegs::pipeline {

// FNV-1a 64 over the relative names and contents of the files (folders recursively,
// sorted), as 16 hex digits. Missing paths hash as such (so appearing files change it).
std::string HashPaths(const std::vector<std::filesystem::path>& paths);
std::string HashString(const std::string& text);

// Runs argv with its output appended to `log_path` (created with its folder) and, when
// set, handed to `echo` as well.
ProcessStatus RunLogged(const std::vector<std::string>& argv, const std::filesystem::path& log_path,
                        const std::function<void(std::string_view)>& echo = {});

struct Stage {
  std::string name;                                                  // folder under the workspace
  std::vector<std::vector<std::string>> commands;                    // `smokegs` sub-command argvs (no program)
  std::function<void(const std::filesystem::path& dir)> in_process;  // run after the commands
  std::vector<std::string> depends_on;                               // names of earlier stages
  std::vector<std::filesystem::path> inputs;                         // outside inputs, hashed by content
  std::string key_extra;  // what in_process reads besides its inputs (e.g. an option), part of the key
  std::string summary;    // one line for progress and the report
};

struct StageRecord {
  std::string name, status, key, summary;
  double seconds = 0;
  int64_t peak_rss_bytes = 0;
  bool skipped = false;
};

enum class StageAction { kSkip, kResume, kFresh };

// What to do with a stage whose manifest (possibly absent) is `manifest`.
StageAction DecideStageAction(const nlohmann::json& manifest, const std::string& key, bool forced);

class StageRunner {
 public:
  // `smokegs` is the binary the commands run with; `log` receives progress lines, `echo`
  // the children's output (may be empty: then only WS/<stage>/log.txt has it).
  StageRunner(std::filesystem::path workspace, std::filesystem::path smokegs,
              std::function<void(const std::string&)> log, std::function<void(std::string_view)> echo);

  // Runs (or skips) the stages in order; `force_from` (a stage name, or empty) clears that
  // stage and every later one. Throws Error naming the stage and its log on failure.
  std::vector<StageRecord> Run(const std::vector<Stage>& stages, const std::string& force_from);

  static nlohmann::json ReadManifest(const std::filesystem::path& stage_dir);

 private:
  std::filesystem::path workspace_, smokegs_;
  std::function<void(const std::string&)> log_;
  std::function<void(std::string_view)> echo_;
};

}  // namespace smokegs::pipeline
