// Thread counts and the parallel loop of the library (private to the library).
#pragma once

#include <omp.h>

#include <cstddef>
#include <exception>
#include <vector>

namespace gfm {

// The threads a loop asked for `threads` runs on: that many, or with 0, every thread
// OpenMP offers (OMP_NUM_THREADS, or the cores).
inline int resolve_threads(int threads) { return threads > 0 ? threads : omp_get_max_threads(); }

// Runs body(i) for i in [0, n) on `threads` OpenMP threads (0: every thread OpenMP offers),
// one index at a time. An exception may not leave an OpenMP loop: each index's is kept, the
// other indices still run, and the one of the lowest index is rethrown, whatever the threads.
template <typename Body>
void parallel_for(int n, int threads, const Body& body) {
  std::vector<std::exception_ptr> failed(static_cast<std::size_t>(n > 0 ? n : 0));
#pragma omp parallel for schedule(dynamic, 1) num_threads(resolve_threads(threads))
  for (int i = 0; i < n; ++i) {
    try {
      body(i);
    } catch (...) {
      failed[static_cast<std::size_t>(i)] = std::current_exception();
    }
  }
  for (const std::exception_ptr& e : failed)
    if (e) std::rethrow_exception(e);
}

}  // namespace gfm
