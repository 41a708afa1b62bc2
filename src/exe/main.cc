// smokegs: COLMAP-style command-line front end. `smokegs help` lists the commands,
// `smokegs <command> -h` the options of one.
#include <cstdio>
#include <exception>
#include <iostream>

#include "command.h"
#include "smokegs/io/error.h"
#include "smokegs/io/options.h"

namespace smokegs {

std::map<std::string, Command>& CommandRegistry() {
  static std::map<std::string, Command> registry;
  return registry;
}

bool HandleHelp(OptionManager& options, int argc, char** argv) {
  if (!options.Parse(argc, argv)) {
    std::cout << options.Help();
    return true;
  }
  return false;
}

namespace {

void PrintUsage() {
  std::cout << "SmokeGS "
            << "0.1.0"
            << " -- smoke-free novel views from smoky multi-view captures\n\n"
            << "Usage:\n  smokegs <command> [--option value ...]\n"
            << "  smokegs <command> -h     options of one command, with defaults\n\n"
            << "Commands:\n";
  for (const auto& [name, command] : CommandRegistry()) {
    std::printf("  %-20s %s\n", name.c_str(), command.summary.c_str());
  }
}

}  // namespace
}  // namespace smokegs

int main(int argc, char** argv) {
  using namespace smokegs;
  if (argc < 2 || std::string(argv[1]) == "help" || std::string(argv[1]) == "-h" || std::string(argv[1]) == "--help") {
    PrintUsage();
    return argc < 2 ? 1 : 0;
  }
  const std::string name = argv[1];
  auto it = CommandRegistry().find(name);
  if (it == CommandRegistry().end()) {
    std::cerr << "smokegs: unknown command '" << name << "' (run `smokegs help` for the list)\n";
    return 2;
  }
  try {
    // argv[0] of the command is its name, like COLMAP's.
    return it->second.run(argc - 1, argv + 1);
  } catch (const Error& e) {
    std::cerr << "smokegs " << name << ": error: " << e.what() << "\n";
    return 1;
  } catch (const std::exception& e) {
    std::cerr << "smokegs " << name << ": internal error: " << e.what() << "\n";
    return 3;
  }
}
