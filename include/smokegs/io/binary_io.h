// Bounds-checked binary reading over a whole file in memory, and its writer: the COLMAP
// model readers, the training checkpoints and the binary PLY meshes all read through it, so
// a truncated or corrupt file gives one kind of error and a count never allocates more than
// the file holds. Host byte order (little-endian, checked where it matters).
#pragma once

#include <cstdint>
#include <cstring>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "smokegs/io/error.h"

namespace smokegs::inline io {

// Bounds-checked little-endian reader over a whole file in memory.
class BinaryReader {
 public:
  BinaryReader(std::string_view bytes, std::filesystem::path path) : path_(std::move(path)), data_(bytes) {}

  template <typename T>
  T Read(const char* what) {
    T v;
    std::memcpy(&v, ReadBytes(sizeof(T), what).data(), sizeof(T));
    return v;
  }

  std::string ReadCString(const char* what) {
    const size_t end = data_.find('\0', pos_);
    if (end == std::string_view::npos) {
      throw FileError(path_, std::string("truncated: no terminating zero while reading ") + what);
    }
    std::string s(data_.substr(pos_, end - pos_));
    pos_ = end + 1;
    return s;
  }

  // A count of records each at least `min_record_bytes` long must fit in the rest of the
  // file; this bounds allocations by the file size.
  uint64_t ReadCount(size_t min_record_bytes, const char* what) {
    const uint64_t n = Read<uint64_t>(what);
    if (min_record_bytes > 0 && n > remaining() / min_record_bytes) {
      throw FileError(path_, std::string("corrupt: ") + what + " is " + std::to_string(n) + " but only " +
                                 std::to_string(remaining()) + " bytes remain");
    }
    return n;
  }

  // The next n bytes (a view into the file's bytes).
  std::string_view ReadBytes(size_t n, const char* what) {
    if (remaining() < n) {
      throw FileError(path_, std::string("truncated: file ends at byte ") + std::to_string(data_.size()) +
                                 " while reading " + what);
    }
    const std::string_view out = data_.substr(pos_, n);
    pos_ += n;
    return out;
  }

  // A uint64 count, then that many T (bounded by the bytes left before allocating).
  template <typename T>
  std::vector<T> ReadVector(const char* what) {
    std::vector<T> v(ReadCount(sizeof(T), what));
    if (!v.empty()) std::memcpy(v.data(), ReadBytes(v.size() * sizeof(T), what).data(), v.size() * sizeof(T));
    return v;
  }

  size_t remaining() const { return data_.size() - pos_; }
  size_t position() const { return pos_; }
  const std::filesystem::path& path() const { return path_; }

  void ExpectEnd() const {
    if (remaining() != 0) {
      throw FileError(path_,
                      "corrupt: " + std::to_string(remaining()) + " unexpected trailing bytes after the last record");
    }
  }

 private:
  std::filesystem::path path_;
  std::string_view data_;
  size_t pos_ = 0;
};

class BinaryWriter {
 public:
  template <typename T>
  void Write(T v) {
    const char* p = reinterpret_cast<const char*>(&v);
    out_.append(p, sizeof(T));
  }
  template <typename T>
  void WriteVector(const std::vector<T>& v) {  // what ReadVector reads
    Write<uint64_t>(v.size());
    out_.append(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(T));
  }
  void WriteCString(const std::string& s) {
    out_.append(s);
    out_.push_back('\0');
  }
  const std::string& bytes() const { return out_; }

 private:
  std::string out_;
};

}  // namespace smokegs::inline io
