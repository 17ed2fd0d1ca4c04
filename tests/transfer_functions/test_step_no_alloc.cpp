// [loop] contract: stepping the four VOR plugins through the host allocates nothing.
// This binary links the counting global operator new (tests/common/alloc_counter.h); plugins
// resolve operator new to it (the executable's definition interposes libstdc++'s), as the positive
// control checks.
#include <memory>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "tests/common/alloc_counter.h"
#include "transfer_functions/host/cdr_codec.h"
#include "transfer_functions/host/plugin_host.h"
#include "vorloop/vorloop_msgs.h"

namespace {

namespace tf = vorloop::tf;

std::vector<uint8_t> JointStateCdr() {
  vorloop::msg::JointState js;
  for (const char* name : {"neck_yaw", "eye_left_pan", "eye_right_pan", "eye_version"}) {
    vorloop::msg::JointSample s;
    s.joint(name);
    s.position(0.1);
    s.velocity(-0.2);
    js.joints().push_back(s);
  }
  std::vector<uint8_t> bytes;
  EXPECT_TRUE(tf::EncodeCdr(js, &bytes));
  return bytes;
}

std::vector<uint8_t> BrainOutputCdr() {
  vorloop::msg::BrainOutput b;
  vorloop::msg::PopulationSpikes s;
  s.population("vn");
  s.tick(std::vector<uint32_t>(500, 3));
  s.index(std::vector<uint32_t>(500, 7));
  s.multiplicity(std::vector<uint16_t>(500, 1));
  b.populations().push_back(s);
  b.readout_names({"vn_agonist", "vn_antagonist"});
  b.readout_values({3000.0, 1000.0});
  std::vector<uint8_t> bytes;
  EXPECT_TRUE(tf::EncodeCdr(b, &bytes));
  return bytes;
}

long AllocationsIn100Steps(const char* file, const char* params, const tf::PortBinding& in,
                           const tf::PortBinding& out, const std::vector<uint8_t>& input) {
  auto lib = std::make_shared<const tf::PluginLibrary>(file);
  tf::PluginInstance p(lib, "under_test", params, "");
  if (in.name.empty())
    p.Bind({}, {&out, 1});
  else
    p.Bind({&in, 1}, {&out, 1});
  const std::span<const uint8_t> inputs[] = {input};
  const std::span<const std::span<const uint8_t>> step_inputs(inputs, in.name.empty() ? 0 : 1);
  EXPECT_TRUE(p.Step(1, 0, 0, step_inputs)) << p.last_error();  // warm-up outside the count
  const vorloop::test::ScopedAllocationCount counted;
  for (uint64_t k = 1; k <= 100; ++k) {
    const bool ok = p.Step(1, k, static_cast<int64_t>(k) * 10'000'000, step_inputs);
    if (!ok) ADD_FAILURE() << "step " << k << " failed";
  }
  return counted.count();
}

const tf::PortBinding kState{"joint_state", "vorloop::msg::JointState"};
const tf::PortBinding kBrain{"brain_output", "vorloop::msg::BrainOutput"};
const tf::PortBinding kCommands{"commands", "vorloop::msg::JointCommands"};
const tf::PortBinding kRates{"rates", "vorloop::msg::DeviceRates"};

TEST(StepNoAlloc, PositiveControlSeesAllocationsInsideAPlugin) {
  EXPECT_GE(AllocationsIn100Steps(VL_TF_THROWING_PLUGIN, "allocate_in_step", {},
                                  {"out", "vorloop::test::Bytes"}, {}),
            100);
}

TEST(StepNoAlloc, TheFourVorPluginsDoNotAllocate) {
  const std::vector<uint8_t> state = JointStateCdr();
  const std::vector<uint8_t> brain = BrainOutputCdr();
  EXPECT_EQ(AllocationsIn100Steps(VL_TF_PLUGIN_head_twist, "", kState, kCommands, state), 0);
  EXPECT_EQ(AllocationsIn100Steps(VL_TF_PLUGIN_sensory_activity, "", kState, kRates, state), 0);
  EXPECT_EQ(AllocationsIn100Steps(VL_TF_PLUGIN_error_activity, "", kState, kRates, state), 0);
  EXPECT_EQ(AllocationsIn100Steps(VL_TF_PLUGIN_eye_twist, "", kBrain, kCommands, brain), 0);
  EXPECT_EQ(AllocationsIn100Steps(VL_TF_EXAMPLE_PLUGIN, "", kState, kCommands, state), 0);
}

}  // namespace
