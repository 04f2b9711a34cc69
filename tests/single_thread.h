// One OpenMP thread for the calling thread while it lives (gradient checks run thousands of
// tiny passes, which a busy machine's thread wake-ups would dominate).
#pragma once

#ifdef _OPENMP
#include <omp.h>
#endif

namespace gfm::test {

struct SingleThread {
  int saved = 1;
#ifdef _OPENMP
  SingleThread() : saved(omp_get_max_threads()) { omp_set_num_threads(1); }
  ~SingleThread() { omp_set_num_threads(saved); }
#endif
};

}  // namespace gfm::test
