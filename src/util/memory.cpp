#include "gfm/util/memory.h"

#if defined(__GLIBC__)
#include <malloc.h>
#endif

#include <climits>

namespace gfm {

bool keep_freed_memory() {
#if defined(__GLIBC__)
  // No block is mapped on its own (every one comes from the heap, which grows as needed), and
  // the heap's free top is never trimmed. Both settings also stop glibc's own adjustment of
  // its mapping threshold, which is what lets a large block be mapped and unmapped at every
  // step.
  const bool no_maps = mallopt(M_MMAP_MAX, 0) == 1;
  const bool no_trim = mallopt(M_TRIM_THRESHOLD, INT_MAX) == 1;
  return no_maps && no_trim;
#else
  return false;
#endif
}

}  // namespace gfm
