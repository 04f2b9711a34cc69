// libFuzzer entry point of the correspondence harness (harnesses.h: run_correspondence).
#include <cstddef>
#include <cstdint>

#include "fuzz/harnesses.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  gfm_fuzz::run_correspondence(data, size);
  return 0;
}
