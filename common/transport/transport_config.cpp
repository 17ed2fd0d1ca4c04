#include "common/transport/transport_config.h"

#include <unistd.h>

namespace vorloop::transport {

TransportConfig ReadTransportConfig(const ConfigNode& node, TransportConfig defaults) {
  TransportConfig cfg = std::move(defaults);
  node.Read("domain_id", &cfg.domain_id, 0, 232);
  std::string xml = cfg.profiles_xml.string();
  node.Read("profiles_xml", &xml);
  // Fail({}) names this mapping: ConfigNode::Where(<absent key>) throws YAML::InvalidNode.
  if (xml.empty()) node.Fail({}, "missing key 'profiles_xml' (a Fast DDS XML profiles file)");
  std::filesystem::path p(xml);
  if (p.is_relative()) p = std::filesystem::path(node.file()).parent_path() / p;
  if (!std::filesystem::exists(p)) {
    node.Fail("profiles_xml", "file '" + p.string() + "' does not exist");
  }
  cfg.profiles_xml = p.lexically_normal();
  node.Read("participant_profile", &cfg.participant_profile);
  node.RequireAllKeysUsed();
  return cfg;
}

int DomainIdFromPid() { return 1 + static_cast<int>(::getpid() % 101); }

}  // namespace vorloop::transport
