// A small network for the brain CSV fuzz targets: two Poisson devices (mf: 3, cf: 2 channels)
// into parrots, so that every reader path (channel names, populations, parrot indices) is
// reachable.
#pragma once

#include <memory>

#include "brain_server/network.h"
#include "brain_server/network_spec.h"
#include "common/config.h"

namespace vorloop::fuzz {

inline const brain::Network& FuzzNetwork() {
  static const std::unique_ptr<brain::Network> net = [] {
    const ConfigNode root = ConfigNode::LoadString(R"(
simulation: {h_ms: 0.1, steps_per_window: 100, seed: 1}
populations:
  - {name: MF, size: 3, model: parrot}
  - {name: IO, size: 2, model: parrot}
devices:
  poisson:
    - {name: mf, target: MF}
    - {name: cf, target: IO}
)",
                                                   "fuzz_network.yaml");
    return std::make_unique<brain::Network>(brain::ReadNetworkSpec(root));
  }();
  return *net;
}

}  // namespace vorloop::fuzz
