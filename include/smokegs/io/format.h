// Human-readable figures for progress lines and summaries: the one home of each format.
#pragma once

#include <algorithm>
#include <cstdio>
#include <string>

namespace smokegs::inline io {

// A duration as "12.3 s" (stage timings, SfM steps).
inline std::string FormatSeconds(double seconds) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.1f s", seconds);
  return buf;
}

// A duration as a clock "h:mm:ss" (ETAs of long runs); negative counts as 0.
inline std::string FormatClock(double seconds) {
  char buf[32];
  const int t = static_cast<int>(std::max(0.0, seconds));
  std::snprintf(buf, sizeof buf, "%d:%02d:%02d", t / 3600, (t / 60) % 60, t % 60);
  return buf;
}

}  // namespace smokegs::inline io
