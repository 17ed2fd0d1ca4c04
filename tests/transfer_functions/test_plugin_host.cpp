// The plugin host against real plugins: the example plugin, a plugin written in C (against the
// 1.0 header, see CMakeLists.txt), and plugins that break the contract (wrong ABI version, wrong
// port type, failing or throwing step).
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "transfer_functions/host/cdr_codec.h"
#include "transfer_functions/host/plugin_host.h"
#include "vorloop/vorloop_msgs.h"

namespace {

using vorloop::tf::PluginError;
using vorloop::tf::PluginInstance;
using vorloop::tf::PluginLibrary;
using vorloop::tf::PortBinding;
using vorloop::tf::PortDirection;

constexpr const char* kJointState = "vorloop::msg::JointState";
constexpr const char* kJointCommands = "vorloop::msg::JointCommands";
constexpr const char* kBytes = "vorloop::test::Bytes";

std::string ErrorOf(auto&& fn) {
  try {
    fn();
  } catch (const PluginError& e) {
    return e.what();
  }
  return "<no error>";
}

std::vector<uint8_t> JointStateCdr(double head_v_rad_s) {
  vorloop::msg::JointState js;
  js.run_id(7);
  js.window(3);
  vorloop::msg::JointSample s;
  s.joint("neck_yaw");
  s.position(0.25);
  s.velocity(head_v_rad_s);
  js.joints().push_back(s);
  s.joint("eye_version");
  s.position(0.0);
  s.velocity(0.0);
  js.joints().push_back(s);
  std::vector<uint8_t> bytes;
  EXPECT_TRUE(vorloop::tf::EncodeCdr(js, &bytes));
  return bytes;
}

struct Logged {
  std::vector<std::string> messages;
  vorloop::tf::LogSink Sink() {
    return [this](int32_t, std::string_view plugin, std::string_view msg) {
      messages.push_back(std::string(plugin) + ": " + std::string(msg));
    };
  }
};

TEST(PluginHost, LoadsTheExamplePluginAndStepsIt) {
  auto lib = std::make_shared<const PluginLibrary>(VL_TF_EXAMPLE_PLUGIN);
  EXPECT_EQ(lib->id(), "org.vorloop.examples.velocity_reflex");
  PluginInstance tf(lib, "reflex", "gain: 0.5\ntarget: eye_version\n", "test.yaml:1");
  ASSERT_EQ(tf.ports().size(), 2u);
  EXPECT_EQ(tf.ports()[0].name, "joint_state");
  EXPECT_EQ(tf.ports()[0].type_name, kJointState);
  EXPECT_EQ(tf.ports()[1].direction, PortDirection::kOutput);
  const PortBinding in[] = {{"joint_state", kJointState}};
  const PortBinding out[] = {{"commands", kJointCommands}};
  tf.Bind(in, out);

  const std::vector<uint8_t> state = JointStateCdr(-4.0);
  const std::span<const uint8_t> inputs[] = {state};
  ASSERT_TRUE(tf.Step(7, 3, 30'000'000, inputs)) << tf.last_error();
  vorloop::msg::JointCommands cmds;
  ASSERT_TRUE(vorloop::tf::DecodeCdr(tf.Output(0), &cmds));
  EXPECT_EQ(cmds.run_id(), 7u);
  EXPECT_EQ(cmds.window(), 3u);
  ASSERT_EQ(cmds.commands().size(), 1u);
  EXPECT_EQ(cmds.commands()[0].joint(), "eye_version");
  EXPECT_EQ(cmds.commands()[0].mode(), vorloop::msg::JOINT_VELOCITY);
  EXPECT_DOUBLE_EQ(cmds.commands()[0].value(), 2.0);
}

TEST(PluginHost, LoadsAPluginWrittenInC) {
  auto lib = std::make_shared<const PluginLibrary>(VL_TF_C_ECHO_PLUGIN, "org.vorloop.test.c_echo");
  PluginInstance tf(lib, "echo", "", "");
  const PortBinding in[] = {{"in", kBytes}};
  const PortBinding out[] = {{"out", kBytes}};
  tf.Bind(in, out);
  const std::vector<uint8_t> bytes = {1, 2, 3, 4, 5};
  const std::span<const uint8_t> inputs[] = {bytes};
  ASSERT_TRUE(tf.Step(1, 0, 0, inputs)) << tf.last_error();
  EXPECT_EQ(std::vector<uint8_t>(tf.Output(0).begin(), tf.Output(0).end()), bytes);
}

TEST(PluginHost, TheSameFileLoadsTwiceIndependently) {
  auto a = std::make_shared<const PluginLibrary>(VL_TF_C_ECHO_PLUGIN);
  auto b = std::make_shared<const PluginLibrary>(VL_TF_C_ECHO_PLUGIN);
  EXPECT_NE(a->table().create, b->table().create);  // two private copies, two mappings
}

TEST(PluginHost, AFileReplacedByRenameLoadsTheNewCodeWhileTheOldStaysLoaded) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::path(::testing::TempDir()) / "tf_hot_swap";
  fs::create_directories(dir);
  const fs::path live = dir / "libvl_tf_live.so";
  fs::copy_file(VL_TF_C_ECHO_PLUGIN, live, fs::copy_options::overwrite_existing);
  const PluginLibrary v1(live);
  fs::copy_file(VL_TF_THROWING_PLUGIN, dir / "next.so", fs::copy_options::overwrite_existing);
  fs::rename(dir / "next.so", live);  // how a new build is installed: never cp over a loaded file
  const PluginLibrary v2(live);
  EXPECT_EQ(v1.id(), "org.vorloop.test.c_echo");
  EXPECT_EQ(v2.id(), "org.vorloop.test.throwing");
  fs::remove_all(dir);
}

TEST(PluginHost, RefusesAWrongAbiVersion) {
  const std::string msg = ErrorOf([] { PluginLibrary lib(VL_TF_C_BAD_ABI_PLUGIN); });
  EXPECT_NE(msg.find("org.vorloop.test.c_echo"), std::string::npos) << msg;
  EXPECT_NE(msg.find("ABI version 99.0"), std::string::npos) << msg;
  EXPECT_NE(msg.find("implements version 1.1 (it accepts 1.x)"), std::string::npos) << msg;
  EXPECT_NE(msg.find("c_echo_bad_abi"), std::string::npos) << msg;  // the file
}

TEST(PluginHost, RefusesAnUnexpectedId) {
  const std::string msg = ErrorOf([] { PluginLibrary lib(VL_TF_C_ECHO_PLUGIN, "org.other.tf"); });
  EXPECT_NE(msg.find("'org.vorloop.test.c_echo', expected 'org.other.tf'"), std::string::npos)
      << msg;
}

TEST(PluginHost, RefusesFilesThatAreNotPlugins) {
  EXPECT_NE(ErrorOf([] { PluginLibrary lib("/nonexistent/libvl_tf_x.so"); }).find("no such file"),
            std::string::npos);
  const std::string text = ::testing::TempDir() + "/not_a_plugin.so";
  std::ofstream(text) << "hello";
  EXPECT_NE(ErrorOf([&] { PluginLibrary lib(text); }).find("dlopen failed"), std::string::npos);
  // A real shared library without the entry symbol.
  const std::string msg = ErrorOf([] { PluginLibrary lib(VL_TF_NO_ENTRY_LIBRARY); });
  EXPECT_NE(msg.find("does not export 'vl_tf_entry'"), std::string::npos) << msg;
}

TEST(PluginHost, RefusesAWrongPortTypeNamingPluginPortAndBothTypes) {
  auto lib = std::make_shared<const PluginLibrary>(VL_TF_EXAMPLE_PLUGIN);
  PluginInstance tf(lib, "reflex", "", "");
  const PortBinding in[] = {{"joint_state", "vorloop::msg::BrainOutput"}};
  const PortBinding out[] = {{"commands", kJointCommands}};
  const std::string msg = ErrorOf([&] { tf.Bind(in, out); });
  EXPECT_NE(msg.find("TF plugin 'reflex'"), std::string::npos) << msg;
  EXPECT_NE(msg.find("org.vorloop.examples.velocity_reflex"), std::string::npos) << msg;
  EXPECT_NE(msg.find("port 'joint_state'"), std::string::npos) << msg;
  EXPECT_NE(msg.find("type 'vorloop::msg::JointState'"), std::string::npos) << msg;
  EXPECT_NE(msg.find("type 'vorloop::msg::BrainOutput'"), std::string::npos) << msg;
}

TEST(PluginHost, RefusesUnknownMissingAndMisdirectedPorts) {
  auto lib = std::make_shared<const PluginLibrary>(VL_TF_EXAMPLE_PLUGIN);
  PluginInstance tf(lib, "reflex", "", "");
  const PortBinding state[] = {{"joint_state", kJointState}};
  const PortBinding cmds[] = {{"commands", kJointCommands}};
  const PortBinding typo[] = {{"joint_sate", kJointState}};
  std::string msg = ErrorOf([&] { tf.Bind(typo, cmds); });
  EXPECT_NE(
      msg.find("no input port 'joint_sate'; its inputs: 'joint_state' (vorloop::msg::JointState)"),
      std::string::npos)
      << msg;
  msg = ErrorOf([&] { tf.Bind(state, {}); });
  EXPECT_NE(msg.find("output port 'commands' (vorloop::msg::JointCommands) is not bound"),
            std::string::npos)
      << msg;
  msg = ErrorOf([&] { tf.Bind(cmds, state); });
  EXPECT_NE(msg.find("port 'commands' is an output, but the host binds it as an input"),
            std::string::npos)
      << msg;
  // Unbound: stepping is refused, not undefined.
  const std::span<const uint8_t> none[1] = {};
  EXPECT_FALSE(tf.Step(1, 0, 0, none));
  EXPECT_NE(tf.last_error().find("Bind was not called"), std::string::npos) << tf.last_error();
}

TEST(PluginHost, AStepErrorIsReportedByPluginNameWindowAndCause) {
  Logged logged;
  auto lib = std::make_shared<const PluginLibrary>(VL_TF_C_FAIL_PLUGIN);
  PluginInstance tf(lib, "flaky_sensor", "", "", logged.Sink());
  const PortBinding in[] = {{"in", kBytes}};
  const PortBinding out[] = {{"out", kBytes}};
  tf.Bind(in, out);
  const std::vector<uint8_t> bytes = {9};
  const std::span<const uint8_t> inputs[] = {bytes};
  EXPECT_TRUE(tf.Step(1, 0, 0, inputs)) << tf.last_error();
  EXPECT_TRUE(tf.Step(1, 1, 10'000'000, inputs)) << tf.last_error();
  ASSERT_FALSE(tf.Step(1, 2, 20'000'000, inputs));
  const std::string& msg = tf.last_error();
  EXPECT_NE(msg.find("TF plugin 'flaky_sensor'"), std::string::npos) << msg;
  EXPECT_NE(msg.find("window 2"), std::string::npos) << msg;
  EXPECT_NE(msg.find("VL_TF_ERROR"), std::string::npos) << msg;
  EXPECT_NE(msg.find("sensor value out of range in window 2"), std::string::npos) << msg;
  ASSERT_EQ(logged.messages.size(), 1u);
  EXPECT_EQ(logged.messages[0], "flaky_sensor: c_echo: sensor value out of range in window 2");
}

TEST(PluginHost, AThrowingStepBecomesAnErrorWithTheExceptionMessage) {
  auto lib = std::make_shared<const PluginLibrary>(VL_TF_THROWING_PLUGIN);
  PluginInstance tf(lib, "thrower", "", "", [](int32_t, std::string_view, std::string_view) {});
  const PortBinding out[] = {{"out", kBytes}};
  tf.Bind({}, out);
  ASSERT_TRUE(tf.Step(1, 0, 0, {})) << tf.last_error();
  EXPECT_EQ(tf.Output(0)[0], 42);
  ASSERT_FALSE(tf.Step(1, 1, 0, {}));
  EXPECT_NE(tf.last_error().find("TF plugin 'thrower'"), std::string::npos) << tf.last_error();
  EXPECT_NE(tf.last_error().find("step threw: model diverged"), std::string::npos)
      << tf.last_error();
}

TEST(PluginHost, ACreateFailureNamesThePluginAndTheCause) {
  auto thrower = std::make_shared<const PluginLibrary>(VL_TF_THROWING_PLUGIN);
  std::string msg = ErrorOf([&] {
    PluginInstance tf(thrower, "thrower", "throw_in_create: 1", "exp.yaml:12",
                      [](int32_t, std::string_view, std::string_view) {});
  });
  EXPECT_NE(msg.find("TF plugin 'thrower'"), std::string::npos) << msg;
  EXPECT_NE(msg.find("create failed"), std::string::npos) << msg;
  EXPECT_NE(msg.find("exp.yaml:12: throw_in_create was asked for"), std::string::npos) << msg;
  auto echo = std::make_shared<const PluginLibrary>(VL_TF_C_ECHO_PLUGIN);
  msg = ErrorOf([&] {
    PluginInstance tf(echo, "echo", "refuse", "",
                      [](int32_t, std::string_view, std::string_view) {});
  });
  EXPECT_NE(msg.find("c_echo: parameter 'refuse' given"), std::string::npos) << msg;
}

TEST(PluginHost, AnOversizedInputIsAnErrorNotACrash) {
  auto lib = std::make_shared<const PluginLibrary>(VL_TF_C_ECHO_PLUGIN);
  PluginInstance tf(lib, "echo", "", "", [](int32_t, std::string_view, std::string_view) {});
  const PortBinding in[] = {{"in", kBytes}};
  const PortBinding out[] = {{"out", kBytes}};
  tf.Bind(in, out);
  const std::vector<uint8_t> big(1000, 1);
  const std::span<const uint8_t> inputs[] = {big};
  EXPECT_FALSE(tf.Step(1, 0, 0, inputs));
  EXPECT_NE(tf.last_error().find("input larger than the output buffer"), std::string::npos);
}

}  // namespace
