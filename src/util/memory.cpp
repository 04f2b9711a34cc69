// <cstdlib> first: it defines __GLIBC__ (through <features.h>), which the test below reads.
#include <cstdlib>

#include "gfm/util/memory.h"

#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace gfm {

bool keep_freed_memory() {
#if defined(__GLIBC__)
  // No block of this arena is mapped on its own (each comes from the heap, which grows as
  // needed), and the heap's free top is never given back (-1: no trimming, mallopt(3)).
  const bool no_maps = mallopt(M_MMAP_MAX, 0) == 1;
  const bool no_trim = mallopt(M_TRIM_THRESHOLD, -1) == 1;
  return no_maps && no_trim;
#else
  return false;
#endif
}

}  // namespace gfm
