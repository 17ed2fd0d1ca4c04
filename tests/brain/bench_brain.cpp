// bench_brain: the open-loop VOR drive on the default cerebellum (configs/brain/cerebellum.yaml)
// with plasticity on (not a test). BM_OpenLoopVor/60 is the 60 s run of the performance target; /1
// is the smoke run that ctest executes with label "bench". The second argument is the thread count
// (Network::SetThreads); the reported time is wall time.
//   build*/bin/bench_brain --benchmark_filter=OpenLoopVor/60
// BM_Scale runs the 10x and 100x networks (configs/brain/cerebellum_x10.yaml, _x100.yaml):
//   build*/bin/bench_brain --benchmark_filter=Scale/100
#include <benchmark/benchmark.h>

#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <ctime>
#include <fstream>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "brain_server/huge_pages.h"
#include "brain_server/network.h"
#include "brain_server/network_spec.h"
#include "brain_server/offline.h"

namespace vorloop::brain {
namespace {

double SplitBound(const Network& net, std::span<const int> owner);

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
  std::vector<double> cost_copy;  // with threads: per population, measured ns per window
  double split_bound = 0;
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
    const std::span<const double> cost = net.measured_population_ns();
    cost_copy.assign(cost.begin(), cost.end());
    split_bound = SplitBound(net, net.thread_of_population());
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
  // With threads: what the split can gain at best, and each population's share of a window.
  if (!cost_copy.empty()) {
    state.counters["split_bound"] = split_bound;
    const char* pops[6] = {"MF", "GoC", "GrC", "PC", "VN", "IO"};
    for (size_t p = 0; p < 6 && p < cost_copy.size(); ++p)
      state.counters[std::string(pops[p]) + "_us_per_window"] = cost_copy[p] * 1e-3;
  }
}
// Peak resident set size of this process so far (bytes).
double PeakRssBytes() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_maxrss) * 1024.0;
}

// CPU time of the calling thread (s): start-up on a machine shared with other jobs.
double ThreadCpuSeconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

// With a thread pool: the speed-up bound of the thread split `owner` under the network's measured
// per-population costs (total cost over the largest thread's), or 0 if none was measured.
double SplitBound(const Network& net, std::span<const int> owner) {
  const std::span<const double> cost = net.measured_population_ns();
  if (cost.empty()) return 0.0;
  std::vector<double> load(static_cast<size_t>(net.threads()), 0.0);
  double total = 0.0;
  for (size_t p = 0; p < cost.size(); ++p) {
    load[static_cast<size_t>(owner[p])] += cost[p];
    total += cost[p];
  }
  return total / *std::max_element(load.begin(), load.end());
}

// Current resident set size (bytes), from /proc/self/statm.
double RssBytes() {
  std::ifstream statm("/proc/self/statm");
  double pages_total = 0, pages_resident = 0;
  statm >> pages_total >> pages_resident;
  return pages_resident * static_cast<double>(sysconf(_SC_PAGESIZE));
}

// BM_Scale/<factor>/<threads>/<simulated ms> (0 ms: start-up only):
// configs/brain/cerebellum_x<factor>.yaml (10x or 100x the default network, fixed in-degree;
// docs/brain.md "Scale") under the open-loop VOR drive, plasticity on. MF channel m of the 100 of
// the transfer function drives MFs [m f, (m + 1) f), CF channel c drives IOs [c f, (c + 1) f). The
// timed part is the run; start-up (spec reading and network construction) is a counter, as are peak
// RSS and RSS growth per synapse over the construction. raster_hash / weight_hash check that the
// thread count does not change results. With threads: split_bound and guess_split_bound, the
// speed-up bounds of the measured split and of the first guess under the measured costs.
void BM_Scale(benchmark::State& state) {
  const int factor = static_cast<int>(state.range(0));
  const int threads = static_cast<int>(state.range(1));
  const int64_t sim_ms = state.range(2);
  const std::string config =
      std::string(VL_SOURCE_DIR) + "/configs/brain/cerebellum_x" + std::to_string(factor) + ".yaml";
  double startup_s = 0, startup_cpu_s = 0, rss_per_synapse = 0, synapses = 0, neurons = 0;
  double split_bound = 0, guess_split_bound = 0;  // the measured split and the first guess
  int64_t events = 0, steps = 0, spikes = 0;
  uint64_t raster_hash = 1469598103934665603ULL, weight_hash = 1469598103934665603ULL;
  for (auto _ : state) {
    state.PauseTiming();
    const double rss0 = RssBytes();
    const auto t0 = std::chrono::steady_clock::now();
    const double cpu0 = ThreadCpuSeconds();
    const NetworkSpec spec = LoadNetworkSpec(config);
    auto net = std::make_unique<Network>(spec);
    startup_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    startup_cpu_s = ThreadCpuSeconds() - cpu0;
    synapses = static_cast<double>(net->num_synapses());
    neurons = net->num_neurons();
    rss_per_synapse = (RssBytes() - rss0) / synapses;
    net->SetThreads(threads);
    const std::vector<int> guess_split(net->thread_of_population().begin(),
                                       net->thread_of_population().end());
    const int mf = net->FindPoisson("mf");
    const int cf = net->FindPoisson("cf");
    const double window_ms = spec.h_ms * spec.steps_per_window;
    const int64_t windows = static_cast<int64_t>(std::llround(sim_ms / window_ms));
    std::vector<double> mf_all(net->poisson(mf).rate_Hz.size());
    std::vector<double> cf_all(net->poisson(cf).rate_Hz.size());
    std::array<double, 100> mf_hz{};
    std::array<double, 200> cf_hz{};
    state.ResumeTiming();
    for (int64_t w = 0; w < windows; ++w) {
      if (!OpenLoopVorRates(w, window_ms, mf_hz, cf_hz)) {
        state.SkipWithError("no transfer-function library in this build");
        return;
      }
      for (size_t i = 0; i < mf_all.size(); ++i) mf_all[i] = mf_hz[i * 100 / mf_all.size()];
      for (size_t i = 0; i < cf_all.size(); ++i) cf_all[i] = cf_hz[i * 200 / cf_all.size()];
      net->SetPoissonRates(mf, mf_all);
      net->SetPoissonRates(cf, cf_all);
      net->AdvanceWindow();
      for (const SpikeRecord& r : net->window_spikes()) {
        const uint64_t words[3] = {r.tick, r.index, (uint64_t{r.pop} << 16) | r.multiplicity};
        for (uint64_t x : words) raster_hash = (raster_hash ^ x) * 1099511628211ULL;
      }
    }
    state.PauseTiming();
    events = net->synaptic_events();
    steps = net->current_step();
    split_bound = SplitBound(*net, net->thread_of_population());
    guess_split_bound = SplitBound(*net, guess_split);
    spikes = 0;
    for (int p = 0; p < net->num_populations(); ++p) spikes += net->spike_count(p);
    for (int j = 0; j < net->num_projections(); ++j) {
      for (double x : net->weights(j)) {
        uint64_t bits;
        std::memcpy(&bits, &x, sizeof(bits));
        weight_hash = (weight_hash ^ bits) * 1099511628211ULL;
      }
    }
    net.reset();
    state.ResumeTiming();
  }
  state.counters["sim_s"] = static_cast<double>(sim_ms) * 1e-3;
  state.counters["startup_s"] = startup_s;
  state.counters["startup_cpu_s"] = startup_cpu_s;
  state.counters["neurons"] = neurons;
  state.counters["synapses"] = synapses;
  state.counters["rss_bytes_per_synapse"] = rss_per_synapse;
  state.counters["peak_rss_MB"] = PeakRssBytes() / 1e6;
  state.counters["neuron_updates_per_s"] = benchmark::Counter(
      neurons * static_cast<double>(steps), benchmark::Counter::kIsIterationInvariantRate);
  state.counters["syn_events_per_s"] = benchmark::Counter(
      static_cast<double>(events), benchmark::Counter::kIsIterationInvariantRate);
  state.counters["spikes"] = static_cast<double>(spikes);
  state.counters["raster_hash"] = static_cast<double>(raster_hash >> 16);
  state.counters["weight_hash"] = static_cast<double>(weight_hash >> 16);
  if (threads > 1) {
    state.counters["split_bound"] = split_bound;
    state.counters["guess_split_bound"] = guess_split_bound;
  }
}
BENCHMARK(BM_Scale)
    ->Args({100, 1, 0})  // start-up only
    ->Args({10, 1, 1000})
    ->Args({10, 2, 1000})
    ->Args({100, 1, 200})
    ->Args({100, 2, 200})
    ->Unit(benchmark::kSecond)
    ->Iterations(1)
    ->UseRealTime();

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

// As brain_server does: the large networks' start-up and run depend on huge pages.
int main(int argc, char** argv) {
  vorloop::brain::ReexecWithHugePageHeap(argv);
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
