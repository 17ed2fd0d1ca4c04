// Google Benchmark of the two plasticity rules at r-VOR event counts (not a test).
//   PF→PC: 2000 GrC × 200 PC all-to-all (400 000 synapses), GrC Poisson 15 Hz, CS Poisson 10 Hz per
//   PC. MF→VN: 100 MF × 200 VN all-to-all (20 000 synapses), MF Poisson 50 Hz, PC (teaching)
//   Poisson 50 Hz.
// Spike trains are drawn before timing; each iteration runs `seconds` of simulated time on a fresh
// object, with the brain's per-step order (stamps of step k, then the presynaptic spikes of step
// k). Counter time_per_syn_event = CPU time / (presynaptic spikes × row length), i.e. the time per
// synaptic event (printed with an SI prefix, e.g. 3.2ns).
#include <cstdint>
#include <random>
#include <vector>

#include <benchmark/benchmark.h>

#include "brain_server/plasticity/plasticity.h"

namespace {

using vorloop::brain::CsrTopology;

CsrTopology AllToAll(int n_pre, int n_post) {
  CsrTopology t;
  for (int i = 0; i <= n_pre; ++i) t.row_begin.push_back(i * n_post);
  for (int i = 0; i < n_pre; ++i) {
    for (int j = 0; j < n_post; ++j) t.post.push_back(j);
  }
  return t;
}

struct Trains {
  std::vector<int32_t> step_begin_pre, pre;    // presynaptic spikes of each step
  std::vector<int32_t> step_begin_post, post;  // teaching stamps of each step
};

Trains Draw(int n_pre, double pre_hz, int n_post, double post_hz, int64_t steps, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::bernoulli_distribution pre_fires(pre_hz * 0.5e-3), post_fires(post_hz * 0.5e-3);
  Trains tr;
  for (int64_t k = 0; k < steps; ++k) {
    tr.step_begin_pre.push_back(static_cast<int32_t>(tr.pre.size()));
    tr.step_begin_post.push_back(static_cast<int32_t>(tr.post.size()));
    for (int j = 0; j < n_post; ++j) {
      if (post_fires(rng)) tr.post.push_back(j);
    }
    for (int i = 0; i < n_pre; ++i) {
      if (pre_fires(rng)) tr.pre.push_back(i);
    }
  }
  tr.step_begin_pre.push_back(static_cast<int32_t>(tr.pre.size()));
  tr.step_begin_post.push_back(static_cast<int32_t>(tr.post.size()));
  return tr;
}

template <typename Rule, typename Params, typename RecordFn>
void Run(benchmark::State& state, int n_pre, double pre_hz, int n_post, double post_hz, double w0,
         RecordFn record) {
  const int64_t steps = state.range(0) * 2000;  // range(0) simulated seconds of 0.5 ms steps
  const Trains tr = Draw(n_pre, pre_hz, n_post, post_hz, steps, 42);
  const CsrTopology topo = AllToAll(n_pre, n_post);
  double sink = 0;
  for (auto _ : state) {
    state.PauseTiming();
    Rule rule(Params{}, topo, n_post, w0);
    state.ResumeTiming();
    for (int64_t k = 0; k < steps; ++k) {
      for (int32_t e = tr.step_begin_post[static_cast<size_t>(k)];
           e < tr.step_begin_post[static_cast<size_t>(k) + 1]; ++e) {
        record(rule, tr.post[static_cast<size_t>(e)], k + 2);
      }
      for (int32_t e = tr.step_begin_pre[static_cast<size_t>(k)];
           e < tr.step_begin_pre[static_cast<size_t>(k) + 1]; ++e) {
        sink += rule.OnPreSpike(tr.pre[static_cast<size_t>(e)], k + 1, 1)[0];
      }
    }
    benchmark::DoNotOptimize(sink);
  }
  const double events = static_cast<double>(tr.pre.size()) * n_post;
  state.counters["pre_spikes"] = static_cast<double>(tr.pre.size());
  state.counters["stamps"] = static_cast<double>(tr.post.size());
  state.counters["time_per_syn_event"] = benchmark::Counter(
      events, benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}

void BM_PfPc(benchmark::State& state) {
  Run<vorloop::brain::PfPcPlasticity, vorloop::brain::PfPcParams>(
      state, 2000, 15.0, 200, 10.0, 0.005,
      [](vorloop::brain::PfPcPlasticity& r, int32_t post, int64_t tick) {
        r.RecordComplexSpike(post, tick);
      });
}
void BM_MfVn(benchmark::State& state) {
  Run<vorloop::brain::MfVnPlasticity, vorloop::brain::MfVnParams>(
      state, 100, 50.0, 200, 50.0, 0.001,
      [](vorloop::brain::MfVnPlasticity& r, int32_t post, int64_t tick) {
        r.RecordTeaching(post, tick);
      });
}

BENCHMARK(BM_PfPc)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK(BM_MfVn)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->Iterations(3);

}  // namespace

BENCHMARK_MAIN();
