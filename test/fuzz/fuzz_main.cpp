// A libFuzzer entry point for one harness (test/fuzz/harnesses.hpp), chosen at build
// time: MARIONETTE_MORPH_FUZZ_HARNESS is its function (scripts/fuzz builds one
// executable per harness).
#include "harnesses.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  return marionette_morph::fuzz::MARIONETTE_MORPH_FUZZ_HARNESS(data, size);
}
