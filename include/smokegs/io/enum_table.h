// One table per option enum: its values and their command-line names, so parsing,
// printing and the help's list of choices come from one place.
//
//   enum class PoseSource { kGiven, kSfm };
//   const EnumTable<PoseSource>& PoseSources() {
//     static const EnumTable<PoseSource> t = {{PoseSource::kGiven, "given"}, {PoseSource::kSfm, "sfm"}};
//     return t;
//   }
//   ParseEnum(PoseSources(), "sfm", "--Pipeline.poses") -> PoseSource::kSfm
#pragma once

#include <string>
#include <utility>
#include <vector>

#include "smokegs/io/error.h"

namespace smokegs::inline io {

template <typename E>
using EnumTable = std::vector<std::pair<E, std::string>>;

// "a, b or c".
template <typename E>
std::string EnumChoices(const EnumTable<E>& table) {
  std::string out;
  for (size_t i = 0; i < table.size(); ++i) {
    out += (i == 0 ? "" : i + 1 == table.size() ? " or " : ", ") + table[i].second;
  }
  return out;
}

// Throws Error "`what` must be a, b or c, not 'text'".
template <typename E>
E ParseEnum(const EnumTable<E>& table, const std::string& text, const std::string& what) {
  for (const auto& [value, name] : table) {
    if (name == text) return value;
  }
  throw Error(what + " must be " + EnumChoices(table) + ", not '" + text + "'");
}

template <typename E>
const std::string& EnumName(const EnumTable<E>& table, E value) {
  for (const auto& [v, name] : table) {
    if (v == value) return name;
  }
  throw Error("enum value missing from its name table");
}

}  // namespace smokegs::inline io
