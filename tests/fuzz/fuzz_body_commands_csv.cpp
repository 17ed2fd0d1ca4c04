// Fuzz target: the body's command CSV reader (body_server --offline --commands), against the VOR
// head plant (built once).
#include <memory>

#include "body_server/body_config.h"
#include "body_server/body_plant.h"
#include "body_server/offline.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::unique_ptr<vorloop::body::BodyPlant> plant = [] {
    const vorloop::body::BodyConfig c =
        vorloop::body::LoadBodyConfigFile(VL_SOURCE_DIR "/configs/body/icub_vor_head.yaml");
    return vorloop::body::BodyPlant::Build(vorloop::body::ParseUrdfFile(c.urdf), c);
  }();
  const std::filesystem::path file = vorloop::fuzz::WriteInput(data, size, ".csv");
  try {
    (void)vorloop::body::ReadCommandCsv(file, *plant);
  } catch (const std::runtime_error&) {  // the reader's documented error: file:line: field
  }
  return 0;
}
