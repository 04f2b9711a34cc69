// Laps of wall-clock time, for the timings gfm-train logs (phase_seconds, allreduce_seconds).
#pragma once

#include <chrono>

namespace gfm {

class Stopwatch {
 public:
  // Seconds since the previous lap (the first: since construction); the next lap starts now.
  double lap() {
    const auto now = std::chrono::steady_clock::now();
    const double seconds = std::chrono::duration<double>(now - start_).count();
    start_ = now;
    return seconds;
  }

 private:
  std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now();
};

}  // namespace gfm
