#include "brain_server/network.h"

#include <algorithm>
#include <atomic>
#include <bit>
#include <chrono>
#include <cmath>
#include <stdexcept>
#include <thread>

#include "brain_server/plasticity/plasticity.h"
#include "common/state/state_io.h"

namespace vorloop::brain {

namespace {

int DelaySteps(double d_ms, double h_ms) { return static_cast<int>(std::floor(d_ms / h_ms + 0.5)); }

// to[e] += m * w[e]; element-wise, so every clone gives identical results.
__attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default"),
               optimize("fp-contract=off"))) void
AddScaled(int n, double m, const double* __restrict w, double* __restrict to) {
  for (int e = 0; e < n; ++e) to[e] += m * w[e];
}

[[noreturn]] void Invalid(const std::string& what) { throw std::invalid_argument(what); }

}  // namespace

Network::Network(const NetworkSpec& spec) : spec_(spec) {
  if (spec_.populations.empty()) Invalid("network has no populations");
  const int n_pop = static_cast<int>(spec_.populations.size());
  std::vector<int> max_in_delay(static_cast<size_t>(n_pop), 1);

  // Connectivity first: the ring size of each population depends on its largest incoming delay.
  projections_.resize(spec_.projections.size());
  for (size_t j = 0; j < spec_.projections.size(); ++j) {
    projections_[j].spec = spec_.projections[j];
    BuildProjection(projections_[j], j);
    int& m = max_in_delay[static_cast<size_t>(projections_[j].spec.post)];
    m = std::max(m, projections_[j].max_delay_steps);
  }
  poisson_.resize(spec_.poisson.size());
  for (size_t d = 0; d < spec_.poisson.size(); ++d) {
    PoissonDevice& dev = poisson_[d];
    dev.spec = spec_.poisson[d];
    const PopulationSpec& target = spec_.populations.at(static_cast<size_t>(dev.spec.target));
    if (target.model != NeuronModel::kParrot) {
      Invalid("poisson device '" + dev.spec.name + "': target '" + target.name +
              "' must be a parrot population");
    }
    const int relay = DelaySteps(dev.spec.relay_delay_ms, spec_.h_ms);
    const int to_target = DelaySteps(dev.spec.delay_ms, spec_.h_ms);
    if (relay < 1 || to_target < 1) {
      Invalid("poisson device '" + dev.spec.name + "': delays must be >= h");
    }
    // The relay parrot re-emits each event one relay delay later with the same multiplicity, so
    // the chain source -> relay -> target equals one delay of relay + to_target steps.
    dev.total_delay_steps = relay + to_target;
    int& m = max_in_delay[static_cast<size_t>(dev.spec.target)];
    m = std::max(m, dev.total_delay_steps);
    const auto n = static_cast<size_t>(target.size);
    dev.rate_Hz.assign(n, 0.0);
    dev.mu.assign(n, 0.0);
    dev.p0.assign(n, 1.0);
    dev.streams.Resize(n);
  }

  for (int p = 0; p < n_pop; ++p) {
    const PopulationSpec& ps = spec_.populations[static_cast<size_t>(p)];
    populations_.push_back(std::make_unique<Population>(ps.name, ps.model, ps.size, ps.params,
                                                        spec_.h_ms, spec_.substeps,
                                                        max_in_delay[static_cast<size_t>(p)] + 1));
  }

  for (size_t j = 0; j < projections_.size(); ++j) {
    const Projection& pr = projections_[j];
    const PopulationSpec& post = spec_.populations[static_cast<size_t>(pr.spec.post)];
    if (pr.spec.channel == Channel::kThird &&
        !(post.model == NeuronModel::kIafCondExpCs || post.model == NeuronModel::kIafCondExpCos)) {
      Invalid("projection '" + pr.spec.name +
              "': receptor port 3 needs an iaf_cond_exp_cs/_cos target");
    }
    if (post.model == NeuronModel::kParrot && pr.spec.channel != Channel::kEx) {
      Invalid("projection '" + pr.spec.name + "': a parrot target takes only 'excitatory' events");
    }
    if (pr.spec.channel == Channel::kThird) {
      teaching_projections_.push_back(static_cast<int>(j));
    } else {
      other_projections_.push_back(static_cast<int>(j));
    }
  }
  // Per post population: incoming port-3 projections, then the others, each in config order. Every
  // ring and every plasticity rule is fed by the projections into one population only, so
  // delivering population by population gives each of them the same sequence of operations as
  // the order of docs/model.md §5 "all port-3 projections, then all others".
  incoming_.assign(static_cast<size_t>(n_pop), {});
  for (int j : teaching_projections_) {
    incoming_[static_cast<size_t>(projections_[static_cast<size_t>(j)].spec.post)].push_back(j);
  }
  for (int j : other_projections_) {
    incoming_[static_cast<size_t>(projections_[static_cast<size_t>(j)].spec.post)].push_back(j);
  }

  readouts_.resize(spec_.readouts.size());
  for (size_t r = 0; r < spec_.readouts.size(); ++r) {
    Readout& ro = readouts_[r];
    ro.spec = spec_.readouts[r];
    const double tau_s = std::min(ro.spec.tau_rise_ms, ro.spec.tau_fall_ms);
    const double tau_m = std::max(ro.spec.tau_rise_ms, ro.spec.tau_fall_ms);
    if (!(tau_m > tau_s))
      Invalid("readout '" + ro.spec.name + "': tau_rise must differ from tau_fall");
    ro.delay_steps = DelaySteps(ro.spec.delay_ms, spec_.h_ms);
    if (ro.delay_steps < 1) Invalid("readout '" + ro.spec.name + "': delay must be >= h");
    ro.weight_pA = ro.spec.k_rate * ro.spec.unit_weight_pA;
    ro.p11_ = std::exp(-spec_.h_ms / tau_s);
    ro.p22_ = std::exp(-spec_.h_ms / tau_m);
    ro.p21_ = tau_s * tau_m / (tau_m - tau_s) / ro.spec.C_m_pF * (ro.p22_ - ro.p11_);
    ro.ring_pA.assign(std::bit_ceil(static_cast<unsigned>(ro.delay_steps + 1)), 0.0);
  }
  readout_values_.assign(readouts_.size(), 0.0);

  // Steps per batch of the pool (RunWindowPart): the smallest synaptic delay, so that nothing
  // delivered at the end of a batch is read within it. A Poisson target that also has incoming
  // projections would see its Poisson adds and the deliveries into one ring slot in another order
  // within a batch, so such a network runs batches of one step (none does today: Poisson devices
  // target parrot relays without inputs).
  batch_steps_ = spec_.steps_per_window;
  for (const Projection& pr : projections_) {
    for (int16_t d : pr.delay_steps) batch_steps_ = std::min<int>(batch_steps_, d);
  }
  for (const PoissonDevice& dev : poisson_) {
    for (const Projection& pr : projections_) {
      if (pr.spec.post == dev.spec.target && !pr.post.empty()) batch_steps_ = 1;
    }
  }
  batch_steps_ = std::max(batch_steps_, 1);
  // The spikes of the batch being delivered and of the one being integrated.
  const int slots = static_cast<int>(std::bit_ceil(static_cast<unsigned>(2 * batch_steps_)));
  spike_slot_mask_ = slots - 1;
  step_spikes_.resize(static_cast<size_t>(slots) * static_cast<size_t>(n_pop));
  for (int p = 0; p < n_pop; ++p) {
    for (int b = 0; b < slots; ++b)
      step_spikes_[static_cast<size_t>(b * n_pop + p)].Reserve(populations_[p]->size());
  }
  owner_.assign(static_cast<size_t>(n_pop), 0);
  thread_events_.assign(1, {});
  window_spikes_.resize(static_cast<size_t>(spec_.steps_per_window) * num_neurons());
  injections_.resize(std::max<size_t>(1024, window_spikes_.size()));
  Reset();
}

// Sense-reversing barrier: spins for a few microseconds (the step loop meets every ~10 us), then
// sleeps on the generation counter (futex) so that a descheduled partner costs no CPU.
class StepBarrier {
 public:
  explicit StepBarrier(int n) : n_(n) {}
  void Wait() {
    const uint32_t gen = generation_.load(std::memory_order_acquire);
    if (arrived_.fetch_add(1, std::memory_order_acq_rel) == n_ - 1) {
      arrived_.store(0, std::memory_order_relaxed);
      generation_.fetch_add(1, std::memory_order_acq_rel);
      generation_.notify_all();
      return;
    }
    for (int i = 0; i < kSpins; ++i) {
      if (generation_.load(std::memory_order_acquire) != gen) return;
      __builtin_ia32_pause();
    }
    while (generation_.load(std::memory_order_acquire) == gen)
      generation_.wait(gen, std::memory_order_acquire);
  }

 private:
  static constexpr int kSpins = 4000;
  const int n_;
  alignas(64) std::atomic<int> arrived_{0};
  alignas(64) std::atomic<uint32_t> generation_{0};
};

struct Network::Pool {
  explicit Pool(int n) : barrier(n) {}
  StepBarrier barrier;
  std::atomic<bool> stop{false};
  std::vector<std::thread> workers;
  // Main thread only: windows run since the pool started, moving averages of the wall time of a
  // window on the pool and serially (0 = not measured yet).
  int64_t windows{0};
  double parallel_ns{0.0};
  double serial_ns{0.0};
  // Main thread only: per population, the moving average of the wall time (ns per window) of its
  // integration and of the deliveries into it over the measured_windows windows measured (serial
  // ones, and timed ones on the pool).
  std::vector<double> population_ns;
  int64_t measured_windows{0};
  // A timed window on the pool: set by the main thread before it releases the workers (the
  // barrier orders it); each population's owner adds that population's time to window_ns, so
  // every entry has one writer. Read by the main thread after the window's last barrier.
  bool timed{false};
  struct alignas(64) PopulationTime {
    double ns{0.0};
  };
  std::vector<PopulationTime> window_ns;
  // Scratch of Resplit (sized when the pool starts, so that AdvanceWindow allocates nothing).
  std::vector<int> order, owner;
  std::vector<double> load;
};

Network::~Network() { SetThreads(1); }

void Network::SetThreads(int threads) {
  if (threads < 1 || threads > 16) {
    Invalid("SetThreads: " + std::to_string(threads) + " threads is not in [1, 16]");
  }
  if (pool_) {
    pool_->stop.store(true, std::memory_order_release);
    pool_->barrier.Wait();  // the workers wake, see stop and return
    for (std::thread& w : pool_->workers) w.join();
    pool_.reset();
  }
  // First split by the estimated cost; the pool replaces it by measured costs (AdvanceWindow).
  {
    std::vector<int> order(static_cast<size_t>(num_populations()));
    std::vector<double> load(static_cast<size_t>(threads));
    GreedySplit(EstimatedCosts(), order, load, owner_);
  }
  int64_t pending = 0;
  for (const auto& e : thread_events_) pending += e.n;
  thread_events_.assign(static_cast<size_t>(threads), {});
  thread_events_[0].n = pending;
  if (threads == 1) return;
  pool_ = std::make_unique<Pool>(threads);
  pool_->population_ns.assign(static_cast<size_t>(num_populations()), 0.0);
  pool_->window_ns.assign(static_cast<size_t>(num_populations()), {});
  pool_->order.assign(static_cast<size_t>(num_populations()), 0);
  pool_->owner.assign(static_cast<size_t>(num_populations()), 0);
  pool_->load.assign(static_cast<size_t>(threads), 0.0);
  measured_ns_.assign(static_cast<size_t>(num_populations()), 0.0);
  for (int t = 1; t < threads; ++t) {
    pool_->workers.emplace_back([this, t] {
      for (;;) {
        pool_->barrier.Wait();  // start of a window (or stop)
        if (pool_->stop.load(std::memory_order_acquire)) return;
        RunWindowPart(t);
      }
    });
  }
}

std::vector<double> Network::EstimatedCosts() const {
  // Per step: integration per neuron (parrots a tenth of a LIF cell) plus the incoming synapses,
  // plastic ones weighted ten times static ones. Only the first window runs on this guess; from
  // the second one on the split follows the measured costs.
  const int n_pop = num_populations();
  std::vector<double> cost(static_cast<size_t>(n_pop), 0.0);
  for (int p = 0; p < n_pop; ++p) {
    const Population& pop = *populations_[static_cast<size_t>(p)];
    cost[static_cast<size_t>(p)] = pop.size() * (IsLif(pop.model()) ? 1.0 : 0.1);
  }
  for (const Projection& pr : projections_) {
    const double per_synapse = pr.spec.plasticity != PlasticityKind::kNone ? 0.1 : 0.01;
    cost[static_cast<size_t>(pr.spec.post)] += per_synapse * static_cast<double>(pr.Count());
  }
  return cost;
}

void Network::GreedySplit(std::span<const double> cost, std::span<int> order,
                          std::span<double> load, std::span<int> owner) {
  // Largest first onto the least loaded thread; ties keep config order. Deterministic, and the
  // results do not depend on the split. Allocates nothing (AdvanceWindow calls it).
  const int n_pop = static_cast<int>(cost.size());
  for (int p = 0; p < n_pop; ++p) order[static_cast<size_t>(p)] = p;
  std::sort(order.begin(), order.end(), [&cost](int a, int b) {
    const double ca = cost[static_cast<size_t>(a)], cb = cost[static_cast<size_t>(b)];
    return ca != cb ? ca > cb : a < b;
  });
  std::fill(load.begin(), load.end(), 0.0);
  for (int p : order) {
    const auto t = static_cast<size_t>(std::min_element(load.begin(), load.end()) - load.begin());
    owner[static_cast<size_t>(p)] = static_cast<int>(t);
    load[t] += cost[static_cast<size_t>(p)];
  }
}

double Network::LargestLoad(std::span<const double> cost, std::span<const int> owner,
                            std::span<double> load) {
  std::fill(load.begin(), load.end(), 0.0);
  for (size_t p = 0; p < cost.size(); ++p) load[static_cast<size_t>(owner[p])] += cost[p];
  return *std::max_element(load.begin(), load.end());
}

void Network::BuildProjection(Projection& proj, uint64_t stream_id) {
  const ProjectionSpec& s = proj.spec;
  const int n_pop = static_cast<int>(spec_.populations.size());
  if (s.pre < 0 || s.pre >= n_pop || s.post < 0 || s.post >= n_pop) {
    Invalid("projection '" + s.name + "': bad population index");
  }
  const int n_pre = spec_.populations[static_cast<size_t>(s.pre)].size;
  const int n_post = spec_.populations[static_cast<size_t>(s.post)].size;
  proj.row_begin.assign(1, 0);
  proj.post.clear();
  auto add_range = [&proj](int from, int to) {
    for (int j = from; j < to; ++j) proj.post.push_back(j);
  };
  if (s.rule == ConnectRule::kFixedIndegree) {
    BuildFixedIndegree(proj, n_pre, n_post, stream_id);
  }
  for (int i = 0; i < n_pre && s.rule != ConnectRule::kFixedIndegree; ++i) {
    switch (s.rule) {
      case ConnectRule::kOneToOne:
        if (n_pre != n_post) Invalid("projection '" + s.name + "': one_to_one needs equal sizes");
        proj.post.push_back(i);
        break;
      case ConnectRule::kAllToAll:
        add_range(0, n_post);
        break;
      case ConnectRule::kFixedIndegree:
        break;  // built above
      case ConnectRule::kMfWindow:
      case ConnectRule::kGocWindow: {
        // c_i = round(n_post i / n_pre) with Python 2 rounding (half away from zero, docs/model.md
        // §4.2).
        const int c = static_cast<int>(std::round(static_cast<double>(n_post) * i / n_pre));
        const int lower_from = std::max(0, c - s.window.flank);
        const bool lower_nonempty = lower_from < c;
        if (s.rule == ConnectRule::kMfWindow) {
          if (lower_nonempty || s.window.connect_mf0_to_grc) {
            add_range(std::min(c, n_post), std::min(c + s.window.block, n_post));
          }
        } else {
          add_range(lower_from, std::min(c, n_post));
          add_range(std::min(c + s.window.block, n_post),
                    std::min(c + s.window.block + s.window.flank, n_post));
        }
        break;
      }
    }
    proj.row_begin.push_back(static_cast<int32_t>(proj.post.size()));
  }
  // Weights then delays, one draw each per synapse in CSR order, from this projection's stream
  // (constants consume no draws).
  Xoshiro256pp rng(StreamSeed(spec_.seed, StreamPurpose::kConnectivity, stream_id));
  const size_t n_syn = proj.post.size();
  proj.weight_nS.resize(n_syn);
  proj.delay_steps.resize(n_syn);
  const bool w_const = s.weight_lo_nS == s.weight_hi_nS;
  const bool d_const = s.delay_lo_ms == s.delay_hi_ms;
  proj.constant_delay = d_const;
  proj.max_delay_steps = 1;
  for (size_t e = 0; e < n_syn; ++e) {
    proj.weight_nS[e] = w_const ? s.weight_lo_nS : rng.Uniform(s.weight_lo_nS, s.weight_hi_nS);
    const double d_ms = d_const ? s.delay_lo_ms : rng.Uniform(s.delay_lo_ms, s.delay_hi_ms);
    const int d = DelaySteps(d_ms, spec_.h_ms);
    if (d < 1 || d > 32767) {
      Invalid("projection '" + s.name + "': delay " + std::to_string(d_ms) +
              " ms is not in [h, 32767 h]");
    }
    proj.delay_steps[e] = static_cast<int16_t>(d);
    proj.max_delay_steps = std::max(proj.max_delay_steps, d);
  }
  proj.contiguous_rows = true;
  for (size_t i = 0; i + 1 < proj.row_begin.size(); ++i) {
    for (int32_t e = proj.row_begin[i] + 1; e < proj.row_begin[i + 1]; ++e) {
      if (proj.post[static_cast<size_t>(e)] != proj.post[static_cast<size_t>(e) - 1] + 1)
        proj.contiguous_rows = false;
    }
  }
  if (n_syn == 0) proj.max_delay_steps = DelaySteps(s.delay_lo_ms, spec_.h_ms);
  if (s.plasticity != PlasticityKind::kNone && (!w_const || !d_const)) {
    Invalid("projection '" + s.name +
            "': plastic projections need a constant initial weight and delay");
  }
  // The live weights of a plastic projection are the rule's (initialised from the constant
  // weight_lo_nS); a second per-synapse copy here would cost 8 bytes per synapse.
  if (s.plasticity != PlasticityKind::kNone) {
    proj.weight_nS.clear();
    proj.weight_nS.shrink_to_fit();
  }
}

void Network::BuildFixedIndegree(Projection& proj, int n_pre, int n_post, uint64_t stream_id) {
  const ProjectionSpec& s = proj.spec;
  const int k = s.indegree;
  if (k < 1 || k > n_pre) {
    Invalid("projection '" + s.name + "': indegree " + std::to_string(k) + " is not in [1, " +
            std::to_string(n_pre) + "] (the pre population size; no multapses)");
  }
  const int64_t n_syn = static_cast<int64_t>(k) * n_post;
  if (n_syn > INT32_MAX) {
    Invalid("projection '" + s.name + "': " + std::to_string(n_syn) +
            " synapses exceed the CSR index range (2^31 - 1)");
  }
  // Post neuron j draws its k pre neurons from this projection's kIndegree stream. If k <= n_pre /
  // 2 (the scaled networks: 2000 of 20000 or 200000) by rejection: uniform draws, a pre neuron
  // already taken for j is drawn again; the "taken" bitmap (n_pre bits) stays in the L1/L2 cache
  // and at most half of the draws are rejected. Otherwise as the first k entries of a partial
  // Fisher-Yates shuffle of `perm`, which is not restored between post neurons (any arrangement
  // gives a uniform k-subset). The draws are made twice from the same seed (count the row
  // lengths, then fill the rows) so that no n_post * k scratch array is needed; filling in
  // increasing j keeps every row's targets increasing (CSR order, as for the other rules).
  const bool rejection = 2 * static_cast<int64_t>(k) <= n_pre;
  std::vector<int32_t> perm(rejection ? 0 : static_cast<size_t>(n_pre));
  std::vector<uint64_t> taken(rejection ? (static_cast<size_t>(n_pre) + 63) / 64 : 0, 0);
  std::vector<int32_t> chosen(static_cast<size_t>(k));
  auto draw_all = [&](auto&& visit) {
    for (size_t i = 0; i < perm.size(); ++i) perm[i] = static_cast<int32_t>(i);
    Xoshiro256pp rng(StreamSeed(spec_.seed, StreamPurpose::kIndegree, stream_id));
    for (int j = 0; j < n_post; ++j) {
      if (rejection) {
        for (int i = 0; i < k; ++i) {
          uint64_t r;
          do {
            r = rng.Below(static_cast<uint64_t>(n_pre));
          } while ((taken[r >> 6] >> (r & 63)) & 1);
          taken[r >> 6] |= uint64_t{1} << (r & 63);
          chosen[static_cast<size_t>(i)] = static_cast<int32_t>(r);
        }
        for (int32_t pre : chosen) {
          taken[static_cast<size_t>(pre) >> 6] = 0;
          visit(pre, j);
        }
      } else {
        for (int i = 0; i < k; ++i) {
          const auto r = static_cast<size_t>(i) + rng.Below(static_cast<uint64_t>(n_pre - i));
          std::swap(perm[static_cast<size_t>(i)], perm[r]);
          visit(perm[static_cast<size_t>(i)], j);
        }
      }
    }
  };
  // Pass 1 counts the row lengths. Pass 2 cannot write each synapse straight into its row: those
  // writes hit random cache lines of the n_post * k array (measured: 2 s of the 100x network's
  // start-up). It appends (pre mod 512, post) packed in 32 bits to the bucket of its block of 512
  // rows (few write streams), then each bucket, small enough for the cache, is spread into its
  // rows in order; both steps keep the increasing post order of every row.
  constexpr int kRowBits = 9;
  if (n_post > (1 << (32 - kRowBits))) {
    Invalid("projection '" + s.name + "': fixed_indegree supports at most " +
            std::to_string(1 << (32 - kRowBits)) + " post neurons");
  }
  std::vector<int32_t> row(static_cast<size_t>(n_pre) + 1, 0);
  draw_all([&row](int32_t pre, int) { ++row[static_cast<size_t>(pre) + 1]; });
  for (int i = 0; i < n_pre; ++i) row[static_cast<size_t>(i) + 1] += row[static_cast<size_t>(i)];
  const int n_buckets = (n_pre + (1 << kRowBits) - 1) >> kRowBits;
  std::vector<int32_t> bucket_fill(static_cast<size_t>(n_buckets));
  for (int b = 0; b < n_buckets; ++b) {
    bucket_fill[static_cast<size_t>(b)] = row[static_cast<size_t>(b) << kRowBits];
  }
  std::vector<uint32_t> packed(static_cast<size_t>(n_syn));
  draw_all([&bucket_fill, &packed](int32_t pre, int j) {
    const auto b = static_cast<size_t>(pre) >> kRowBits;
    packed[static_cast<size_t>(bucket_fill[b]++)] =
        (static_cast<uint32_t>(j) << kRowBits) |
        (static_cast<uint32_t>(pre) & ((1u << kRowBits) - 1));
  });
  proj.row_begin = row;
  proj.post.assign(static_cast<size_t>(n_syn), 0);
  for (int b = 0; b < n_buckets; ++b) {
    const int32_t first_row = b << kRowBits;
    const int32_t begin = row[static_cast<size_t>(first_row)];
    const int32_t end = row[static_cast<size_t>(std::min(n_pre, first_row + (1 << kRowBits)))];
    for (int32_t e = begin; e < end; ++e) {
      const uint32_t x = packed[static_cast<size_t>(e)];
      const auto pre = static_cast<size_t>(first_row) + (x & ((1u << kRowBits) - 1));
      proj.post[static_cast<size_t>(row[pre]++)] = static_cast<int32_t>(x >> kRowBits);
    }
  }
}

void Network::Reset() {
  for (auto& p : populations_) p->Reset();
  pfpc_.clear();
  mfvn_.clear();
  for (Projection& pr : projections_) {
    pr.pfpc = nullptr;
    pr.mfvn = nullptr;
    if (pr.spec.plasticity == PlasticityKind::kNone) continue;
    const int n_post = spec_.populations[static_cast<size_t>(pr.spec.post)].size;
    CsrTopology topo{pr.row_begin, pr.post};
    if (pr.spec.plasticity == PlasticityKind::kPfPc) {
      pfpc_.push_back(std::make_unique<PfPcPlasticity>(*spec_.pfpc, std::move(topo), n_post,
                                                       pr.spec.weight_lo_nS));
      pr.pfpc = pfpc_.back().get();
    } else {
      mfvn_.push_back(std::make_unique<MfVnPlasticity>(*spec_.mfvn, std::move(topo), n_post,
                                                       pr.spec.weight_lo_nS));
      pr.mfvn = mfvn_.back().get();
    }
  }
  stamp_receivers_.assign(projections_.size(), {});
  for (size_t j = 0; j < projections_.size(); ++j) {
    for (size_t t = 0; t < projections_.size(); ++t) {
      const Projection& target = projections_[t];
      if (target.spec.post == projections_[j].spec.post && (target.pfpc || target.mfvn))
        stamp_receivers_[j].push_back(static_cast<int>(t));
    }
  }
  for (size_t d = 0; d < poisson_.size(); ++d) {
    PoissonDevice& dev = poisson_[d];
    std::fill(dev.rate_Hz.begin(), dev.rate_Hz.end(), 0.0);
    std::fill(dev.mu.begin(), dev.mu.end(), 0.0);
    std::fill(dev.p0.begin(), dev.p0.end(), 1.0);
    for (size_t i = 0; i < dev.streams.size(); ++i) {
      dev.streams.Seed(i, StreamSeed(spec_.seed, StreamPurpose::kPoisson, (d << 32) | i));
    }
  }
  for (Readout& ro : readouts_) {
    ro.i_pA = 0.0;
    ro.v_mV = 0.0;
    std::fill(ro.ring_pA.begin(), ro.ring_pA.end(), 0.0);
  }
  std::fill(readout_values_.begin(), readout_values_.end(), 0.0);
  n_window_spikes_ = 0;
  n_injections_ = 0;
  step_ = 0;
  spike_count_.assign(populations_.size(), 0);
  synaptic_events_ = 0;
  for (auto& e : thread_events_) e.n = 0;
}

int Network::num_neurons() const {
  int n = 0;
  for (const auto& p : populations_) n += p->size();
  return n;
}

int64_t Network::num_synapses() const {
  int64_t n = 0;
  for (const Projection& p : projections_) n += p.Count();
  return n;
}

std::span<const double> Network::weights(int j) const {
  const Projection& pr = projections_[static_cast<size_t>(j)];
  if (pr.pfpc) return pr.pfpc->weights();
  if (pr.mfvn) return pr.mfvn->weights();
  return pr.weight_nS;
}

int Network::FindPoisson(const std::string& name) const {
  for (size_t d = 0; d < poisson_.size(); ++d) {
    if (poisson_[d].spec.name == name) return static_cast<int>(d);
  }
  return -1;
}

int Network::FindReadout(const std::string& name) const {
  for (size_t r = 0; r < readouts_.size(); ++r) {
    if (readouts_[r].spec.name == name) return static_cast<int>(r);
  }
  return -1;
}

inline void Network::SetRate(PoissonDevice& dev, size_t i, double rate_Hz) const {
  dev.rate_Hz[i] = rate_Hz;
  dev.mu[i] = rate_Hz * spec_.h_ms * 1e-3;
  dev.p0[i] = std::exp(-dev.mu[i]);
}

void Network::SetPoissonRates(int device, std::span<const double> rates_Hz) {
  if (device < 0 || device >= num_poisson()) {
    Invalid("SetPoissonRates: no device " + std::to_string(device));
  }
  PoissonDevice& dev = poisson_[static_cast<size_t>(device)];
  if (rates_Hz.size() != dev.rate_Hz.size()) {
    Invalid("SetPoissonRates('" + dev.spec.name + "'): got " + std::to_string(rates_Hz.size()) +
            " rates, expected " + std::to_string(dev.rate_Hz.size()));
  }
  for (size_t i = 0; i < rates_Hz.size(); ++i) {
    const double r = rates_Hz[i];
    if (!(r >= 0.0 && r <= 1e6)) {
      Invalid("SetPoissonRates('" + dev.spec.name + "'): rate[" + std::to_string(i) +
              "] = " + std::to_string(r) + " Hz is not in [0, 1e6]");
    }
    SetRate(dev, i, r);
  }
}

// ---- state
// ---------------------------------------------------------------------------------------

namespace {

constexpr uint32_t kNetworkStateVersion = 1;

// FNV-1a over 64-bit words (a layout check, not a cryptographic hash).
struct Fnv64 {
  uint64_t h{1469598103934665603ULL};
  void Add(uint64_t x) { h = (h ^ x) * 1099511628211ULL; }
  template <class T>
  void AddAll(const std::vector<T>& v) {
    Add(v.size());
    for (const T& x : v) Add(static_cast<uint64_t>(x));
  }
};

}  // namespace

uint64_t Network::LayoutFingerprint() const {
  Fnv64 f;
  f.Add(std::bit_cast<uint64_t>(spec_.h_ms));
  f.Add(static_cast<uint64_t>(spec_.steps_per_window));
  f.Add(static_cast<uint64_t>(spec_.substeps));
  for (const auto& p : populations_) {
    f.Add(static_cast<uint64_t>(p->model()));
    f.Add(static_cast<uint64_t>(p->size()));
    f.Add(static_cast<uint64_t>(p->input().slots));
    f.Add(static_cast<uint64_t>(p->input().channels));
  }
  for (const Projection& pr : projections_) {
    f.Add(static_cast<uint64_t>(pr.spec.pre));
    f.Add(static_cast<uint64_t>(pr.spec.post));
    f.Add(static_cast<uint64_t>(pr.spec.channel));
    f.Add(static_cast<uint64_t>(pr.spec.plasticity));
    f.AddAll(pr.row_begin);
    f.AddAll(pr.post);
    f.AddAll(pr.delay_steps);
    if (pr.pfpc) {
      f.Add(static_cast<uint64_t>(pr.pfpc->cutoff_ticks()));
      f.Add(pr.pfpc->uses_stamp_log() ? 1 : 0);
    }
    if (pr.mfvn) {
      f.Add(static_cast<uint64_t>(pr.mfvn->cutoff_pre_ticks()));
      f.Add(static_cast<uint64_t>(pr.mfvn->cutoff_post_ticks()));
      f.Add(pr.mfvn->uses_stamp_log() ? 1 : 0);
    }
  }
  for (const PoissonDevice& dev : poisson_) {
    f.Add(static_cast<uint64_t>(dev.spec.target));
    f.Add(dev.rate_Hz.size());
    f.Add(static_cast<uint64_t>(dev.total_delay_steps));
  }
  for (const Readout& ro : readouts_) {
    f.Add(static_cast<uint64_t>(ro.spec.source));
    f.Add(static_cast<uint64_t>(ro.spec.from));
    f.Add(static_cast<uint64_t>(ro.spec.to));
    f.Add(static_cast<uint64_t>(ro.delay_steps));
    f.Add(ro.ring_pA.size());
  }
  return f.h;
}

void Network::SaveState(state::StateWriter& w) const {
  w.Begin("brain.network", kNetworkStateVersion);
  std::vector<int32_t> sizes;
  for (const auto& p : populations_) sizes.push_back(p->size());
  w.PutVec("model.population_sizes", sizes);
  w.Put("model.layout_fingerprint", LayoutFingerprint());
  w.Put("step", step_);
  int64_t events = synaptic_events_;
  for (const auto& e : thread_events_) events += e.n;  // 0 between windows
  w.Put("synaptic_events", events);
  w.PutVec("spike_count", spike_count_);
  for (const auto& p : populations_) p->SaveState(w);
  for (const Projection& pr : projections_) {
    if (pr.pfpc) pr.pfpc->SaveState(w, "proj." + pr.spec.name);
    if (pr.mfvn) pr.mfvn->SaveState(w, "proj." + pr.spec.name);
  }
  constexpr int kWords = Xoshiro256pp::kStateWords;
  for (const PoissonDevice& dev : poisson_) {
    const std::string f = "poisson." + dev.spec.name + ".";
    w.PutVec(f + "rate_Hz", dev.rate_Hz);
    std::vector<uint64_t> words(dev.streams.size() * kWords);
    for (size_t i = 0; i < dev.streams.size(); ++i) dev.streams.State(i, &words[i * kWords]);
    w.PutVec(f + "stream", words);
  }
  for (const Readout& ro : readouts_) {
    const std::string f = "readout." + ro.spec.name + ".";
    w.Put(f + "i_pA", ro.i_pA);
    w.Put(f + "v_mV", ro.v_mV);
    w.PutVec(f + "ring_pA", ro.ring_pA);
  }
  w.PutVec("readout_values", readout_values_);
  w.PutSpan<SpikeRecord>("window_spikes", window_spikes());
  w.PutSpan<SpikeInjection>(
      "injections",
      std::span<const SpikeInjection>(injections_.data(), static_cast<size_t>(n_injections_)));
}

NetworkState Network::ReadState(state::StateReader& r) const {
  r.Begin("brain.network", kNetworkStateVersion);
  NetworkState s;
  const int n_pop = num_populations();
  const int64_t spw = spec_.steps_per_window;
  {
    std::vector<int32_t> model, saved(static_cast<size_t>(n_pop));
    for (const auto& p : populations_) model.push_back(p->size());
    r.GetVec("model.population_sizes", &saved);
    if (saved != model) {
      auto list = [](const std::vector<int32_t>& v) {
        std::string t;
        for (int32_t x : v) {
          if (!t.empty()) t += ',';
          t += std::to_string(x);
        }
        return t;
      };
      r.Fail("model.population_sizes", "sizes " + list(model), list(saved));
    }
  }
  s.layout_fingerprint = r.Get<uint64_t>("model.layout_fingerprint");
  if (s.layout_fingerprint != LayoutFingerprint()) {
    r.Fail("model.layout_fingerprint", std::to_string(LayoutFingerprint()) + " (this network)",
           std::to_string(s.layout_fingerprint) + " (a network of another connectivity or layout)");
  }
  // Ticks are 32-bit in the spike records: the next window must still fit.
  s.step = r.Get<int64_t>("step");
  const int64_t max_step = int64_t{UINT32_MAX} - spw;
  if (s.step < 0 || s.step % spw != 0 || s.step > max_step) {
    r.Fail("step",
           "a multiple of " + std::to_string(spw) + " in [0, " + std::to_string(max_step) +
               "] (a state between two windows)",
           std::to_string(s.step));
  }
  s.synaptic_events = r.Get<int64_t>("synaptic_events");
  if (s.synaptic_events < 0) r.Fail("synaptic_events", "a count >= 0", "a negative count");
  s.spike_count.resize(static_cast<size_t>(n_pop));
  r.GetVec("spike_count", &s.spike_count);
  for (int64_t c : s.spike_count) {
    if (c < 0) r.Fail("spike_count", "counts >= 0", std::to_string(c));
  }
  for (const auto& p : populations_) s.populations.push_back(p->ReadState(r));
  for (const Projection& pr : projections_) {
    if (pr.pfpc) s.pfpc.push_back(pr.pfpc->ReadState(r, "proj." + pr.spec.name));
    if (pr.mfvn) s.mfvn.push_back(pr.mfvn->ReadState(r, "proj." + pr.spec.name));
  }
  constexpr int kWords = Xoshiro256pp::kStateWords;
  for (const PoissonDevice& dev : poisson_) {
    const std::string f = "poisson." + dev.spec.name + ".";
    NetworkState::Device d;
    d.rate_Hz.resize(dev.rate_Hz.size());
    r.GetVec(f + "rate_Hz", &d.rate_Hz);
    for (size_t i = 0; i < d.rate_Hz.size(); ++i) {
      if (!(d.rate_Hz[i] >= 0.0 && d.rate_Hz[i] <= 1e6))
        r.Fail(f + "rate_Hz", "rates in [0, 1e6] Hz", "source " + std::to_string(i));
    }
    d.stream.resize(dev.streams.size() * kWords);
    r.GetVec(f + "stream", &d.stream);
    for (size_t i = 0; i < dev.streams.size(); ++i) {
      const uint64_t* x = &d.stream[i * kWords];
      if (std::all_of(x, x + kWords, [](uint64_t v) { return v == 0; }))
        r.Fail(f + "stream", "xoshiro256++ states (not all zero)", "source " + std::to_string(i));
    }
    s.poisson.push_back(std::move(d));
  }
  for (const Readout& ro : readouts_) {
    const std::string f = "readout." + ro.spec.name + ".";
    NetworkState::Filter filter;
    filter.i_pA = r.Get<double>(f + "i_pA");
    filter.v_mV = r.Get<double>(f + "v_mV");
    filter.ring_pA.resize(ro.ring_pA.size());
    r.GetVec(f + "ring_pA", &filter.ring_pA);
    s.readouts.push_back(std::move(filter));
  }
  s.readout_values.resize(readout_values_.size());
  r.GetVec("readout_values", &s.readout_values);
  // The last window's spikes: ticks of that window, populations and indices in range.
  r.GetVecResize("window_spikes", &s.window_spikes, window_spikes_.size());
  for (const SpikeRecord& sp : s.window_spikes) {
    if (static_cast<int64_t>(sp.tick) <= s.step - spw || static_cast<int64_t>(sp.tick) > s.step ||
        sp.pop >= n_pop || sp.index >= static_cast<uint32_t>(population(sp.pop).size()) ||
        sp.multiplicity < 1) {
      r.Fail("window_spikes", "spikes of the window before step " + std::to_string(s.step),
             "tick " + std::to_string(sp.tick) + ", pop " + std::to_string(sp.pop) + ", index " +
                 std::to_string(sp.index));
    }
  }
  // Injections queued for the next window, as InjectSpike accepts them.
  r.GetVecResize("injections", &s.injections, injections_.size());
  for (const SpikeInjection& inj : s.injections) {
    if (inj.tick <= s.step || inj.tick > s.step + spw || inj.pop < 0 || inj.pop >= n_pop ||
        population(inj.pop).model() != NeuronModel::kParrot || inj.index < 0 ||
        inj.index >= population(inj.pop).size()) {
      r.Fail("injections", "parrot spikes of the next window",
             "tick " + std::to_string(inj.tick) + ", pop " + std::to_string(inj.pop) + ", index " +
                 std::to_string(inj.index));
    }
  }
  return s;
}

void Network::CommitState(NetworkState&& s) {
  // Everything is checked before anything changes (ReadState checked the rest against this layout).
  bool fits =
      s.layout_fingerprint == LayoutFingerprint() && s.spike_count.size() == populations_.size() &&
      s.populations.size() == populations_.size() && s.pfpc.size() == pfpc_.size() &&
      s.mfvn.size() == mfvn_.size() && s.poisson.size() == poisson_.size() &&
      s.readouts.size() == readouts_.size() && s.readout_values.size() == readout_values_.size() &&
      s.window_spikes.size() <= window_spikes_.size() && s.injections.size() <= injections_.size();
  for (size_t d = 0; fits && d < poisson_.size(); ++d) {
    fits = s.poisson[d].rate_Hz.size() == poisson_[d].rate_Hz.size() &&
           s.poisson[d].stream.size() == poisson_[d].streams.size() * Xoshiro256pp::kStateWords;
  }
  for (size_t q = 0; fits && q < readouts_.size(); ++q)
    fits = s.readouts[q].ring_pA.size() == readouts_[q].ring_pA.size();
  if (!fits) Invalid("CommitState: the state was read for a network of another layout");

  for (size_t p = 0; p < populations_.size(); ++p)
    populations_[p]->CommitState(std::move(s.populations[p]));
  size_t next_pfpc = 0, next_mfvn = 0;
  for (Projection& pr : projections_) {
    if (pr.pfpc) pr.pfpc->CommitState(std::move(s.pfpc[next_pfpc++]));
    if (pr.mfvn) pr.mfvn->CommitState(std::move(s.mfvn[next_mfvn++]));
  }
  constexpr int kWords = Xoshiro256pp::kStateWords;
  for (size_t d = 0; d < poisson_.size(); ++d) {
    PoissonDevice& dev = poisson_[d];
    for (size_t i = 0; i < dev.rate_Hz.size(); ++i) {
      SetRate(dev, i, s.poisson[d].rate_Hz[i]);
      dev.streams.SetState(
          i, std::span<const uint64_t, kWords>(&s.poisson[d].stream[i * kWords], kWords));
    }
  }
  for (size_t q = 0; q < readouts_.size(); ++q) {
    readouts_[q].i_pA = s.readouts[q].i_pA;
    readouts_[q].v_mV = s.readouts[q].v_mV;
    readouts_[q].ring_pA.swap(s.readouts[q].ring_pA);
  }
  std::copy(s.readout_values.begin(), s.readout_values.end(), readout_values_.begin());
  std::copy(s.window_spikes.begin(), s.window_spikes.end(), window_spikes_.begin());
  n_window_spikes_ = static_cast<int>(s.window_spikes.size());
  std::copy(s.injections.begin(), s.injections.end(), injections_.begin());
  n_injections_ = static_cast<int>(s.injections.size());
  step_ = s.step;
  std::copy(s.spike_count.begin(), s.spike_count.end(), spike_count_.begin());
  synaptic_events_ = s.synaptic_events;
  for (auto& e : thread_events_) e.n = 0;
}

void Network::LoadState(state::StateReader& r) { CommitState(ReadState(r)); }

bool Network::InjectSpike(int pop, int index, int64_t tick) {
  if (pop < 0 || pop >= num_populations()) return false;
  const Population& p = *populations_[static_cast<size_t>(pop)];
  if (p.model() != NeuronModel::kParrot || index < 0 || index >= p.size()) return false;
  if (tick <= step_ || tick > step_ + spec_.steps_per_window) return false;
  if (n_injections_ >= static_cast<int>(injections_.size())) return false;
  injections_[static_cast<size_t>(n_injections_++)] = SpikeInjection{tick, pop, index};
  return true;
}

void Network::AdvanceWindow(StepObserver* observer) {
  n_window_spikes_ = 0;
  std::sort(injections_.begin(), injections_.begin() + n_injections_,
            [](const SpikeInjection& a, const SpikeInjection& b) { return a.tick < b.tick; });
  // With a pool, each window runs either on the pool or serially, whichever was faster lately
  // (wall time; the results are the same). Every 64 windows one of each is measured, so a loaded
  // machine, where a descheduled partner makes every step barrier slow, falls back to one thread.
  // The serial windows of phases 1 and 32 also measure each population's cost (see
  // RunMeasuredWindow), and so does every fourth window on the pool (timed by each thread), and
  // the split follows those measurements: a network's activity, and with it the cost of the
  // deliveries into each population, changes as it runs (the 100x network's VN deliveries grow
  // from under a third to half of a window over its first 150 ms), so a split fixed by one early
  // measurement is soon unbalanced (docs/brain.md "The split follows the run").
  bool on_pool = false, measure = false, timed = false;
  if (pool_ && observer == nullptr) {
    const int64_t phase = pool_->windows++ % 64;
    measure = phase == 1 || phase == 32;
    on_pool = phase == 0 ? true
              : measure  ? false
                         : pool_->serial_ns == 0.0 || pool_->parallel_ns <= pool_->serial_ns;
    timed = on_pool && phase % 4 == 2;
  }
  const auto t0 = std::chrono::steady_clock::now();
  if (on_pool) {
    pool_->timed = timed;
    if (timed) std::fill(pool_->window_ns.begin(), pool_->window_ns.end(), Pool::PopulationTime{});
    pool_->barrier.Wait();  // releases the workers into this window
    RunWindowPart(0);
    step_ += spec_.steps_per_window;
  } else if (measure) {
    RunMeasuredWindow();
  } else {
    // One thread (or an observer, which sees each step complete): the order of docs/model.md §1.2,
    // step by step.
    const int n_pop = num_populations();
    int64_t* const events = &thread_events_[0].n;
    for (int s = 0; s < spec_.steps_per_window; ++s) {
      for (int p = 0; p < n_pop; ++p) EvolvePopulation(p, step_);
      RecordStep(step_);
      for (int p = 0; p < n_pop; ++p) DeliverInto(p, step_, events);
      ++step_;
      if (observer) observer->OnStep(step_ - 1);
    }
  }
  if (pool_ && observer == nullptr) {
    const double ns = static_cast<double>(
        std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now() - t0)
            .count());
    double& average = on_pool ? pool_->parallel_ns : pool_->serial_ns;
    average = average == 0.0 ? ns : 0.75 * average + 0.25 * ns;
    if (timed) {
      // The populations' times summed are what this window would have cost serially: the
      // estimate of the serial window that is compared with the pool from now on. It is of the
      // same window, so a network whose activity is still growing (every window dearer than the
      // last) does not make an older serial measurement look cheaper than the pool.
      double serial_estimate = 0.0;
      for (size_t p = 0; p < pool_->population_ns.size(); ++p) {
        double& a = pool_->population_ns[p];
        const double x = pool_->window_ns[p].ns;
        a = pool_->measured_windows == 0 ? x : 0.5 * a + 0.5 * x;
        serial_estimate += x;
      }
      pool_->serial_ns = serial_estimate;
      ++pool_->measured_windows;
    }
    if (measure || timed) Resplit();
  }
  for (auto& e : thread_events_) {
    synaptic_events_ += e.n;
    e.n = 0;
  }
  n_injections_ = 0;
  for (size_t r = 0; r < readouts_.size(); ++r) readout_values_[r] = readouts_[r].v_mV;
}

void Network::RunMeasuredWindow() {
  // The serial order of AdvanceWindow, population by population, timing each population's
  // integration and the deliveries into it. Same operations as the other paths (the order of
  // independent populations does not matter), so the results are the same.
  const int n_pop = num_populations();
  std::vector<double>& average = pool_->population_ns;
  int64_t* const events = &thread_events_[0].n;
  double* const ns = measured_ns_.data();
  std::fill(measured_ns_.begin(), measured_ns_.end(), 0.0);
  for (int s = 0; s < spec_.steps_per_window; ++s) {
    for (int p = 0; p < n_pop; ++p) {
      const auto t0 = std::chrono::steady_clock::now();
      EvolvePopulation(p, step_);
      ns[p] +=
          std::chrono::duration<double, std::nano>(std::chrono::steady_clock::now() - t0).count();
    }
    RecordStep(step_);
    for (int p = 0; p < n_pop; ++p) {
      const auto t0 = std::chrono::steady_clock::now();
      DeliverInto(p, step_, events);
      ns[p] +=
          std::chrono::duration<double, std::nano>(std::chrono::steady_clock::now() - t0).count();
    }
    ++step_;
  }
  for (int p = 0; p < n_pop; ++p) {
    double& a = average[static_cast<size_t>(p)];
    a = pool_->measured_windows == 0 ? ns[p] : 0.5 * a + 0.5 * ns[p];
  }
  ++pool_->measured_windows;
}

std::span<const double> Network::measured_population_ns() const {
  if (!pool_ || pool_->measured_windows == 0) return {};
  return pool_->population_ns;
}

void Network::Resplit() {
  // The greedy split of the measured costs replaces the current one if it lowers the largest
  // thread load by more than 5 % (no flapping between near-equal splits). Then the pool's wall
  // time is stale: it is measured again in the next window.
  Pool& pool = *pool_;
  const std::vector<double>& cost = pool.population_ns;
  GreedySplit(cost, pool.order, pool.load, pool.owner);
  if (LargestLoad(cost, pool.owner, pool.load) < 0.95 * LargestLoad(cost, owner_, pool.load)) {
    owner_.swap(pool.owner);
    pool.parallel_ns = 0.0;
  }
}

int64_t Network::DeliverSpike(const Projection& proj, int32_t pre, uint16_t m, int64_t k,
                              const double* w) {
  const int32_t e0 = proj.row_begin[static_cast<size_t>(pre)];
  const int32_t e1 = proj.row_begin[static_cast<size_t>(pre) + 1];
  Population& post = *populations_[static_cast<size_t>(proj.spec.post)];
  InputRing& ring = post.input();
  const int ch = static_cast<int>(proj.spec.channel);
  const int32_t* target = proj.post.data() + e0;
  const int n = e1 - e0;
  const double mult = m;
  if (post.model() == NeuronModel::kParrot) {
    // Parrots ignore weights and count events (docs/model.md §3.1).
    if (proj.constant_delay) {
      double* slot = ring.Slot(0, k + proj.delay_steps[static_cast<size_t>(e0)]);
      for (int e = 0; e < n; ++e) slot[target[e]] += mult;
    } else {
      for (int e = 0; e < n; ++e)
        ring.Slot(0, k + proj.delay_steps[static_cast<size_t>(e0 + e)])[target[e]] += mult;
    }
  } else if (proj.constant_delay && proj.contiguous_rows) {
    // All-to-all and window rows: a contiguous add that vectorises (same sums, same order).
    if (n > 0)
      AddScaled(n, mult, w,
                ring.Slot(ch, k + proj.delay_steps[static_cast<size_t>(e0)]) + target[0]);
  } else if (proj.constant_delay) {
    double* slot = ring.Slot(ch, k + proj.delay_steps[static_cast<size_t>(e0)]);
    for (int e = 0; e < n; ++e) slot[target[e]] += mult * w[e];
  } else {
    const int16_t* delay = proj.delay_steps.data() + e0;
    for (int e = 0; e < n; ++e) ring.Slot(ch, k + delay[e])[target[e]] += mult * w[e];
  }
  return n;
}

const StepSpikes& Network::Spikes(int pop, int64_t k) const {
  return step_spikes_[static_cast<size_t>((k & spike_slot_mask_) * num_populations() + pop)];
}

void Network::EvolvePopulation(int p, int64_t k) {
  // a. Poisson sources of step k: events of tick k+1 enter the relay chain.
  for (PoissonDevice& dev : poisson_) {
    if (dev.spec.target != p) continue;
    double* slot = populations_[static_cast<size_t>(p)]->input().Slot(0, k + dev.total_delay_steps);
    dev.streams.Draw(dev.mu.data(), dev.p0.data(), slot);
  }
  // Injected parrot spikes of tick k+1 are parrot input of step k.
  for (int q = 0; q < n_injections_; ++q) {
    const SpikeInjection& inj = injections_[static_cast<size_t>(q)];
    if (inj.tick == k + 1 && inj.pop == p)
      populations_[static_cast<size_t>(p)]->input().Slot(0, k)[inj.index] += 1.0;
  }
  // b. The population's neurons.
  populations_[static_cast<size_t>(p)]->Evolve(
      k, step_spikes_[static_cast<size_t>((k & spike_slot_mask_) * num_populations() + p)]);
}

void Network::DeliverInto(int post, int64_t k, int64_t* events) {
  const auto tick = static_cast<uint32_t>(k + 1);
  for (int j : incoming_[static_cast<size_t>(post)]) {
    Projection& pr = projections_[static_cast<size_t>(j)];
    const StepSpikes& sp = Spikes(pr.spec.pre, k);
    if (pr.spec.channel == Channel::kThird) {
      // c. Teaching events of step k: stamp = emission tick + D - 1 (docs/model.md §3.3, 3.4, 5).
      for (int s = 0; s < sp.count; ++s) {
        const int32_t pre = sp.index[static_cast<size_t>(s)];
        for (int32_t e = pr.row_begin[static_cast<size_t>(pre)];
             e < pr.row_begin[static_cast<size_t>(pre) + 1]; ++e) {
          const int64_t stamp =
              static_cast<int64_t>(tick) + pr.delay_steps[static_cast<size_t>(e)] - 1;
          const int32_t target_post = pr.post[static_cast<size_t>(e)];
          for (int t : stamp_receivers_[static_cast<size_t>(j)]) {
            Projection& target = projections_[static_cast<size_t>(t)];
            if (target.pfpc) target.pfpc->RecordComplexSpike(target_post, stamp);
            if (target.mfvn) target.mfvn->RecordTeaching(target_post, stamp);
          }
        }
        *events += DeliverSpike(pr, pre, sp.multiplicity[static_cast<size_t>(s)], k,
                                pr.weight_nS.data() + pr.row_begin[static_cast<size_t>(pre)]);
      }
      continue;
    }
    // d. Plastic updates (processing moment right after step k) and delivery.
    for (int s = 0; s < sp.count; ++s) {
      const int32_t pre = sp.index[static_cast<size_t>(s)];
      const uint16_t m = sp.multiplicity[static_cast<size_t>(s)];
      const double* w = pr.pfpc   ? pr.pfpc->OnPreSpike(pre, tick, m).data()
                        : pr.mfvn ? pr.mfvn->OnPreSpike(pre, tick, m).data()
                                  : pr.weight_nS.data() + pr.row_begin[static_cast<size_t>(pre)];
      *events += DeliverSpike(pr, pre, m, k, w);
    }
  }
}

void Network::RecordStep(int64_t k) {
  const auto tick = static_cast<uint32_t>(k + 1);
  for (int p = 0; p < num_populations(); ++p) {
    const StepSpikes& sp = Spikes(p, k);
    for (int s = 0; s < sp.count; ++s) {
      spike_count_[static_cast<size_t>(p)] += sp.multiplicity[static_cast<size_t>(s)];
      window_spikes_[static_cast<size_t>(n_window_spikes_++)] =
          SpikeRecord{tick, static_cast<uint32_t>(sp.index[static_cast<size_t>(s)]),
                      static_cast<uint16_t>(p), sp.multiplicity[static_cast<size_t>(s)]};
    }
  }
  // e. Read-outs: exact propagation over step k, then the input arriving at the end of step k.
  for (Readout& ro : readouts_) {
    const int mask = static_cast<int>(ro.ring_pA.size()) - 1;
    ro.v_mV = ro.p22_ * ro.v_mV + ro.p21_ * ro.i_pA;
    ro.i_pA *= ro.p11_;
    double& in = ro.ring_pA[static_cast<size_t>(k & mask)];
    ro.i_pA += in;
    in = 0.0;
    const StepSpikes& sp = Spikes(ro.spec.source, k);
    double add = 0.0;
    for (int s = 0; s < sp.count; ++s) {
      const int32_t i = sp.index[static_cast<size_t>(s)];
      if (i >= ro.spec.from && i < ro.spec.to)
        add += ro.weight_pA * sp.multiplicity[static_cast<size_t>(s)];
    }
    ro.ring_pA[static_cast<size_t>((k + ro.delay_steps) & mask)] += add;
  }
}

// The window run by thread `thread` of the pool (thread 0 is the caller of AdvanceWindow), in
// batches of B = batch_steps_ steps (the smallest synaptic delay). Batch [k, k + B) of thread t:
// deliver the spikes of the previous batch into its populations, then integrate them over the B
// steps; one barrier per batch makes the batch's spikes visible to all. Delivering a step's
// spikes up to B steps late changes no result: a spike of step j with delay d >= B lands in the
// ring slot of step j + d, which is integrated in a later batch than j's, after the delivery; and
// each ring and each rule still sees its operations in the serial order (a population's
// deliveries in step order, then its integration, and every ring slot's adds before its read).
// A barrier per batch instead of per step: on the default network (B = 2) the 60 s drive on 2
// threads fell from 1.62-1.70 s, no faster than serial, to 1.45-1.57 s (docs/brain.md "Batches
// of steps").
//
// In a timed window each population's deliveries and integration run back to back under one clock
// reading; the order of independent populations does not matter, so the results are the same.
void Network::RunWindowPart(int thread) {
  const int64_t first = step_;
  const int64_t end = step_ + spec_.steps_per_window;
  const bool timed = pool_->timed;
  int64_t delivered = first;  // the spikes of steps [delivered, k) are still to be delivered
  for (int64_t k = first; k < end; k += batch_steps_) {
    const int64_t batch_end = std::min<int64_t>(k + batch_steps_, end);
    BatchPart(thread, delivered, k, k, batch_end, timed);
    delivered = k;
    pool_->barrier.Wait();
    if (thread == 0) {
      for (int64_t j = k; j < batch_end; ++j) RecordStep(j);
    }
  }
  BatchPart(thread, delivered, end, end, end, timed);
  pool_->barrier.Wait();
}

void Network::BatchPart(int thread, int64_t deliver_from, int64_t deliver_to, int64_t evolve_from,
                        int64_t evolve_to, bool timed) {
  int64_t* events = &thread_events_[static_cast<size_t>(thread)].n;
  for (int p = 0; p < num_populations(); ++p) {
    if (owner_[static_cast<size_t>(p)] != thread) continue;
    const auto t0 =
        timed ? std::chrono::steady_clock::now() : std::chrono::steady_clock::time_point{};
    for (int64_t j = deliver_from; j < deliver_to; ++j) DeliverInto(p, j, events);
    for (int64_t j = evolve_from; j < evolve_to; ++j) EvolvePopulation(p, j);
    if (timed) {
      pool_->window_ns[static_cast<size_t>(p)].ns +=
          std::chrono::duration<double, std::nano>(std::chrono::steady_clock::now() - t0).count();
    }
  }
}

}  // namespace vorloop::brain
