// libFuzzer entry point of the config harness (harnesses.h: run_config).
#include <cstddef>
#include <cstdint>

#include "fuzz/harnesses.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  gfm_fuzz::run_config(data, size);
  return 0;
}
