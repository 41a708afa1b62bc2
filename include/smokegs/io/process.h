// Running an external program without a shell: arguments are passed as they are (paths
// with spaces or shell metacharacters need no quoting), stdin is /dev/null, and the child
// is killed when its parent dies (a SIGKILLed pipeline must not leave a trainer running
// that still holds its model folder's lock). Used for the `colmap` binary and for the
// pipeline's `smokegs <command>` stages.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

namespace smokegs::inline io {

struct ProcessStatus {
  int exit_code = -1;          // valid when signal == 0
  int signal = 0;              // the signal that ended the process, 0 if it exited
  double seconds = 0;          // wall time
  int64_t peak_rss_bytes = 0;  // the child's peak resident memory
  bool Succeeded() const { return signal == 0 && exit_code == 0; }
  // "exit code 1" or "killed by signal 6 (Aborted)".
  std::string Describe() const;
};

// Runs argv[0] (looked up on PATH unless it contains '/') with stdout + stderr on the open
// file descriptor `output_fd`; waits for it. Throws Error naming the program when it
// cannot be started (missing, not executable).
ProcessStatus RunProcess(const std::vector<std::string>& argv, int output_fd);

// Same, with stdout + stderr handed to `on_output` as they arrive.
ProcessStatus RunProcessStreaming(const std::vector<std::string>& argv,
                                  const std::function<void(std::string_view)>& on_output);

// Same, with stdout + stderr returned in *output.
ProcessStatus RunProcessCapture(const std::vector<std::string>& argv, std::string* output);

// "a b 'c d'" — for logs only (never executed).
std::string QuoteCommandLine(const std::vector<std::string>& argv);

// The running executable (/proc/self/exe).
std::filesystem::path SelfExecutable();

}  // namespace smokegs::inline io
