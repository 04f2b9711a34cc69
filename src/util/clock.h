// Wall-clock seconds of a stage, for the timings the pipelines report.
#pragma once

#include <chrono>

namespace gfm {

inline double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace gfm
