// Errors raised by library code. Only src/exe/ prints them and exits.
#pragma once

#include <filesystem>
#include <stdexcept>
#include <string>

namespace smokegs::inline io {

// Any failure the user can act on: bad input, a missing file, an invalid option.
// The message is one line and names the file and the problem.
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// "<path>: <what>" — the one-line format every reader uses.
inline Error FileError(const std::filesystem::path& path, const std::string& what) {
  return Error(path.string() + ": " + what);
}

}  // namespace smokegs::inline io
