// Fuzz target: the experiment config reader (a file: it resolves paths relative to itself).
#include "common/config.h"
#include "orchestrator/experiment_config.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::filesystem::path file = vorloop::fuzz::WriteInput(data, size, ".yaml");
  try {
    (void)vorloop::orchestrator::LoadExperimentConfig(file, "/nonexistent-plugin-dir");
  } catch (const vorloop::ConfigError&) {
  }
  return 0;
}
