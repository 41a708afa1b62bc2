#include "smokegs/pipeline/stage.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <map>

#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"

namespace smokegs::pipeline {
namespace fs = std::filesystem;
namespace {

constexpr uint64_t kFnvOffset = 1469598103934665603ull;
constexpr uint64_t kFnvPrime = 1099511628211ull;

void Mix(uint64_t& h, const char* data, size_t n) {
  for (size_t i = 0; i < n; ++i) {
    h ^= uint8_t(data[i]);
    h *= kFnvPrime;
  }
}

void MixFile(uint64_t& h, const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  if (!in) throw FileError(file, "cannot read (for the stage hash)");
  char buffer[1 << 16];
  while (in) {
    in.read(buffer, sizeof(buffer));
    Mix(h, buffer, size_t(in.gcount()));
  }
}

std::string Hex(uint64_t h) {
  char buf[17];
  std::snprintf(buf, sizeof(buf), "%016llx", static_cast<unsigned long long>(h));
  return buf;
}

std::string NowIso() {
  const std::time_t t = std::time(nullptr);
  char buf[32];
  std::strftime(buf, sizeof(buf), "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&t));
  return buf;
}

// Only folders this runner made (holding a manifest.json, or nothing) are ever cleared: a
// user's own folder that happens to carry a stage's name is refused, never deleted.
void CheckStageFolderIsOurs(const fs::path& dir) {
  std::error_code ec;
  if (!fs::exists(dir, ec)) return;
  if (!fs::is_directory(dir, ec)) {
    throw FileError(dir, "is in the way of a pipeline stage folder; move it or choose another --workspace_path");
  }
  if (!fs::exists(dir / "manifest.json", ec) && !fs::is_empty(dir, ec)) {
    throw FileError(dir,
                    "exists but is not a SmokeGS stage folder (no manifest.json), so the pipeline will "
                    "not clear it; move it or choose another --workspace_path");
  }
}

}  // namespace

std::string HashString(const std::string& text) {
  uint64_t h = kFnvOffset;
  Mix(h, text.data(), text.size());
  return Hex(h);
}

std::string HashPaths(const std::vector<fs::path>& paths) {
  uint64_t h = kFnvOffset;
  for (const fs::path& root : paths) {
    const std::string root_name = root.string();
    Mix(h, root_name.data(), root_name.size() + 1);
    if (!fs::exists(root)) {
      Mix(h, "<missing>", 9);
      continue;
    }
    if (fs::is_regular_file(root)) {
      MixFile(h, root);
      continue;
    }
    std::vector<fs::path> files;
    for (const auto& entry : fs::recursive_directory_iterator(root)) {
      if (entry.is_regular_file() && entry.path().filename().string()[0] != '.') files.push_back(entry.path());
    }
    std::sort(files.begin(), files.end());
    for (const fs::path& f : files) {
      const std::string rel = fs::relative(f, root).string();
      Mix(h, rel.data(), rel.size() + 1);
      MixFile(h, f);
    }
  }
  return Hex(h);
}

ProcessStatus RunLogged(const std::vector<std::string>& argv, const fs::path& log_path,
                        const std::function<void(std::string_view)>& echo) {
  if (log_path.has_parent_path()) EnsureDirectory(log_path.parent_path());
  std::ofstream log(log_path, std::ios::app | std::ios::binary);
  if (!log) throw FileError(log_path, "cannot open the log file for writing");
  return RunProcessStreaming(argv, [&](std::string_view text) {
    log.write(text.data(), std::streamsize(text.size()));
    log.flush();
    if (echo) echo(text);
  });
}

StageAction DecideStageAction(const nlohmann::json& manifest, const std::string& key, bool forced) {
  if (forced || !manifest.is_object() || manifest.value("key", "") != key) return StageAction::kFresh;
  return manifest.value("status", "") == "complete" ? StageAction::kSkip : StageAction::kResume;
}

StageRunner::StageRunner(fs::path workspace, fs::path smokegs, std::function<void(const std::string&)> log,
                         std::function<void(std::string_view)> echo)
    : workspace_(std::move(workspace)), smokegs_(std::move(smokegs)), log_(std::move(log)), echo_(std::move(echo)) {}

namespace {
// The child's own error message ("smokegs <cmd>: error: ..." is how src/exe reports one),
// else its last non-empty line; "" for no output.
std::string LastErrorLine(const std::string& output) {
  std::string last, last_error;
  size_t start = 0;
  while (start < output.size()) {
    size_t end = output.find('\n', start);
    if (end == std::string::npos) end = output.size();
    const std::string line = output.substr(start, end - start);
    if (!line.empty()) last = line;
    if (line.rfind("smokegs ", 0) == 0 && line.find(": error: ") != std::string::npos) last_error = line;
    start = end + 1;
  }
  std::string chosen = last_error.empty() ? last : last_error.substr(last_error.find(": error: ") + 9);
  if (chosen.size() > 400) chosen = chosen.substr(0, 400) + "...";
  return chosen;
}
}  // namespace

nlohmann::json StageRunner::ReadManifest(const fs::path& stage_dir) {
  const fs::path path = stage_dir / "manifest.json";
  if (!fs::exists(path)) return nullptr;
  try {
    return nlohmann::json::parse(ReadFileToString(path));
  } catch (const nlohmann::json::exception&) {
    return nullptr;  // a damaged manifest: the stage is redone
  }
}

std::vector<StageRecord> StageRunner::Run(const std::vector<Stage>& stages, const std::string& force_from) {
  if (!force_from.empty() &&
      std::none_of(stages.begin(), stages.end(), [&](const Stage& s) { return s.name == force_from; })) {
    std::string names;
    for (const Stage& s : stages) names += (names.empty() ? "" : ", ") + s.name;
    throw Error("--Pipeline.from_stage: no stage named '" + force_from + "' (stages: " + names + ")");
  }
  // Before any stage runs, so that a refused workspace is left as it was.
  for (const Stage& s : stages) CheckStageFolderIsOurs(workspace_ / s.name);
  std::map<std::string, std::string> keys;
  std::vector<StageRecord> records;
  bool forcing = false;
  for (size_t si = 0; si < stages.size(); ++si) {
    const Stage& stage = stages[si];
    forcing = forcing || stage.name == force_from;
    nlohmann::json key_parts = {{"commands", stage.commands}, {"inputs", HashPaths(stage.inputs)}};
    if (!stage.key_extra.empty()) key_parts["extra"] = stage.key_extra;
    for (const std::string& dep : stage.depends_on) {
      if (!keys.count(dep)) throw Error("pipeline stage " + stage.name + " depends on unknown stage " + dep);
      key_parts["deps"][dep] = keys[dep];
    }
    const std::string key = HashString(key_parts.dump());
    keys[stage.name] = key;
    const fs::path dir = workspace_ / stage.name;
    const nlohmann::json old = ReadManifest(dir);
    const StageAction action = DecideStageAction(old, key, forcing);
    const std::string counter = "[" + std::to_string(si + 1) + "/" + std::to_string(stages.size()) + "] ";
    StageRecord record{stage.name, "complete", key, stage.summary};
    if (action == StageAction::kSkip) {
      record.seconds = old.value("seconds", 0.0);
      record.peak_rss_bytes = old.value("peak_rss_bytes", int64_t(0));
      record.skipped = true;
      if (log_) log_(counter + stage.name + ": up to date, skipped");
      records.push_back(record);
      continue;
    }
    if (action == StageAction::kFresh && fs::exists(dir)) fs::remove_all(dir);
    EnsureDirectory(dir);
    if (log_) {
      log_(counter + stage.name + (action == StageAction::kResume ? ": resuming" : ": running") +
           (stage.summary.empty() ? "" : " -- " + stage.summary));
    }
    nlohmann::json manifest = {{"stage", stage.name},        {"key", key},
                               {"status", "running"},        {"summary", stage.summary},
                               {"commands", stage.commands}, {"depends_on", stage.depends_on},
                               {"started", NowIso()}};
    WriteFileAtomic(dir / "manifest.json", manifest.dump(2) + "\n");
    const fs::path log_path = dir / "log.txt";
    for (const auto& command : stage.commands) {
      std::vector<std::string> argv = {smokegs_.string()};
      argv.insert(argv.end(), command.begin(), command.end());
      const uintmax_t log_offset = fs::exists(log_path) ? fs::file_size(log_path) : 0;
      const ProcessStatus result = RunLogged(argv, log_path, echo_);
      record.seconds += result.seconds;
      record.peak_rss_bytes = std::max(record.peak_rss_bytes, result.peak_rss_bytes);
      if (!result.Succeeded()) {
        std::string what = result.Describe();
        const std::string cause = LastErrorLine(ReadFileToString(log_path).substr(log_offset));
        if (!cause.empty()) what.append(": ").append(cause);
        throw Error("pipeline stage " + stage.name + ": `smokegs " + command.front() + "` failed (" + what +
                    "); its output is in " + log_path.string());
      }
    }
    if (stage.in_process) {
      const auto start = std::chrono::steady_clock::now();
      try {
        stage.in_process(dir);
      } catch (const std::exception& e) {
        throw Error("pipeline stage " + stage.name + ": " + e.what());
      }
      record.seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    }
    manifest["status"] = "complete";
    manifest["finished"] = NowIso();
    manifest["seconds"] = record.seconds;
    manifest["peak_rss_bytes"] = record.peak_rss_bytes;
    WriteFileAtomic(dir / "manifest.json", manifest.dump(2) + "\n");
    if (log_) {
      char buf[96];
      std::snprintf(buf, sizeof(buf), ": done in %.1f s, peak %.0f MB", record.seconds, record.peak_rss_bytes / 1e6);
      log_(counter + stage.name + buf);
    }
    records.push_back(record);
  }
  return records;
}

}  // namespace smokegs::pipeline
