// The four VOR TF plugins give exactly the numbers of the vorloop::tf functions they wrap, with
// their parameters taken from the experiment config's params text.
#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "transfer_functions/host/cdr_codec.h"
#include "transfer_functions/host/plugin_host.h"
#include "transfer_functions/vor_tfs.h"
#include "vorloop/vorloop_msgs.h"

namespace {

namespace tf = vorloop::tf;
using tf::PluginError;
using tf::PluginInstance;
using tf::PluginLibrary;
using tf::PortBinding;

constexpr const char* kJointState = "vorloop::msg::JointState";
constexpr const char* kJointCommands = "vorloop::msg::JointCommands";
constexpr const char* kDeviceRates = "vorloop::msg::DeviceRates";
constexpr const char* kBrainOutput = "vorloop::msg::BrainOutput";

struct HeadEye {
  double p_h, v_h, p_e, v_e;
};
// Rest, the B.3 states, a lagging head, saturating errors, and a state beyond the MF ranges.
constexpr HeadEye kStates[] = {{0.0, 0.0, 0.0, 0.0},   {0.1, -2.0, -0.05, 1.5},
                               {-0.3, 4.0, 0.2, -1.0}, {0.8, 5.024, 0.0, 0.0},
                               {-1.2, -7.0, 0.4, 3.0}, {0.01, 0.02, -0.01, -0.02}};

std::vector<uint8_t> JointStateCdr(const HeadEye& s) {
  vorloop::msg::JointState js;
  js.run_id(11);
  js.window(5);
  js.sim_time_ns(59'000'000);
  const auto add = [&](const char* name, double p, double v) {
    vorloop::msg::JointSample j;
    j.joint(name);
    j.position(p);
    j.velocity(v);
    j.effort(0.5);
    js.joints().push_back(j);
  };
  add("torso_yaw", 9.0, 9.0);  // not read: checks that lookup is by name
  add("neck_yaw", s.p_h, s.v_h);
  add("eye_left_pan", 7.0, 7.0);
  add("eye_version", s.p_e, s.v_e);
  std::vector<uint8_t> bytes;
  EXPECT_TRUE(tf::EncodeCdr(js, &bytes));
  return bytes;
}

std::unique_ptr<PluginInstance> Load(const char* file, const std::string& name,
                                     const std::string& params, const char* in_type,
                                     const char* in_port, const char* out_type,
                                     const char* out_port) {
  auto lib = std::make_shared<const PluginLibrary>(file, "org.vorloop.tf." + name);
  auto p = std::make_unique<PluginInstance>(lib, name, params, "exp.yaml:30");
  const PortBinding in[] = {{in_port, in_type}};
  const PortBinding out[] = {{out_port, out_type}};
  p->Bind(in, out);
  return p;
}

double SingleVelocityCommand(const PluginInstance& p, const char* joint) {
  vorloop::msg::JointCommands c;
  EXPECT_TRUE(tf::DecodeCdr(p.Output(0), &c));
  EXPECT_EQ(c.run_id(), 11u);
  EXPECT_EQ(c.window(), 5u);
  EXPECT_EQ(c.commands().size(), 1u);
  if (c.commands().size() != 1) return 0.0;
  EXPECT_EQ(c.commands()[0].joint(), joint);
  EXPECT_EQ(c.commands()[0].mode(), vorloop::msg::JOINT_VELOCITY);
  return c.commands()[0].value();
}

std::vector<double> Rates(const PluginInstance& p, const char* device) {
  vorloop::msg::DeviceRates r;
  EXPECT_TRUE(tf::DecodeCdr(p.Output(0), &r));
  EXPECT_EQ(r.device(), device);
  return r.rates_hz();
}

TEST(VorPlugins, HeadTwistMatchesTheLibrary) {
  const auto p = Load(VL_TF_PLUGIN_head_twist, "head_twist", "", kJointState, "joint_state",
                      kJointCommands, "commands");
  for (int64_t window : {0, 1, 25, 37, 50, 99, 100, 5999}) {
    for (const HeadEye& s : kStates) {
      const std::vector<uint8_t> state = JointStateCdr(s);
      const std::span<const uint8_t> in[] = {state};
      const int64_t t_ns = window * 10'000'000;
      ASSERT_TRUE(p->Step(11, 5, t_ns, in)) << p->last_error();
      EXPECT_EQ(
          SingleVelocityCommand(*p, "neck_yaw"),
          tf::HeadTwistCommand(static_cast<double>(t_ns) * 1e-9, s.p_h, tf::HeadTwistParams{}))
          << "window " << window;
    }
  }
}

TEST(VorPlugins, HeadTwistTakesItsParamsFromTheConfig) {
  const auto p = Load(VL_TF_PLUGIN_head_twist, "head_twist",
                      "{joint: neck_pan, amplitude_rad: 0.4, correction_gain: 0}", kJointState,
                      "joint_state", kJointCommands, "commands");
  vorloop::msg::JointState js;
  vorloop::msg::JointSample j;
  j.joint("neck_pan");
  j.position(0.3);
  js.joints().push_back(j);
  std::vector<uint8_t> state;
  ASSERT_TRUE(tf::EncodeCdr(js, &state));
  const std::span<const uint8_t> in[] = {state};
  ASSERT_TRUE(p->Step(11, 5, 0, in)) << p->last_error();
  EXPECT_DOUBLE_EQ(SingleVelocityCommand(*p, "neck_pan"), -0.4 * 2 * 3.141592);
}

TEST(VorPlugins, SensoryActivityMatchesTheLibrary) {
  const auto p = Load(VL_TF_PLUGIN_sensory_activity, "sensory_activity", "device: mossy",
                      kJointState, "joint_state", kDeviceRates, "rates");
  for (const HeadEye& s : kStates) {
    const std::vector<uint8_t> state = JointStateCdr(s);
    const std::span<const uint8_t> in[] = {state};
    ASSERT_TRUE(p->Step(11, 5, 0, in)) << p->last_error();
    std::array<double, tf::kNumMf> expected{};
    tf::MfRates(s.p_h, s.v_h, tf::MfParams{}, expected);
    EXPECT_EQ(Rates(*p, "mossy"), std::vector<double>(expected.begin(), expected.end()));
  }
}

TEST(VorPlugins, ErrorActivityMatchesTheLibrary) {
  const auto p = Load(VL_TF_PLUGIN_error_activity, "error_activity", "rate_max_hz: 10", kJointState,
                      "joint_state", kDeviceRates, "rates");
  tf::CfParams params;
  params.rate_max_hz = 10.0;
  for (const HeadEye& s : kStates) {
    const std::vector<uint8_t> state = JointStateCdr(s);
    const std::span<const uint8_t> in[] = {state};
    ASSERT_TRUE(p->Step(11, 5, 0, in)) << p->last_error();
    std::array<double, tf::kNumCf> expected{};
    tf::CfRates(s.p_h, s.p_e, s.v_h, s.v_e, params, expected);
    EXPECT_EQ(Rates(*p, "cf"), std::vector<double>(expected.begin(), expected.end()));
  }
}

std::vector<uint8_t> BrainOutputCdr(double r_ag, double r_an) {
  vorloop::msg::BrainOutput b;
  b.run_id(11);
  b.window(5);
  vorloop::msg::PopulationSpikes pc;  // spikes come first on the wire and must be skipped
  pc.population("pc");
  pc.pop(3);
  pc.tick({0, 4, 19});
  pc.index({7, 150, 7});
  pc.multiplicity({1, 1, 2});
  b.populations().push_back(pc);
  b.readout_names({"vn_antagonist", "other", "vn_agonist"});
  b.readout_values({r_an, -1.0, r_ag});
  std::vector<uint8_t> bytes;
  EXPECT_TRUE(tf::EncodeCdr(b, &bytes));
  return bytes;
}

TEST(VorPlugins, EyeTwistMatchesTheLibrary) {
  const auto p = Load(VL_TF_PLUGIN_eye_twist, "eye_twist", "", kBrainOutput, "brain_output",
                      kJointCommands, "commands");
  for (auto [r_ag, r_an] : std::initializer_list<std::pair<double, double>>{
           {0.0, 0.0}, {1000.0, 0.0}, {0.0, 2500.0}, {8200.0, 10.0}, {12000.0, 0.0}, {0.0, 1e6}}) {
    const std::vector<uint8_t> out = BrainOutputCdr(r_ag, r_an);
    const std::span<const uint8_t> in[] = {out};
    ASSERT_TRUE(p->Step(11, 5, 0, in)) << p->last_error();
    EXPECT_EQ(SingleVelocityCommand(*p, "eye_version"), tf::EyeCommand(r_ag, r_an, tf::EyeParams{}))
        << r_ag << " " << r_an;
  }
}

TEST(VorPlugins, MissingJointOrReadoutIsAnErrorNamingIt) {
  const auto head = Load(VL_TF_PLUGIN_error_activity, "error_activity", "eye_joint: eye_pan",
                         kJointState, "joint_state", kDeviceRates, "rates");
  const std::vector<uint8_t> state = JointStateCdr(kStates[1]);
  const std::span<const uint8_t> in[] = {state};
  EXPECT_FALSE(head->Step(11, 5, 0, in));
  EXPECT_NE(head->last_error().find("joint 'eye_pan': joint not present"), std::string::npos)
      << head->last_error();

  const auto eye = Load(VL_TF_PLUGIN_eye_twist, "eye_twist", "agonist_readout: vn_ag", kBrainOutput,
                        "brain_output", kJointCommands, "commands");
  const std::vector<uint8_t> out = BrainOutputCdr(1.0, 2.0);
  const std::span<const uint8_t> in2[] = {out};
  EXPECT_FALSE(eye->Step(11, 5, 0, in2));
  EXPECT_NE(eye->last_error().find("no read-out 'vn_ag'"), std::string::npos) << eye->last_error();
  // Truncated bytes: an error, never a crash or an out-of-bounds read.
  // Cut into the last read-out value (it is followed by 12 bytes of trailing members: steps and
  // the empty weight-statistics sequences).
  const std::span<const uint8_t> cut[] = {std::span<const uint8_t>(out).first(out.size() - 17)};
  EXPECT_FALSE(eye->Step(11, 5, 0, cut));
  EXPECT_NE(eye->last_error().find("brain_output:"), std::string::npos) << eye->last_error();
}

TEST(VorPlugins, BadParamsAreRefusedWithFileLineAndKey) {
  auto lib = std::make_shared<const PluginLibrary>(VL_TF_PLUGIN_sensory_activity);
  std::string msg;
  try {
    PluginInstance p(lib, "sensory_activity", "rate_max_hz: 600\nsigmaa: 0.1\n", "exp.yaml:30",
                     [](int32_t, std::string_view, std::string_view) {});
  } catch (const PluginError& e) {
    msg = e.what();
  }
  EXPECT_NE(msg.find("TF plugin 'sensory_activity'"), std::string::npos) << msg;
  EXPECT_NE(msg.find("exp.yaml:30:2: unknown key 'sigmaa'"), std::string::npos) << msg;
}

}  // namespace
