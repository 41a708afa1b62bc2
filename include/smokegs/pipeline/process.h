// Running a child process without a shell: argv as given, stdout+stderr appended to a log
// file (and echoed to a stream when asked), exit status, wall time and the child's peak
// resident memory. The child is killed when the parent dies (kill -9 of a pipeline must
// not leave a trainer running that still holds its model folder's lock).
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

namespace smokegs::pipeline {

struct ProcessResult {
  int exit_code = -1;     // the child's exit status, or -1 when killed by a signal
  int signal = 0;         // the signal that ended the child, or 0
  double seconds = 0;     // wall time
  int64_t peak_rss_bytes = 0;
  bool ok() const { return exit_code == 0 && signal == 0; }
  std::string Describe() const;  // "exit status 3" / "killed by signal 9 (Killed)"
};

// Runs argv[0] (a path, or a name searched on PATH) with argv. Output lines go to
// `log_path` (appended; created with parents) and, when `echo` is set, to it as well
// (e.g. to stream progress to the terminal). Throws Error when the program cannot start.
ProcessResult RunProcess(const std::vector<std::string>& argv, const std::filesystem::path& log_path,
                         const std::function<void(std::string_view)>& echo = {});

// The running executable (/proc/self/exe), for stages that call `smokegs <command>`.
std::filesystem::path SelfExecutable();

}  // namespace smokegs::pipeline
