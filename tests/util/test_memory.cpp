#include <gtest/gtest.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <unistd.h>

#include <cstdlib>
#include <cstring>

#include "gfm/util/memory.h"

#if defined(__GLIBC__)
#include <malloc.h>
#endif

#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define GFM_TEST_OWN_ALLOCATOR 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(memory_sanitizer) || __has_feature(thread_sanitizer)
#define GFM_TEST_OWN_ALLOCATOR 1
#endif
#endif

#if defined(__GLIBC__) && !defined(GFM_TEST_OWN_ALLOCATOR)
namespace {

long minor_faults() {  // of this thread alone
  rusage u{};
  getrusage(RUSAGE_THREAD, &u);
  return u.ru_minflt;
}

// Page faults of `rounds` times: allocate 64 MB, write every byte, free it. The calls go
// through volatile pointers, so that the compiler cannot drop the pair.
long faults_of_reused_block(int rounds) {
  void* (*volatile alloc)(std::size_t) = std::malloc;
  void (*volatile release)(void*) = std::free;
  const std::size_t bytes = std::size_t{64} << 20;
  {  // the first one may fault: the heap grows once, and its new pages are touched once
    char* p = static_cast<char*>(alloc(bytes));
    if (!p) return -1;
    std::memset(p, 0, bytes);
    release(p);
  }
  const long before = minor_faults();
  for (int r = 0; r < rounds; ++r) {
    char* p = static_cast<char*>(alloc(bytes));
    if (!p) return -1;
    std::memset(p, r + 1, bytes);
    release(p);
  }
  return minor_faults() - before;
}

}  // namespace
#endif

// A 64 MB block is 16,384 pages of 4 kB. Mapped afresh at each allocation, as glibc does
// above its threshold, it faults on every page each time; kept, it faults no more.
TEST(Memory, FreedBlocksAreKeptForTheNextAllocation) {
#if !defined(__GLIBC__) || defined(GFM_TEST_OWN_ALLOCATOR)
  GTEST_SKIP() << "not glibc's allocator";
#else
  // Small pages only: transparent huge pages (on with "always" on some systems) would serve
  // a fresh block in 2 MB pieces, with 512 times fewer faults.
  ASSERT_EQ(prctl(PR_SET_THP_DISABLE, 1, 0, 0, 0), 0);
  // First glibc's behaviour for blocks above its threshold, set explicitly: map and unmap.
  ASSERT_EQ(mallopt(M_MMAP_MAX, 65536), 1);
  ASSERT_EQ(mallopt(M_MMAP_THRESHOLD, 128 * 1024), 1);
  ASSERT_EQ(mallopt(M_TRIM_THRESHOLD, 128 * 1024), 1);
  const long pages = (64L << 20) / sysconf(_SC_PAGESIZE);
  const long mapped = faults_of_reused_block(3);
  EXPECT_GT(mapped, 3 * pages * 9 / 10) << "a mapped block should fault on every page each time";

  ASSERT_TRUE(gfm::keep_freed_memory());
  const long kept = faults_of_reused_block(3);
  EXPECT_LT(kept, 1000) << "a kept block should not fault again (" << mapped << " faults when mapped)";
#endif
}
