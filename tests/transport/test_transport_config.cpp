#include <gtest/gtest.h>

#include "common/transport/transport_config.h"

namespace vt = vorloop::transport;

namespace {

std::string ProfilesDir() {
  return std::filesystem::path(VL_DDS_PROFILES_XML).parent_path().string();
}

TEST(TransportConfig, ReadsAllKeysAndResolvesTheXmlPath) {
  const auto root = vorloop::ConfigNode::LoadString(
      "transport:\n  domain_id: 17\n  profiles_xml: " + std::string(VL_DDS_PROFILES_XML) +
          "\n  participant_profile: udp_loopback\n",
      ProfilesDir() + "/exp.yaml");
  const vt::TransportConfig cfg = vt::ReadTransportConfig(root.Child("transport"));
  EXPECT_EQ(cfg.domain_id, 17);
  EXPECT_EQ(cfg.participant_profile, "udp_loopback");
  EXPECT_EQ(cfg.profiles_xml, std::filesystem::path(VL_DDS_PROFILES_XML));
}

TEST(TransportConfig, RelativeXmlIsResolvedAgainstTheYamlDirectory) {
  const auto root = vorloop::ConfigNode::LoadString(
      "transport:\n  profiles_xml: vorloop_profiles.xml\n", ProfilesDir() + "/exp.yaml");
  const vt::TransportConfig cfg = vt::ReadTransportConfig(root.Child("transport"));
  EXPECT_EQ(cfg.profiles_xml, std::filesystem::path(VL_DDS_PROFILES_XML));
  EXPECT_EQ(cfg.domain_id, 0);
  EXPECT_EQ(cfg.participant_profile, "shm");
}

void ExpectError(const std::string& yaml, const std::string& fragment) {
  const auto root = vorloop::ConfigNode::LoadString(yaml, ProfilesDir() + "/exp.yaml");
  try {
    vt::ReadTransportConfig(root.Child("transport"));
    FAIL() << "expected ConfigError containing '" << fragment << "'";
  } catch (const vorloop::ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("exp.yaml:"), std::string::npos) << e.what();
  }
}

TEST(TransportConfig, BadValuesNameFileKeyAndValue) {
  ExpectError("transport:\n  domain_id: 233\n  profiles_xml: vorloop_profiles.xml\n", "domain_id");
  ExpectError("transport:\n  profiles_xml: missing.xml\n", "missing.xml");
  ExpectError("transport:\n  profiles_xml: vorloop_profiles.xml\n  domian_id: 3\n", "domian_id");
  ExpectError("transport:\n  domain_id: 3\n", "profiles_xml");
}

}  // namespace
