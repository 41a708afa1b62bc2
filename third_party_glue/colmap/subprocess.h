// Running an external program without a shell (posix_spawnp): arguments are passed as
// they are, so paths with spaces or shell metacharacters need no quoting.
#pragma once

#include <string>
#include <vector>

namespace smokegs::colmap {

struct ProcessStatus {
  int exit_code = -1;  // valid when !signaled
  int signal = 0;      // the signal that ended the process, 0 if it exited
  bool Succeeded() const { return signal == 0 && exit_code == 0; }
  // "exit code 1" or "killed by signal 6 (Aborted)".
  std::string Describe() const;
};

// Runs argv[0] (looked up on PATH unless it contains '/') with stdin from /dev/null and
// stdout + stderr appended to the open file descriptor `output_fd`; waits for it.
// Throws Error when the program cannot be started (missing, not executable), naming it.
ProcessStatus RunProcess(const std::vector<std::string>& argv, int output_fd);

// Same, with stdout + stderr returned in *output.
ProcessStatus RunProcessCapture(const std::vector<std::string>& argv, std::string* output);

// "a b 'c d'" — for logs only (never executed).
std::string QuoteCommandLine(const std::vector<std::string>& argv);

}  // namespace smokegs::colmap
