// bench_brain: the open-loop VOR drive on the spec-default cerebellum with plasticity on (not a
// test). BM_OpenLoopVor/60 is the 60 s run of the performance target; /1 is the smoke run that
// ctest executes with label "bench". The second argument is the thread count (Network::SetThreads);
// the reported time is wall time.
//   build*/bin/bench_brain --benchmark_filter=OpenLoopVor/60
#include <benchmark/benchmark.h>

#include <array>
#include <chrono>
#include <string>

#include "brain_server/network.h"
#include "brain_server/network_spec.h"
#include "brain_server/offline.h"

namespace vorloop::brain {
namespace {

void BM_OpenLoopVor(benchmark::State& state) {
  const NetworkSpec spec =
      LoadNetworkSpec(std::string(VL_SOURCE_DIR) + "/configs/brain/cerebellum.yaml");
  const int64_t windows = state.range(0) * 100;
  const double window_ms = spec.h_ms * spec.steps_per_window;
  int64_t events = 0, steps = 0, spikes = 0;
  std::array<int64_t, 6> pop_spikes{};
  for (auto _ : state) {
    state.PauseTiming();
    Network net(spec);
    net.SetThreads(static_cast<int>(state.range(1)));
    const int mf = net.FindPoisson("mf");
    const int cf = net.FindPoisson("cf");
    std::array<double, 100> mf_hz{};
    std::array<double, 200> cf_hz{};
    state.ResumeTiming();
    for (int64_t w = 0; w < windows; ++w) {
      if (!OpenLoopVorRates(w, window_ms, mf_hz, cf_hz)) {
        state.SkipWithError("no transfer-function library in this build");
        return;
      }
      net.SetPoissonRates(mf, mf_hz);
      net.SetPoissonRates(cf, cf_hz);
      net.AdvanceWindow();
    }
    state.PauseTiming();
    events = net.synaptic_events();
    steps = net.current_step();
    spikes = 0;
    for (int p = 0; p < net.num_populations() && p < 6; ++p) {
      pop_spikes[p] = net.spike_count(p);
      spikes += net.spike_count(p);
    }
    state.ResumeTiming();
  }
  const double sim_s = static_cast<double>(windows) * window_ms * 1e-3;
  state.counters["sim_s"] = sim_s;
  state.counters["neuron_updates_per_s"] =
      benchmark::Counter(2800.0 * steps, benchmark::Counter::kIsIterationInvariantRate);
  state.counters["syn_events_per_s"] = benchmark::Counter(
      static_cast<double>(events), benchmark::Counter::kIsIterationInvariantRate);
  state.counters["spikes"] = static_cast<double>(spikes);
  const char* names[6] = {"MF_Hz", "GoC_Hz", "GrC_Hz", "PC_Hz", "VN_Hz", "IO_Hz"};
  const double sizes[6] = {100, 100, 2000, 200, 200, 200};
  for (int p = 0; p < 6; ++p) state.counters[names[p]] = pop_spikes[p] / (sizes[p] * sim_s);
}
BENCHMARK(BM_OpenLoopVor)
    ->Args({1, 1})
    ->Args({60, 1})
    ->Args({60, 2})
    ->Unit(benchmark::kSecond)
    ->Iterations(1)
    ->UseRealTime();

}  // namespace
}  // namespace vorloop::brain

BENCHMARK_MAIN();
