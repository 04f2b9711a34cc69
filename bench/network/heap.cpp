// Heap accounting of bench_network: malloc and free are interposed in the executable and
// count the live heap bytes (malloc_usable_size), so that a step's own allocations are measured
// exactly.
#include <malloc.h>

#include <atomic>
#include <cstddef>

#include "common.h"

extern "C" {
void* __libc_malloc(std::size_t size);
void __libc_free(void* p);
void* __libc_calloc(std::size_t n, std::size_t size);
void* __libc_realloc(void* p, std::size_t size);
void* __libc_memalign(std::size_t alignment, std::size_t size);
}

namespace {

std::atomic<long long> g_live{0};
std::atomic<long long> g_peak{0};

inline void note_alloc(void* p) {
  if (!p) return;
  const long long n = static_cast<long long>(malloc_usable_size(p));
  const long long v = g_live.fetch_add(n, std::memory_order_relaxed) + n;
  long long pk = g_peak.load(std::memory_order_relaxed);
  while (v > pk && !g_peak.compare_exchange_weak(pk, v, std::memory_order_relaxed)) {
  }
}
inline void note_free(void* p) {
  if (p) g_live.fetch_sub(static_cast<long long>(malloc_usable_size(p)), std::memory_order_relaxed);
}

}  // namespace

extern "C" {
void* malloc(std::size_t size) noexcept {
  void* p = __libc_malloc(size);
  note_alloc(p);
  return p;
}
void free(void* p) noexcept {
  note_free(p);
  __libc_free(p);
}
void* calloc(std::size_t n, std::size_t size) noexcept {
  void* p = __libc_calloc(n, size);
  note_alloc(p);
  return p;
}
void* realloc(void* p, std::size_t size) noexcept {
  const long long old = p ? static_cast<long long>(malloc_usable_size(p)) : 0;
  void* q = __libc_realloc(p, size);
  if (q) {
    g_live.fetch_sub(old, std::memory_order_relaxed);
    note_alloc(q);
  } else if (size == 0) {
    g_live.fetch_sub(old, std::memory_order_relaxed);
  }
  return q;
}
void* memalign(std::size_t alignment, std::size_t size) noexcept {
  void* p = __libc_memalign(alignment, size);
  note_alloc(p);
  return p;
}
void* aligned_alloc(std::size_t alignment, std::size_t size) noexcept {
  void* p = __libc_memalign(alignment, size);
  note_alloc(p);
  return p;
}
int posix_memalign(void** out, std::size_t alignment, std::size_t size) noexcept {
  if (alignment < sizeof(void*) || (alignment & (alignment - 1)) != 0) return 22;  // EINVAL
  void* p = __libc_memalign(alignment, size);
  if (!p) return 12;  // ENOMEM
  note_alloc(p);
  *out = p;
  return 0;
}
}

namespace bench {

// Heap bytes live now; starts a peak measurement from here.
long long heap_mark() {
  const long long live = g_live.load();
  g_peak.store(live);
  return live;
}
long long heap_peak_since(long long mark) { return g_peak.load() - mark; }

}  // namespace bench
