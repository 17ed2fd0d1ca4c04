// bench_body: cost of one 10 ms window of the VOR head (10 physics steps with servos, sampling),
// for each integrator. Not a test; `ctest -L bench` runs a short smoke of it.
#include <benchmark/benchmark.h>

#include <cmath>
#include <numbers>

#include "tests/body/body_test_util.h"

namespace vorloop::body {
namespace {

void BM_Window(benchmark::State& bench, const char* integrator) {
  const auto plant = test::MakeVorPlant(integrator);
  BodyState state = plant->MakeInitialState();
  JointState sample = plant->MakeJointState();
  const int head = plant->joint_index("neck_yaw");
  const int version = plant->joint_index("eye_version");
  JointCommand commands[2] = {{head, CommandMode::kVelocity, 0.0},
                              {version, CommandMode::kVelocity, 0.0}};
  int64_t n = 0;
  for (auto _ : bench) {
    // The head twist closed loop plus a sinusoidal eye command, as in the experiment.
    const double t_s = static_cast<double>(n++) * 0.01;
    commands[0].value = test::HeadTwist(t_s, sample.position[head]);
    commands[1].value = 5.0 * std::sin(2 * std::numbers::pi * t_s);
    plant->StepWindow(commands, 2, &state, &sample);
    benchmark::DoNotOptimize(sample.position.data());
    if (n == 600) {  // keep the trajectory in its steady 6 s range
      state = plant->MakeInitialState();
      n = 0;
    }
  }
  bench.counters["windows/s"] =
      benchmark::Counter(static_cast<double>(bench.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK_CAPTURE(BM_Window, window_fast, "semi_implicit_euler_window")
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_Window, reference_1ms, "semi_implicit_euler")->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_Window, rk_merson, "rk_merson")->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace vorloop::body

BENCHMARK_MAIN();
