// libFuzzer entry point of the model_file harness (harnesses.h: run_model_file).
#include <cstddef>
#include <cstdint>

#include "fuzz/harnesses.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  gfm_fuzz::run_model_file(data, size);
  return 0;
}
