// Fuzz target: the TF host's checks of a plugin's port table and of the binding. The plugin
// (port_table_plugin.c) declares the ports its params text describes; the host must refuse every
// broken table with a PluginError and bind a valid one. The first input byte chooses how the host
// binds: by the declared types, with a changed type, or with a port left out.
#include <memory>
#include <vector>

#include "tests/fuzz/fuzz_util.h"
#include "transfer_functions/host/plugin_host.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const auto library = std::make_shared<const vorloop::tf::PluginLibrary>(VL_FUZZ_PLUGIN);
  if (size == 0) return 0;
  const uint8_t mode = data[0] % 3;
  const std::string params(vorloop::fuzz::AsText(data + 1, size - 1));  // up to a NUL: C text
  try {
    vorloop::tf::PluginInstance plugin(library, "fuzz", params.c_str(), "fuzz:1",
                                       [](int32_t, std::string_view, std::string_view) {});
    std::vector<vorloop::tf::PortBinding> inputs, outputs;
    for (const vorloop::tf::PortInfo& p : plugin.ports()) {
      vorloop::tf::PortBinding b{p.name, p.type_name};
      if (mode == 1) b.type_name += "X";
      auto& list = p.direction == vorloop::tf::PortDirection::kInput ? inputs : outputs;
      list.push_back(b);
    }
    if (mode == 2 && !inputs.empty()) inputs.pop_back();
    plugin.Bind(inputs, outputs);
  } catch (const vorloop::tf::PluginError&) {
  }
  return 0;
}
