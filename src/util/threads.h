// Thread counts of the library's parallel loops (private to the library).
#pragma once

#include <omp.h>

namespace gfm {

// The threads a loop asked for `threads` runs on: that many, or with 0, every thread
// OpenMP offers (OMP_NUM_THREADS, or the cores).
inline int resolve_threads(int threads) { return threads > 0 ? threads : omp_get_max_threads(); }

}  // namespace gfm
