// Thread counts and the parallel loop of the library (private to the library).
#pragma once

#include <omp.h>

#include <exception>
#include <mutex>

namespace gfm {

// The threads a loop asked for `threads` runs on: that many, or with 0, every thread
// OpenMP offers (OMP_NUM_THREADS, or the cores).
inline int resolve_threads(int threads) { return threads > 0 ? threads : omp_get_max_threads(); }

// Runs body(i) for i in [0, n) on `threads` OpenMP threads; rethrows the first exception.
template <typename Body>
void parallel_for(int n, int threads, const Body& body) {
  std::exception_ptr error;
  std::mutex mu;
#pragma omp parallel for schedule(dynamic, 1) num_threads(resolve_threads(threads))
  for (int i = 0; i < n; ++i) {
    try {
      body(i);
    } catch (...) {
      std::lock_guard<std::mutex> lock(mu);
      if (!error) error = std::current_exception();
    }
  }
  if (error) std::rethrow_exception(error);
}

}  // namespace gfm
