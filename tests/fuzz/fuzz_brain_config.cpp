// Fuzz target: the brain's network config reader (YAML text -> NetworkSpec).
#include "brain_server/network_spec.h"
#include "common/config.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  try {
    const vorloop::ConfigNode root =
        vorloop::ConfigNode::LoadString(vorloop::fuzz::AsText(data, size), "fuzz.yaml");
    (void)vorloop::brain::ReadNetworkSpec(root);
  } catch (const vorloop::ConfigError&) {
  }
  return 0;
}
