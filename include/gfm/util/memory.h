// How the process's allocator hands freed memory back to the system.
#pragma once

namespace gfm {

// Asks the C library's allocator to keep the memory this process frees for its next
// allocations, large blocks included, instead of returning it to the system at once.
// A training step or a batch match allocates and frees the same large buffers (a layer's
// gathered neighbourhoods, its gradients) again and again; by default glibc maps a block
// above its threshold afresh and unmaps it on free, so every page of it faults again on the
// next step (about 4,000 faults a FAUST_r training step of one thread, some 8 ms of a step
// on a virtual machine; bench/README.md, "Freed memory kept").
// What this costs: freed memory is kept until the process ends, and the peak grows a
// little, as freed blocks are not always reused whole (5% for gfm-match, measured).
// What it covers: glibc's main arena, where the main thread allocates (the network's
// buffers among them). The arenas of other threads still map their blocks above 64 MB and
// may still give back a whole heap.
// Call it once, early, before the process's threads start. Returns false where the
// allocator does not take the setting (not glibc, or a sanitizer's allocator): the process
// then runs as before.
bool keep_freed_memory();

}  // namespace gfm
