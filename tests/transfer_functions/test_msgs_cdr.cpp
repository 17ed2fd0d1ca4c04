// The SDK's allocation-free CDR views (sdk/cdr.h, sdk/vorloop_msgs_cdr.h) against the
// fastddsgen-generated types of idl/vorloop_msgs.idl: same bytes both ways.
#include <array>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include <gtest/gtest.h>

#include "transfer_functions/host/cdr_codec.h"
#include "transfer_functions/sdk/vorloop_msgs_cdr.h"
#include "vorloop/vorloop_msgs.h"
#include "vorloop/vorloop_msgsPubSubTypes.h"

namespace {

namespace sdk = vorloop::tf::sdk;
using vorloop::tf::DecodeCdr;
using vorloop::tf::EncodeCdr;

TEST(MsgsCdr, TypeNamesAreThoseRegisteredWithFastDds) {
  EXPECT_STREQ(vorloop::msg::JointStatePubSubType().getName(), sdk::kJointStateType);
  EXPECT_STREQ(vorloop::msg::JointCommandsPubSubType().getName(), sdk::kJointCommandsType);
  EXPECT_STREQ(vorloop::msg::DeviceRatesPubSubType().getName(), sdk::kDeviceRatesType);
  EXPECT_STREQ(vorloop::msg::BrainOutputPubSubType().getName(), sdk::kBrainOutputType);
}

TEST(MsgsCdr, FindsJointSamplesOfAGeneratedJointState) {
  vorloop::msg::JointState js;
  js.run_id(1);
  js.window(2);
  js.sim_time_ns(3);
  for (const char* name : {"a", "neck_yaw", "", "a_rather_long_joint_name_beyond_sso"}) {
    vorloop::msg::JointSample s;
    s.joint(name);
    s.position(js.joints().size() + 0.5);
    s.velocity(-1.25);
    s.effort(1e-3);
    js.joints().push_back(s);
  }
  std::vector<uint8_t> bytes;
  ASSERT_TRUE(EncodeCdr(js, &bytes));
  sdk::JointSampleView v;
  ASSERT_TRUE(sdk::FindJointSample(bytes, "neck_yaw", &v));
  EXPECT_EQ(v.position, 1.5);
  EXPECT_EQ(v.velocity, -1.25);
  EXPECT_EQ(v.effort, 1e-3);
  ASSERT_TRUE(sdk::FindJointSample(bytes, "a_rather_long_joint_name_beyond_sso", &v));
  EXPECT_EQ(v.position, 3.5);
  const char* why = nullptr;
  EXPECT_FALSE(sdk::FindJointSample(bytes, "eye_version", &v, &why));
  EXPECT_STREQ(why, "joint not present in the JointState");
}

TEST(MsgsCdr, TruncatedOrForeignBytesAreRejectedAtEveryLength) {
  vorloop::msg::JointState js;
  vorloop::msg::JointSample s;
  s.joint("neck_yaw");
  js.joints().push_back(s);
  std::vector<uint8_t> bytes;
  ASSERT_TRUE(EncodeCdr(js, &bytes));
  sdk::JointSampleView v;
  for (std::size_t n = 0; n < bytes.size(); ++n)
    EXPECT_FALSE(sdk::FindJointSample(std::span<const uint8_t>(bytes).first(n), "neck_yaw", &v))
        << n;
  std::vector<uint8_t> foreign = bytes;
  foreign[1] = 0x07;  // not a CDR encapsulation
  const char* why = nullptr;
  EXPECT_FALSE(sdk::FindJointSample(foreign, "neck_yaw", &v, &why));
  EXPECT_NE(std::string(why).find("encapsulation"), std::string::npos);
  // A huge string length must not read out of bounds.
  std::vector<uint8_t> lying = bytes;
  lying[4 + 24 + 4] = 0xff;  // first byte of the first joint name's length
  EXPECT_FALSE(sdk::FindJointSample(lying, "neck_yaw", &v));
}

TEST(MsgsCdr, JointCommandsWrittenBySdkDecodeAsGenerated) {
  const std::array<sdk::JointCommandValue, 2> cmds = {
      sdk::JointCommandValue{"neck_yaw", sdk::JointMode::kVelocity, -5.0265472},
      sdk::JointCommandValue{"eye_version", sdk::JointMode::kTorque, 0.125}};
  sdk::CdrWriter measure({});
  sdk::WriteJointCommands(measure, 99, 1234, cmds);
  std::vector<uint8_t> buffer(measure.size());
  sdk::CdrWriter w(buffer);
  sdk::WriteJointCommands(w, 99, 1234, cmds);
  ASSERT_TRUE(w.ok());
  EXPECT_EQ(w.size(), measure.size());

  vorloop::msg::JointCommands decoded;
  ASSERT_TRUE(DecodeCdr(buffer, &decoded));
  EXPECT_EQ(decoded.run_id(), 99u);
  EXPECT_EQ(decoded.window(), 1234u);
  ASSERT_EQ(decoded.commands().size(), 2u);
  EXPECT_EQ(decoded.commands()[1].joint(), "eye_version");
  EXPECT_EQ(decoded.commands()[1].mode(), vorloop::msg::JOINT_TORQUE);
  EXPECT_EQ(decoded.commands()[1].value(), 0.125);
  // And byte-identical to what the generated code writes.
  std::vector<uint8_t> generated;
  ASSERT_TRUE(EncodeCdr(decoded, &generated));
  EXPECT_EQ(generated, buffer);
}

TEST(MsgsCdr, DeviceRatesWrittenBySdkAreByteIdenticalToGenerated) {
  std::array<double, 3> rates = {529.5, 0.0, 1e-300};
  std::vector<uint8_t> buffer(64);
  sdk::CdrWriter w(buffer);
  sdk::WriteDeviceRates(w, "cf", rates);
  ASSERT_TRUE(w.ok());
  buffer.resize(w.size());
  vorloop::msg::DeviceRates g;
  g.device("cf");
  g.rates_hz({rates.begin(), rates.end()});
  std::vector<uint8_t> generated;
  ASSERT_TRUE(EncodeCdr(g, &generated));
  EXPECT_EQ(generated, buffer);
}

TEST(MsgsCdr, WriterReportsATooSmallBuffer) {
  std::array<uint8_t, 10> small{};
  sdk::CdrWriter w(small);
  sdk::WriteDeviceRates(w, "mf", std::array<double, 2>{1.0, 2.0});
  EXPECT_FALSE(w.ok());
  EXPECT_STREQ(w.error(), "output buffer too small");
}

TEST(MsgsCdr, ReadsReadoutsBehindPopulationSpikes) {
  vorloop::msg::BrainOutput b;
  for (int p = 0; p < 3; ++p) {
    vorloop::msg::PopulationSpikes s;
    s.population("pop" + std::to_string(p));
    s.pop(static_cast<uint16_t>(p));
    for (uint32_t k = 0; k < static_cast<uint32_t>(2 * p + 1); ++k) {  // odd counts: padding varies
      s.tick().push_back(k);
      s.index().push_back(100 * k);
      s.multiplicity().push_back(1);
    }
    b.populations().push_back(s);
  }
  b.readout_names({"x", "vn_agonist", "vn_antagonist"});
  b.readout_values({1.0, 2.5, -3.5});
  std::vector<uint8_t> bytes;
  ASSERT_TRUE(EncodeCdr(b, &bytes));
  const std::array<std::string_view, 2> names = {"vn_antagonist", "vn_agonist"};
  std::array<double, 2> values{};
  EXPECT_EQ(sdk::ReadReadouts(bytes, names, values), -1);
  EXPECT_EQ(values[0], -3.5);
  EXPECT_EQ(values[1], 2.5);
  const std::array<std::string_view, 2> missing = {"vn_agonist", "nope"};
  EXPECT_EQ(sdk::ReadReadouts(bytes, missing, values), 1);
  // Every prefix that ends before the last read-out value is malformed; the ones that keep all the
  // read-outs succeed (fields after readout_values, e.g. `steps`, are not read).
  std::size_t shortest_ok = bytes.size();
  for (std::size_t n = 0; n <= bytes.size(); ++n) {
    std::array<double, 2> v{};
    const std::ptrdiff_t result =
        sdk::ReadReadouts(std::span<const uint8_t>(bytes).first(n), names, v);
    if (n < shortest_ok && result == -1) shortest_ok = n;
    if (n < shortest_ok) {
      EXPECT_EQ(result, 2) << n;
    } else {
      EXPECT_EQ(result, -1) << n;
      EXPECT_EQ(v[0], -3.5) << n;
      EXPECT_EQ(v[1], 2.5) << n;
    }
  }
  // Nothing before the read-outs may be cut: after readout_values come only the trailing
  // members steps (4 bytes) and the empty stat_names / stat_values (4 bytes each).
  EXPECT_GE(shortest_ok + 12, bytes.size());
}

}  // namespace
