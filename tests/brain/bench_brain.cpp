// bench_brain: the open-loop VOR drive on the default cerebellum (configs/brain/cerebellum.yaml)
// with plasticity on (not a test). BM_OpenLoopVor/60 is the 60 s run of the performance target; /1
// is the smoke run that ctest executes with label "bench". The second argument is the thread count
// (Network::SetThreads); the reported time is wall time.
//   build*/bin/bench_brain --benchmark_filter=OpenLoopVor/60
#include <benchmark/benchmark.h>

#include <array>
#include <chrono>
#include <cstdint>
#include <cstring>
#include <span>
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
  // FNV-1a of the raster and of the final weights (48 bits, exact in a double counter): a quick
  // check that an optimisation left the results bit-identical.
  uint64_t raster_hash = 1469598103934665603ULL, weight_hash = 1469598103934665603ULL;
  // And of the membrane potentials and conductances of all LIF neurons at every window end.
  uint64_t state_hash = 1469598103934665603ULL;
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
      for (int p = 0; p < net.num_populations(); ++p) {
        const Population& pop = net.population(p);
        if (!IsLif(pop.model())) continue;
        for (std::span<const double> field :
             {pop.v_mV(), pop.g_nS(Channel::kEx), pop.g_nS(Channel::kIn)}) {
          for (double x : field) {
            uint64_t bits;
            std::memcpy(&bits, &x, sizeof(bits));
            state_hash = (state_hash ^ bits) * 1099511628211ULL;
          }
        }
      }
      for (const SpikeRecord& r : net.window_spikes()) {
        const uint64_t words[3] = {r.tick, r.index, (uint64_t{r.pop} << 16) | r.multiplicity};
        for (uint64_t x : words) raster_hash = (raster_hash ^ x) * 1099511628211ULL;
      }
    }
    state.PauseTiming();
    events = net.synaptic_events();
    for (int j = 0; j < net.num_projections(); ++j) {
      for (double w : net.weights(j)) {
        uint64_t bits;
        std::memcpy(&bits, &w, sizeof(bits));
        weight_hash = (weight_hash ^ bits) * 1099511628211ULL;
      }
    }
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
  state.counters["raster_hash"] = static_cast<double>(raster_hash >> 16);
  state.counters["weight_hash"] = static_cast<double>(weight_hash >> 16);
  state.counters["state_hash"] = static_cast<double>(state_hash >> 16);
  const char* names[6] = {"MF_Hz", "GoC_Hz", "GrC_Hz", "PC_Hz", "VN_Hz", "IO_Hz"};
  const double sizes[6] = {100, 100, 2000, 200, 200, 200};
  for (int p = 0; p < 6; ++p) state.counters[names[p]] = pop_spikes[p] / (sizes[p] * sim_s);
}
BENCHMARK(BM_OpenLoopVor)
    ->Args({1, 1})
    ->Args({10, 1})
    ->Args({60, 1})
    ->Args({60, 2})
    ->Unit(benchmark::kSecond)
    ->Iterations(1)
    ->UseRealTime();

}  // namespace
}  // namespace vorloop::brain

BENCHMARK_MAIN();
