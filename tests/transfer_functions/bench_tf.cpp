// Cost of the transfer functions per window: the pure math, and a full host Step of each plugin
// (CDR decode in place + math + CDR encode into the host buffer). Not a test (label "bench").
#include <array>
#include <memory>
#include <vector>

#include <benchmark/benchmark.h>

#include "transfer_functions/host/cdr_codec.h"
#include "transfer_functions/host/plugin_host.h"
#include "transfer_functions/vor_tfs.h"
#include "vorloop/vorloop_msgs.h"

namespace {

namespace tf = vorloop::tf;

void BM_MfRates(benchmark::State& state) {
  std::array<double, tf::kNumMf> r{};
  double p = 0.1;
  for (auto _ : state) {
    tf::MfRates(p, -2.0 * p, tf::MfParams{}, r);
    benchmark::DoNotOptimize(r.data());
    p = -p;
  }
}
BENCHMARK(BM_MfRates);

void BM_CfRates(benchmark::State& state) {
  std::array<double, tf::kNumCf> r{};
  double e = 0.3;
  for (auto _ : state) {
    tf::CfRates(e, 0.0, 0.1, 0.0, tf::CfParams{}, r);
    benchmark::DoNotOptimize(r.data());
    e = -e;
  }
}
BENCHMARK(BM_CfRates);

std::vector<uint8_t> JointStateCdr() {
  vorloop::msg::JointState js;
  for (const char* name :
       {"neck_yaw", "neck_pitch", "eye_left_pan", "eye_right_pan", "eye_version"}) {
    vorloop::msg::JointSample s;
    s.joint(name);
    s.position(0.1);
    s.velocity(-0.2);
    js.joints().push_back(s);
  }
  std::vector<uint8_t> bytes;
  tf::EncodeCdr(js, &bytes);
  return bytes;
}

std::vector<uint8_t> BrainOutputCdr(int spikes) {  // a window's spikes precede the read-outs
  vorloop::msg::BrainOutput b;
  vorloop::msg::PopulationSpikes s;
  s.population("vn");
  s.tick(std::vector<uint32_t>(spikes, 3));
  s.index(std::vector<uint32_t>(spikes, 7));
  s.multiplicity(std::vector<uint16_t>(spikes, 1));
  b.populations().push_back(s);
  b.readout_names({"vn_agonist", "vn_antagonist"});
  b.readout_values({3000.0, 1000.0});
  std::vector<uint8_t> bytes;
  tf::EncodeCdr(b, &bytes);
  return bytes;
}

void StepPlugin(benchmark::State& state, const char* file, const char* in_port, const char* in_type,
                const char* out_port, const char* out_type, const std::vector<uint8_t>& input) {
  auto lib = std::make_shared<const tf::PluginLibrary>(file);
  tf::PluginInstance p(lib, "bench", "", "");
  const tf::PortBinding in{in_port, in_type};
  const tf::PortBinding out{out_port, out_type};
  p.Bind({&in, 1}, {&out, 1});
  const std::span<const uint8_t> inputs[] = {input};
  uint64_t k = 0;
  for (auto _ : state) {
    if (!p.Step(1, k, static_cast<int64_t>(k) * 10'000'000, inputs))
      state.SkipWithError("step failed");
    ++k;
  }
}

void BM_StepHeadTwist(benchmark::State& s) {
  StepPlugin(s, VL_TF_PLUGIN_head_twist, "joint_state", "vorloop::msg::JointState", "commands",
             "vorloop::msg::JointCommands", JointStateCdr());
}
void BM_StepSensoryActivity(benchmark::State& s) {
  StepPlugin(s, VL_TF_PLUGIN_sensory_activity, "joint_state", "vorloop::msg::JointState", "rates",
             "vorloop::msg::DeviceRates", JointStateCdr());
}
void BM_StepErrorActivity(benchmark::State& s) {
  StepPlugin(s, VL_TF_PLUGIN_error_activity, "joint_state", "vorloop::msg::JointState", "rates",
             "vorloop::msg::DeviceRates", JointStateCdr());
}
void BM_StepEyeTwist(benchmark::State& s) {
  StepPlugin(s, VL_TF_PLUGIN_eye_twist, "brain_output", "vorloop::msg::BrainOutput", "commands",
             "vorloop::msg::JointCommands", BrainOutputCdr(static_cast<int>(s.range(0))));
}
BENCHMARK(BM_StepHeadTwist);
BENCHMARK(BM_StepSensoryActivity);
BENCHMARK(BM_StepErrorActivity);
BENCHMARK(BM_StepEyeTwist)->Arg(0)->Arg(2000);

}  // namespace

BENCHMARK_MAIN();
