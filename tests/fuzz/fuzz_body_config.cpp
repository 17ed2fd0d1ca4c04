// Fuzz target: the body config reader (YAML text -> BodyConfig).
#include "body_server/body_config.h"
#include "common/config.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  try {
    const vorloop::ConfigNode root =
        vorloop::ConfigNode::LoadString(vorloop::fuzz::AsText(data, size), "fuzz.yaml");
    (void)vorloop::body::ReadBodyConfig(root);
  } catch (const vorloop::ConfigError&) {
  }
  return 0;
}
