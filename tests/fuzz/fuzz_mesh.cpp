// libFuzzer entry point of the mesh harness (harnesses.h: run_mesh).
#include <cstddef>
#include <cstdint>

#include "fuzz/harnesses.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  gfm_fuzz::run_mesh(data, size);
  return 0;
}
