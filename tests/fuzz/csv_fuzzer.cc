// libFuzzer target; see parser_fuzz_entries.h.
#include "parser_fuzz_entries.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  woc::fuzz::FuzzCsv(data, size);
  return 0;
}
