// Reading the `transport:` section of an experiment config (YAML, through ConfigNode):
//
//   transport:
//     domain_id: 17                                 # 0..232
//     profiles_xml: ../dds/vorloop_profiles.xml     # relative to the YAML file's directory
//     participant_profile: shm                      # shm | udp_loopback | a profile of that file
//
// Unknown keys are errors (ConfigNode::RequireAllKeysUsed).
#pragma once

#include "common/config.h"
#include "common/transport/dds.h"

namespace vorloop::transport {

/// Reads `node` (the mapping under `transport`). Missing keys keep the defaults of `defaults`.
/// Throws vorloop::ConfigError naming file, line, key and value.
TransportConfig ReadTransportConfig(const ConfigNode& node, TransportConfig defaults = {});

/// A domain id in [1, 232] derived from the process id, for tests that must not cross-talk
/// with parallel tests (ctest -j) or other users of domain 0.
int DomainIdFromPid();

}  // namespace vorloop::transport
