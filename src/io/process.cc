#include "smokegs/io/process.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>

#include "smokegs/io/error.h"

namespace smokegs::inline io {
namespace {

struct Child {
  pid_t pid = -1;
  std::chrono::steady_clock::time_point start;
};

// fork + exec rather than posix_spawn: the child must ask for PR_SET_PDEATHSIG. An exec
// failure travels back through a close-on-exec pipe, so it is an Error in the parent.
Child Start(const std::vector<std::string>& argv, int output_fd, int close_fd) {
  if (argv.empty() || argv[0].empty()) throw Error("RunProcess: empty program name");
  std::vector<char*> args;
  args.reserve(argv.size() + 1);
  for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  int status_pipe[2];
  if (::pipe2(status_pipe, O_CLOEXEC) != 0) throw Error(std::string("pipe failed: ") + std::strerror(errno));
  const pid_t parent = ::getpid();
  Child child{-1, std::chrono::steady_clock::now()};
  child.pid = ::fork();
  if (child.pid < 0) {
    ::close(status_pipe[0]);
    ::close(status_pipe[1]);
    throw Error(std::string("fork failed: ") + std::strerror(errno));
  }
  if (child.pid == 0) {
    ::prctl(PR_SET_PDEATHSIG, SIGKILL);
    if (::getppid() != parent) ::_exit(127);  // the parent died before prctl took effect
    const int null_fd = ::open("/dev/null", O_RDONLY);
    if (null_fd >= 0) ::dup2(null_fd, STDIN_FILENO);
    ::dup2(output_fd, STDOUT_FILENO);
    ::dup2(output_fd, STDERR_FILENO);
    if (close_fd >= 0) ::close(close_fd);
    ::execvp(args[0], args.data());
    const int error = errno;
    (void)!::write(status_pipe[1], &error, sizeof(error));
    ::_exit(127);
  }
  ::close(status_pipe[1]);
  int exec_error = 0;
  ssize_t n;
  while ((n = ::read(status_pipe[0], &exec_error, sizeof(exec_error))) < 0 && errno == EINTR) {
  }
  ::close(status_pipe[0]);
  if (n == sizeof(exec_error)) {
    ::waitpid(child.pid, nullptr, 0);
    throw Error("cannot run '" + argv[0] + "': " + std::strerror(exec_error));
  }
  return child;
}

ProcessStatus Wait(const Child& child) {
  int status = 0;
  struct rusage usage {};
  while (::wait4(child.pid, &status, 0, &usage) < 0) {
    if (errno != EINTR) throw Error(std::string("wait4 failed: ") + std::strerror(errno));
  }
  ProcessStatus s;
  s.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - child.start).count();
  s.peak_rss_bytes = int64_t(usage.ru_maxrss) * 1024;
  if (WIFSIGNALED(status)) {
    s.signal = WTERMSIG(status);
  } else {
    s.exit_code = WEXITSTATUS(status);
  }
  return s;
}

}  // namespace

std::string ProcessStatus::Describe() const {
  if (signal != 0) {
    const char* name = ::strsignal(signal);
    return "killed by signal " + std::to_string(signal) + (name ? std::string(" (") + name + ")" : "");
  }
  return "exit code " + std::to_string(exit_code);
}

ProcessStatus RunProcess(const std::vector<std::string>& argv, int output_fd) {
  return Wait(Start(argv, output_fd, -1));
}

ProcessStatus RunProcessStreaming(const std::vector<std::string>& argv,
                                  const std::function<void(std::string_view)>& on_output) {
  int fds[2];
  if (::pipe2(fds, O_CLOEXEC) != 0) throw Error(std::string("pipe failed: ") + std::strerror(errno));
  Child child;
  try {
    child = Start(argv, fds[1], fds[0]);
  } catch (...) {
    ::close(fds[0]);
    ::close(fds[1]);
    throw;
  }
  ::close(fds[1]);
  char buf[4096];
  for (;;) {
    const ssize_t n = ::read(fds[0], buf, sizeof(buf));
    if (n > 0) {
      if (on_output) on_output(std::string_view(buf, size_t(n)));
    } else if (n == 0 || errno != EINTR) {
      break;
    }
  }
  ::close(fds[0]);
  return Wait(child);
}

ProcessStatus RunProcessCapture(const std::vector<std::string>& argv, std::string* output) {
  std::string out;
  const ProcessStatus status = RunProcessStreaming(argv, [&](std::string_view text) { out.append(text); });
  if (output) *output = std::move(out);
  return status;
}

std::string QuoteCommandLine(const std::vector<std::string>& argv) {
  std::string line;
  for (const std::string& a : argv) {
    if (!line.empty()) line += ' ';
    const bool plain =
        !a.empty() && a.find_first_not_of("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-./=:+,") ==
                          std::string::npos;
    if (plain) {
      line += a;
    } else {
      line += '\'';
      for (char c : a) line += c == '\'' ? std::string("'\\''") : std::string(1, c);
      line += '\'';
    }
  }
  return line;
}

std::filesystem::path SelfExecutable() {
  std::error_code ec;
  const auto path = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (ec) throw Error("cannot resolve /proc/self/exe: " + ec.message());
  return path;
}

}  // namespace smokegs::inline io
