// COLMAP-style command-line options: `--name value`, dotted sections for stage options
// (`--Train.iterations 5000`), `-h` for help with defaults.
//
//   OptionManager options("model_converter", "Convert a COLMAP model between BIN and TXT.");
//   options.AddRequired("input_path", &input_path, "model folder");
//   options.AddDefault("output_type", &output_type, "BIN or TXT");
//   if (!options.Parse(argc, argv)) { print options.Help(); return 0; }  // -h given
#pragma once

#include <functional>
#include <map>
#include <memory>
#include <string>
#include <variant>
#include <vector>

#include "smokegs/io/enum_table.h"

namespace smokegs::inline io {

class OptionManager {
 public:
  // An enum option: set from and shown as one of its table's names.
  struct Choice {
    std::function<void(const std::string&)> set;  // throws Error naming the choices
    std::function<std::string()> get;
    std::string names;  // "a|b|c", for the help
  };
  using Target = std::variant<int*, double*, float*, bool*, std::string*, Choice*>;

  OptionManager(std::string command, std::string description);

  // `name` without the leading dashes. The current value of *target is the default.
  void AddDefault(const std::string& name, Target target, const std::string& help = "");
  void AddRequired(const std::string& name, Target target, const std::string& help = "");
  // An enum-valued option; `table` gives its names (enum_table.h).
  template <typename E>
  void AddDefault(const std::string& name, E* target, const EnumTable<E>& table, const std::string& help = "") {
    std::string names;
    for (const auto& entry : table) names += (names.empty() ? "" : "|") + entry.second;
    choices_.push_back(std::make_unique<Choice>(
        Choice{[=, &table](const std::string& text) { *target = ParseEnum(table, text, "--" + name); },
               [target, &table] { return EnumName(table, *target); }, names}));
    Add(name, choices_.back().get(), help, false);
  }

  // Parses argv (argv[0] is the command name and skipped). Returns false when help was
  // requested. Throws Error on unknown options, missing values, missing required
  // options and values that do not parse as the option's type.
  bool Parse(int argc, const char* const* argv);
  bool Parse(const std::vector<std::string>& args);

  // True when the option was given on the command line (not just defaulted).
  bool WasSet(const std::string& name) const;

  // Every option with its type, default and help, grouped by section.
  std::string Help() const;

  // name -> value as text, for manifests and the options a run used.
  std::map<std::string, std::string> Values() const;

  const std::string& command() const { return command_; }

 private:
  struct Option {
    std::string name;
    Target target;
    std::string help;
    bool required = false;
    bool set = false;
    std::string default_text;
  };
  void Add(const std::string& name, Target target, const std::string& help, bool required);
  void Assign(Option& option, const std::string& value);

  std::string command_;
  std::string description_;
  std::vector<Option> options_;
  std::vector<std::unique_ptr<Choice>> choices_;  // the targets of the enum options
};

// Text form of a target's current value ("1"/"0" for bools, %.17g for doubles).
std::string OptionValueText(const OptionManager::Target& target);

// Parses a colour option: "white", "black" or "r,g,b" (numbers); throws Error naming
// --`option` otherwise.
void ParseColorOption(const std::string& option, const std::string& text, float out[3]);

// Splits "a,b,c" at commas, dropping empty items and surrounding spaces.
std::vector<std::string> SplitList(const std::string& text, char sep = ',');
// The reverse: "a, b, c" (or with another separator).
std::string JoinNames(const std::vector<std::string>& names, const std::string& separator = ", ");

}  // namespace smokegs::inline io
