// Fuzz target: the brain's --rates CSV reader (brain_server --offline --rates).
#include "brain_server/offline.h"
#include "tests/fuzz/brain_fuzz_network.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const vorloop::brain::Network& net = vorloop::fuzz::FuzzNetwork();
  const std::filesystem::path file = vorloop::fuzz::WriteInput(data, size, ".csv");
  try {
    (void)vorloop::brain::ReadRatesCsv(file, net);
  } catch (const vorloop::brain::InputError&) {
  }
  return 0;
}
