// Fuzz target: the URDF reader (XML text -> UrdfModel: the line-numbered pre-check, then urdfdom).
#include "body_server/urdf_model.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  try {
    (void)vorloop::body::ParseUrdfString(vorloop::fuzz::AsText(data, size), "fuzz.urdf");
  } catch (const vorloop::body::UrdfError&) {
  }
  return 0;
}
