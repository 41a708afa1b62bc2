#include "smokegs/io/options.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <sstream>

#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"

namespace smokegs::inline io {
namespace {

std::string TypeName(const OptionManager::Target& target) {
  return std::visit(
      [](auto* p) -> std::string {
        using T = std::remove_pointer_t<decltype(p)>;
        if constexpr (std::is_same_v<T, int>) return "int";
        if constexpr (std::is_same_v<T, double> || std::is_same_v<T, float>) return "float";
        if constexpr (std::is_same_v<T, bool>) return "bool";
        if constexpr (std::is_same_v<T, OptionManager::Choice>) return p->names;
        return "text";
      },
      target);
}

std::string Trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t");
  if (b == std::string::npos) return "";
  const auto e = s.find_last_not_of(" \t");
  return s.substr(b, e - b + 1);
}

}  // namespace

std::string OptionValueText(const OptionManager::Target& target) {
  return std::visit(
      [](auto* p) -> std::string {
        using T = std::remove_pointer_t<decltype(p)>;
        if constexpr (std::is_same_v<T, int>) return std::to_string(*p);
        if constexpr (std::is_same_v<T, bool>) return *p ? "1" : "0";
        if constexpr (std::is_same_v<T, std::string>) return *p;
        if constexpr (std::is_same_v<T, OptionManager::Choice>) return p->get();
        if constexpr (std::is_same_v<T, double> || std::is_same_v<T, float>) {
          char buf[40];
          std::snprintf(buf, sizeof buf, "%.*g", std::is_same_v<T, float> ? 9 : 17, static_cast<double>(*p));
          // Prefer the short form when it reads back to the same value.
          char shorter[40];
          std::snprintf(shorter, sizeof shorter, "%g", static_cast<double>(*p));
          if (static_cast<T>(std::strtod(shorter, nullptr)) == *p) return shorter;
          return buf;
        }
      },
      target);
}

void ParseColorOption(const std::string& option, const std::string& text, float out[3]) {
  if (text == "white") {
    out[0] = out[1] = out[2] = 1.f;
    return;
  }
  if (text == "black") {
    out[0] = out[1] = out[2] = 0.f;
    return;
  }
  const auto parts = SplitList(text);
  if (parts.size() != 3) {
    throw Error("--" + option + " must be white, black or r,g,b in [0,1], got '" + text + "'");
  }
  for (int c = 0; c < 3; ++c) {
    char* end = nullptr;
    const double v = std::strtod(parts[c].c_str(), &end);
    if (end != parts[c].c_str() + parts[c].size() || !std::isfinite(v)) {
      throw Error("--" + option + ": '" + parts[c] + "' is not a number");
    }
    out[c] = static_cast<float>(v);
  }
}

std::vector<std::string> SplitList(const std::string& text, char sep) {
  std::vector<std::string> items;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, sep)) {
    item = Trim(item);
    if (!item.empty()) items.push_back(item);
  }
  return items;
}

std::string JoinNames(const std::vector<std::string>& names, const std::string& separator) {
  std::string out;
  for (const std::string& n : names) out += (out.empty() ? "" : separator) + n;
  return out;
}

OptionManager::OptionManager(std::string command, std::string description)
    : command_(std::move(command)), description_(std::move(description)) {}

void OptionManager::AddDefault(const std::string& name, Target target, const std::string& help) {
  Add(name, target, help, false);
}

void OptionManager::AddRequired(const std::string& name, Target target, const std::string& help) {
  Add(name, target, help, true);
}

void OptionManager::Add(const std::string& name, Target target, const std::string& help, bool required) {
  for (const Option& o : options_) {
    if (o.name == name) throw Error("option --" + name + " registered twice");
  }
  Option option;
  option.name = name;
  option.target = target;
  option.help = help;
  option.required = required;
  option.default_text = OptionValueText(target);
  options_.push_back(std::move(option));
}

void OptionManager::Assign(Option& option, const std::string& value) {
  const std::string where = "option --" + option.name + ": ";
  std::visit(
      [&](auto* p) {
        using T = std::remove_pointer_t<decltype(p)>;
        if constexpr (std::is_same_v<T, std::string>) {
          *p = value;
        } else if constexpr (std::is_same_v<T, OptionManager::Choice>) {
          p->set(value);
        } else if constexpr (std::is_same_v<T, bool>) {
          const std::string v = ToLowerAscii(value);
          if (v == "1" || v == "true" || v == "yes" || v == "on")
            *p = true;
          else if (v == "0" || v == "false" || v == "no" || v == "off")
            *p = false;
          else
            throw Error(where + "expected 0/1 or true/false, got '" + value + "'");
        } else if constexpr (std::is_same_v<T, int>) {
          int parsed = 0;
          const auto [end, ec] = std::from_chars(value.data(), value.data() + value.size(), parsed);
          if (ec != std::errc() || end != value.data() + value.size()) {
            throw Error(where + "expected an integer, got '" + value + "'");
          }
          *p = parsed;
        } else {
          char* end = nullptr;
          const double parsed = std::strtod(value.c_str(), &end);
          if (value.empty() || end != value.c_str() + value.size() || !std::isfinite(parsed)) {
            throw Error(where + "expected a finite number, got '" + value + "'");
          }
          *p = static_cast<T>(parsed);
        }
      },
      option.target);
  option.set = true;
}

bool OptionManager::Parse(int argc, const char* const* argv) {
  std::vector<std::string> args;
  for (int i = 1; i < argc; ++i) args.emplace_back(argv[i]);
  return Parse(args);
}

bool OptionManager::Parse(const std::vector<std::string>& args) {
  for (size_t i = 0; i < args.size(); ++i) {
    const std::string& arg = args[i];
    if (arg == "-h" || arg == "--help") return false;
    if (arg.rfind("--", 0) != 0 || arg.size() == 2) {
      throw Error("unexpected argument '" + arg + "' (options are --name value; see smokegs " + command_ + " -h)");
    }
    std::string name = arg.substr(2);
    std::string value;
    bool has_value = false;
    if (const auto eq = name.find('='); eq != std::string::npos) {
      value = name.substr(eq + 1);
      name = name.substr(0, eq);
      has_value = true;
    }
    auto it = std::find_if(options_.begin(), options_.end(), [&](const Option& o) { return o.name == name; });
    if (it == options_.end()) {
      throw Error("unknown option --" + name + " for smokegs " + command_ + " (see smokegs " + command_ + " -h)");
    }
    if (!has_value) {
      if (i + 1 >= args.size()) throw Error("option --" + name + " needs a value");
      value = args[++i];
    }
    Assign(*it, value);
  }
  std::string missing;
  for (const Option& o : options_) {
    if (o.required && !o.set) missing += (missing.empty() ? "--" : ", --") + o.name;
  }
  if (!missing.empty()) {
    throw Error("smokegs " + command_ + ": missing required option(s) " + missing + " (see smokegs " + command_ +
                " -h)");
  }
  return true;
}

bool OptionManager::WasSet(const std::string& name) const {
  for (const Option& o : options_) {
    if (o.name == name) return o.set;
  }
  return false;
}

std::string OptionManager::Help() const {
  std::ostringstream out;
  out << "Usage: smokegs " << command_ << " [options]\n\n" << description_ << "\n\nOptions:\n";
  out << "  -h, --help  show this help\n";
  std::string section = "\x01";
  for (const Option& o : options_) {
    const auto dot = o.name.find('.');
    const std::string sec = dot == std::string::npos ? "" : o.name.substr(0, dot);
    if (sec != section) {
      section = sec;
      if (!sec.empty()) out << "\n  [" << sec << "]\n";
    }
    out << "  --" << o.name << " <" << TypeName(o.target) << ">";
    if (o.required)
      out << " (required)";
    else
      out << " (default: " << (o.default_text.empty() ? "\"\"" : o.default_text) << ")";
    out << "\n";
    if (!o.help.empty()) {
      // Multi-line help: every line indented under its option.
      std::string help = o.help;
      for (size_t at = help.find('\n'); at != std::string::npos; at = help.find('\n', at + 7))
        help.replace(at, 1, "\n      ");
      out << "      " << help << "\n";
    }
  }
  return out.str();
}

std::map<std::string, std::string> OptionManager::Values() const {
  std::map<std::string, std::string> values;
  for (const Option& o : options_) values[o.name] = OptionValueText(o.target);
  return values;
}

}  // namespace smokegs::inline io
