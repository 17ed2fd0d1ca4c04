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

/// A domain id in [1, 101] derived from the process id (ROS 2 advises ids <= 101 on Linux: higher
/// ones reach the ephemeral port range). Collisions are harmless: every run (and every test's
/// run id) has its own DDS partition, so runs on one domain ignore each other.
int DomainIdFromPid();

}  // namespace vorloop::transport
