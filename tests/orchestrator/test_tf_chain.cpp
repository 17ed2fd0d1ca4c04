// The TF chain: ports bound to participants by IDL type name (or `bind`), every refusal naming the
// plugin, the port and the types; Run routing the real r-VOR plugins' messages; the TFs' states.
#include <gtest/gtest.h>

#include <map>
#include <memory>
#include <string>
#include <tuple>
#include <vector>

#include "orchestrator/tf_chain.h"
#include "tests/orchestrator/fake_link.h"
#include "transfer_functions/host/cdr_codec.h"
#include "transfer_functions/vor_tfs.h"
#include "vorloop/vorloop_msgs.h"

namespace vorloop::orchestrator {
namespace {

using testing::CallLog;
using testing::FakeLink;

constexpr const char* kJointState = "vorloop::msg::JointState";
constexpr const char* kJointCommands = "vorloop::msg::JointCommands";
constexpr const char* kBrainOutput = "vorloop::msg::BrainOutput";
constexpr const char* kBrainInput = "vorloop::msg::BrainInput";
constexpr const char* kDeviceRates = "vorloop::msg::DeviceRates";

void QuietLog(int32_t, std::string_view, std::string_view) {}

PluginSpec Plugin(const std::string& name, const char* library, std::string params = "",
                  std::map<std::string, std::string> bind = {}) {
  return {name, library, std::move(params), "exp.yaml:" + name, std::move(bind)};
}

/// The four r-VOR plugins as configs/experiments/rvor.yaml lists them.
std::vector<PluginSpec> VorPlugins() {
  return {Plugin("head_twist", VL_TF_PLUGIN_head_twist),
          Plugin("sensory_activity", VL_TF_PLUGIN_sensory_activity, "{device: mf}"),
          Plugin("error_activity", VL_TF_PLUGIN_error_activity, "{device: cf}"),
          Plugin("eye_twist", VL_TF_PLUGIN_eye_twist,
                 "{agonist_readout: r_ag, antagonist_readout: r_an}")};
}

struct Participants {
  std::shared_ptr<CallLog> log = std::make_shared<CallLog>();
  std::vector<std::unique_ptr<FakeLink>> owned;
  std::vector<Link*> links;
  FakeLink* Add(const std::string& name, FakeLink::Ports ports) {
    owned.push_back(std::make_unique<FakeLink>(name, "test", log, std::move(ports)));
    links.push_back(owned.back().get());
    return owned.back().get();
  }
  FakeLink* Body(const std::string& name = "body") {
    return Add(name, {kJointState, kJointCommands, {kJointCommands}});
  }
  FakeLink* Brain(const std::string& name = "brain") {
    return Add(name, {kBrainOutput, kBrainInput, {kDeviceRates}});
  }
  FakeLink* Bytes(const std::string& name) { return Add(name, {}); }
};

/// The message of a TfChain constructor's refusal ("" if it did not throw).
std::string Refusal(const std::vector<PluginSpec>& plugins, const std::vector<Link*>& links) {
  try {
    TfChain chain(plugins, links, QuietLog);
  } catch (const tf::PluginError& e) {
    return e.what();
  }
  return "";
}

#define EXPECT_HAS(text, part)                               \
  EXPECT_NE(std::string(text).find(part), std::string::npos) \
      << "missing '" << (part) << "' in: " << (text)

TEST(TfChain, BindsEveryPortByTypeToTheOneParticipantThatPublishesOrReadsIt) {
  Participants p;
  p.Brain();
  p.Body();
  TfChain chain(VorPlugins(), p.links, QuietLog);
  EXPECT_EQ(chain.size(), 4u);
  EXPECT_EQ(chain.names(), (std::vector<std::string>{"head_twist", "sensory_activity",
                                                     "error_activity", "eye_twist"}));
  EXPECT_EQ(
      chain.DescribeBindings(),
      (std::vector<std::string>{"head_twist.joint_state <- body (vorloop::msg::JointState)",
                                "head_twist.commands -> body (vorloop::msg::JointCommands)",
                                "sensory_activity.joint_state <- body (vorloop::msg::JointState)",
                                "sensory_activity.rates -> brain (vorloop::msg::DeviceRates)",
                                "error_activity.joint_state <- body (vorloop::msg::JointState)",
                                "error_activity.rates -> brain (vorloop::msg::DeviceRates)",
                                "eye_twist.brain_output <- brain (vorloop::msg::BrainOutput)",
                                "eye_twist.commands -> body (vorloop::msg::JointCommands)"}));
  const std::vector<std::string> described = chain.Describe();
  ASSERT_EQ(described.size(), 4u);
  EXPECT_EQ(described[0].rfind("head_twist (", 0), 0u) << described[0];
}

TEST(TfChain, RunRoutesTheRealVorPluginsMessagesIntoTheNextInputs) {
  Participants p;
  FakeLink* brain = p.Brain();
  FakeLink* body = p.Body();
  msg::JointState js;
  js.window(4);
  using Sample = std::tuple<const char*, double, double>;
  for (const auto& [joint, q, v] :
       {Sample{"neck_yaw", 0.1, 0.5}, Sample{"eye_version", -0.05, -0.4}}) {
    msg::JointSample s;
    s.joint(joint);
    s.position(q);
    s.velocity(v);
    js.joints().push_back(s);
  }
  msg::BrainOutput bo;
  bo.window(4);
  bo.readout_names({"r_ag", "r_an"});
  bo.readout_values({30.0, 10.0});
  std::vector<uint8_t> cdr;
  ASSERT_TRUE(tf::EncodeCdr(js, &cdr));
  body->SetFixedOutput(cdr);
  ASSERT_TRUE(tf::EncodeCdr(bo, &cdr));
  brain->SetFixedOutput(cdr);

  TfChain chain(VorPlugins(), p.links, QuietLog);
  ASSERT_TRUE(chain.Run(1, 4, 40'000'000)) << chain.error();
  // Each output is encoded once per Run, however many ports read it.
  EXPECT_EQ(p.log->With("tf:encode body").size(), 1u);
  EXPECT_EQ(p.log->With("tf:encode brain").size(), 1u);

  ASSERT_EQ(body->input().size(), 2u);  // head_twist's and eye_twist's commands, in plugin order
  double head_cmd = 0, eye_cmd = 0;
  for (const auto& [type, bytes] : body->input()) {
    EXPECT_EQ(type, kJointCommands);
    msg::JointCommands c;
    ASSERT_TRUE(tf::DecodeCdr(bytes, &c));
    ASSERT_EQ(c.commands().size(), 1u);
    EXPECT_EQ(c.commands()[0].mode(), msg::JOINT_VELOCITY);
    (c.commands()[0].joint() == "neck_yaw" ? head_cmd : eye_cmd) = c.commands()[0].value();
  }
  EXPECT_DOUBLE_EQ(head_cmd, tf::HeadTwistCommand(0.04, 0.1, tf::HeadTwistParams{}));
  EXPECT_DOUBLE_EQ(eye_cmd, tf::EyeCommand(30.0, 10.0, tf::EyeParams{}));

  ASSERT_EQ(brain->input().size(), 2u);
  std::vector<std::string> devices;
  for (const auto& [type, bytes] : brain->input()) {
    EXPECT_EQ(type, kDeviceRates);
    msg::DeviceRates r;
    ASSERT_TRUE(tf::DecodeCdr(bytes, &r));
    devices.push_back(r.device() + ":" + std::to_string(r.rates_hz().size()));
  }
  EXPECT_EQ(devices, (std::vector<std::string>{"mf:100", "cf:200"}));
}

TEST(TfChain, RefusesAPortTypeNoParticipantHasNamingPluginPortAndTypes) {
  Participants p;
  p.Brain();
  const std::string m = Refusal({Plugin("head_twist", VL_TF_PLUGIN_head_twist)}, p.links);
  EXPECT_HAS(m, "exp.yaml:head_twist");
  EXPECT_HAS(m, "plugin 'head_twist'");
  EXPECT_HAS(m, "input port 'joint_state'");
  EXPECT_HAS(m, "(vorloop::msg::JointState)");
  EXPECT_HAS(m, "no participant publishes this type");
  EXPECT_HAS(m, "brain publishes vorloop::msg::BrainOutput and reads vorloop::msg::BrainInput");

  // An output port no participant reads.
  Participants q;
  q.Body();
  const std::string o =
      Refusal({Plugin("sensory_activity", VL_TF_PLUGIN_sensory_activity)}, q.links);
  EXPECT_HAS(o, "plugin 'sensory_activity'");
  EXPECT_HAS(o, "output port 'rates'");
  EXPECT_HAS(o, "(vorloop::msg::DeviceRates)");
  EXPECT_HAS(o, "no participant reads this type");
}

TEST(TfChain, RefusesTwoCandidatesUnlessBindChooses) {
  Participants p;
  p.Body("left");
  p.Body("right");
  const std::string m = Refusal({Plugin("head_twist", VL_TF_PLUGIN_head_twist)}, p.links);
  EXPECT_HAS(m, "plugin 'head_twist'");
  EXPECT_HAS(m, "input port 'joint_state'");
  EXPECT_HAS(m, "several participants could bind (left, right)");
  EXPECT_HAS(m, "bind: {joint_state: NAME}");

  // Binding only the input leaves the output ambiguous.
  const std::string o = Refusal(
      {Plugin("head_twist", VL_TF_PLUGIN_head_twist, "", {{"joint_state", "left"}})}, p.links);
  EXPECT_HAS(o, "output port 'commands'");
  EXPECT_HAS(o, "several participants could bind (left, right)");

  TfChain chain({Plugin("head_twist", VL_TF_PLUGIN_head_twist, "",
                        {{"joint_state", "left"}, {"commands", "right"}})},
                p.links, QuietLog);
  EXPECT_EQ(chain.DescribeBindings(),
            (std::vector<std::string>{"head_twist.joint_state <- left (vorloop::msg::JointState)",
                                      "head_twist.commands -> right "
                                      "(vorloop::msg::JointCommands)"}));
}

TEST(TfChain, RefusesABindToAParticipantThatDoesNotReadOrPublishTheType) {
  Participants p;
  p.Brain();
  p.Body();
  const std::string m = Refusal(
      {Plugin("head_twist", VL_TF_PLUGIN_head_twist, "", {{"commands", "brain"}})}, p.links);
  EXPECT_HAS(m, "plugin 'head_twist'");
  EXPECT_HAS(m, "output port 'commands' (vorloop::msg::JointCommands)");
  EXPECT_HAS(m, "bind names participant 'brain', which does not read that type");
  EXPECT_HAS(m, "participants that do: body");

  const std::string i = Refusal(
      {Plugin("head_twist", VL_TF_PLUGIN_head_twist, "", {{"joint_state", "brain"}})}, p.links);
  EXPECT_HAS(i, "input port 'joint_state'");
  EXPECT_HAS(i, "which does not publish that type");

  const std::string n = Refusal(
      {Plugin("head_twist", VL_TF_PLUGIN_head_twist, "", {{"joint_state", "nobody"}})}, p.links);
  EXPECT_HAS(n, "bind names participant 'nobody'");
}

// A bind entry for a port the plugin does not have (a typo) is refused, not ignored (the port it
// was meant for would silently bind by type instead).
TEST(TfChain, RefusesABindForAPortThePluginDoesNotHave) {
  Participants p;
  p.Body();
  const std::string m = Refusal(
      {Plugin("head_twist", VL_TF_PLUGIN_head_twist, "", {{"joint_stat", "body"}})}, p.links);
  EXPECT_HAS(m, "plugin 'head_twist'");
  EXPECT_HAS(m, "'joint_stat'");
}

TEST(TfChain, SaveStatesRefusesAV1PluginWithoutExtensionsNamingIt) {
  Participants p;
  p.Bytes("a");
  p.Brain();
  p.Body();
  std::vector<PluginSpec> plugins = VorPlugins();  // stateless: they are fine
  plugins.push_back(Plugin("echo", VL_TF_C_ECHO_PLUGIN));
  plugins.push_back(Plugin("acc", VL_TF_C_ACCUMULATOR_PLUGIN, "", {{"in", "a"}, {"out", "a"}}));
  TfChain chain(plugins, p.links, QuietLog);
  try {
    static_cast<void>(chain.SaveStates());
    FAIL() << "SaveStates accepted a plugin with unknown state";
  } catch (const std::runtime_error& e) {
    const std::string m = e.what();
    EXPECT_HAS(m, "plugin 'echo'");
    EXPECT_HAS(m, "org.vorloop.test.c_echo");
    EXPECT_HAS(m, "cannot be checkpointed");
    for (const char* fine : {"head_twist", "eye_twist", "'acc'"})
      EXPECT_EQ(m.find(fine), std::string::npos) << fine << " named in: " << m;
  }
}

TEST(TfChain, SavesAndLoadsStatesSoThatARestoredChainContinuesIdentically) {
  Participants p1, p2;
  FakeLink* a1 = p1.Bytes("a");
  FakeLink* a2 = p2.Bytes("a");
  FakeLink* body1 = p1.Body();
  FakeLink* body2 = p2.Body();
  // head_twist (stateless) reads a JointState; acc folds every input into a running hash.
  msg::JointState js;
  msg::JointSample s;
  s.joint("neck_yaw");
  js.joints().push_back(s);
  std::vector<uint8_t> cdr;
  ASSERT_TRUE(tf::EncodeCdr(js, &cdr));
  body1->SetFixedOutput(cdr);
  body2->SetFixedOutput(cdr);
  const std::vector<PluginSpec> plugins = {Plugin("head_twist", VL_TF_PLUGIN_head_twist),
                                           Plugin("acc", VL_TF_C_ACCUMULATOR_PLUGIN)};
  TfChain c1(plugins, p1.links, QuietLog), c2(plugins, p2.links, QuietLog);
  const auto window_output = [](uint64_t k) { return testing::U64Bytes(1000 + 7 * k); };
  for (uint64_t k = 0; k < 3; ++k) {
    a1->SetFixedOutput(window_output(k));
    ASSERT_TRUE(c1.Run(1, k, static_cast<int64_t>(k) * 10'000'000)) << c1.error();
  }
  const std::vector<std::vector<uint8_t>> states = c1.SaveStates();
  ASSERT_EQ(states.size(), 2u);
  EXPECT_TRUE(states[0].empty()) << "head_twist is stateless";
  EXPECT_FALSE(states[1].empty());
  c2.LoadStates(states);
  for (uint64_t k = 3; k < 6; ++k) {
    a1->SetFixedOutput(window_output(k));
    a2->SetFixedOutput(window_output(k));
    ASSERT_TRUE(c1.Run(1, k, static_cast<int64_t>(k) * 10'000'000)) << c1.error();
    ASSERT_TRUE(c2.Run(1, k, static_cast<int64_t>(k) * 10'000'000)) << c2.error();
    ASSERT_EQ(a1->input().size(), 1u);
    EXPECT_EQ(a1->input(), a2->input()) << "window " << k;
  }
  // Without the state, a fresh chain would differ.
  Participants p3;
  FakeLink* a3 = p3.Bytes("a");
  p3.Body()->SetFixedOutput(cdr);
  TfChain c3(plugins, p3.links, QuietLog);
  a3->SetFixedOutput(window_output(5));
  ASSERT_TRUE(c3.Run(1, 5, 50'000'000)) << c3.error();
  EXPECT_NE(a3->input(), a1->input());
}

TEST(TfChain, LoadStatesRefusesAnotherPluginCountAndStateForAStatelessPlugin) {
  Participants p;
  p.Body();
  TfChain chain({Plugin("head_twist", VL_TF_PLUGIN_head_twist)}, p.links, QuietLog);
  try {
    chain.LoadStates({{}, {}});
    FAIL() << "accepted 2 states for 1 plugin";
  } catch (const std::runtime_error& e) {
    EXPECT_HAS(e.what(), "2 TF states");
    EXPECT_HAS(e.what(), "1 plugins");
  }
  try {
    chain.LoadStates({{1, 2, 3}});
    FAIL() << "a stateless plugin accepted 3 bytes of state";
  } catch (const std::runtime_error& e) {
    EXPECT_HAS(e.what(), "head_twist");
  }
  EXPECT_NO_THROW(chain.LoadStates({{}}));
}

TEST(TfChain, RunReportsAMalformedMergeNamingThePluginAndTheParticipant) {
  Participants p;
  FakeLink* a = p.Bytes("a");
  TfChain chain({Plugin("echo", VL_TF_C_ECHO_PLUGIN)}, p.links, QuietLog);
  a->FailMerge(true);
  EXPECT_FALSE(chain.Run(1, 9, 90'000'000));
  EXPECT_HAS(chain.error(), "window 9");
  EXPECT_HAS(chain.error(), "plugin 'echo'");
  EXPECT_HAS(chain.error(), "participant 'a'");
  EXPECT_HAS(chain.error(), "injected merge failure");
}

}  // namespace
}  // namespace vorloop::orchestrator
