// The smokegs subcommand registry. Each src/exe/commands/<name>.cc defines one
// `int Run<Name>(int argc, char** argv)` and registers it with SMOKEGS_REGISTER_COMMAND.
// Commands parse an OptionManager, call library code, and return an exit code; errors
// propagate as smokegs::Error and are printed by main().
#pragma once

#include <functional>
#include <map>
#include <string>

namespace smokegs {

struct Command {
  std::string name;
  std::string summary;  // one line, shown by `smokegs help`
  std::function<int(int argc, char** argv)> run;
};

std::map<std::string, Command>& CommandRegistry();

struct CommandRegistrar {
  CommandRegistrar(const std::string& name, const std::string& summary, std::function<int(int, char**)> run) {
    CommandRegistry()[name] = Command{name, summary, std::move(run)};
  }
};

#define SMOKEGS_CONCAT_INNER(a, b) a##b
#define SMOKEGS_CONCAT(a, b) SMOKEGS_CONCAT_INNER(a, b)
#define SMOKEGS_REGISTER_COMMAND(name, summary, fn) \
  static ::smokegs::CommandRegistrar SMOKEGS_CONCAT(smokegs_command_, __LINE__)(name, summary, fn)

// Parses `options`; prints help and returns true when -h was given (caller returns 0).
inline namespace io {
class OptionManager;  // io/options.h
}  // namespace io
bool HandleHelp(OptionManager& options, int argc, char** argv);

}  // namespace smokegs
