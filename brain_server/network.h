// The spiking network engine: populations, projections with integer delays, plasticity hooks,
// Poisson devices and population-rate read-outs, advanced in windows of steps_per_window steps.
//
// Per-window API (what the brain server / orchestrator calls, once per 10 ms cycle, one thread):
//   1. SetPoissonRates(device, rates_Hz)   rates held for the whole window (docs/model.md §6.5); 0
//   Hz initially
//      InjectSpike(pop, index, tick)       optional extra parrot spikes at tick in this window
//   2. AdvanceWindow()                     steps_per_window steps of h (20 x 0.5 ms by default)
//   3. window_spikes()                     the window's spikes (tick, pop, index, multiplicity),
//                                          in step order, populations in config order
//      readouts()                          read-out values (mV) sampled at the end of the window
// Per-step schedule (step k, interval (k h, (k+1) h]):
//   a. Poisson sources draw N ~ Poisson(rate h) and inject into their relay chain
//   b. every population integrates step k and tests its threshold (docs/model.md §3.5) -> spikes of
//   tick k+1 c. port-3 projections (IO->PC complex spike, PC->VN teaching) record their stamps
//      (spike tick + D - 1) into the plasticity of the post population and deliver (g_3 += n w)
//   d. all other projections: plastic rows are updated by the rule (OnPreSpike) and every spike
//      is delivered into the post ring at step k + D
//   e. read-outs integrate step k, then take the input arriving at the end of step k
// Thread safety: none; one thread owns a Network. AdvanceWindow allocates, locks and throws
// nothing. Reset() returns to t = 0.
//
// Model and state. The model is what the NetworkSpec fixes at construction: populations with
// their parameters and derived propagators, the connectivity (CSR rows, static weights, delays),
// the plasticity rules' parameters and tables, device and read-out constants, buffer sizes. The
// state is everything a window changes, listed in NetworkState: the neurons' membrane and
// conductance state with their input rings, the plastic weights and the rules' traces, stamp
// logs and open windows, every Poisson stream with its device's current rates, the read-out
// filters and values, the step counter, the spike and event counters, the last window's spikes
// and the pending injections. SaveState writes it; a Network built from the same spec continues
// bit-identically after LoadState, whatever either's thread count (threads are an execution
// choice, not state). Not state: per-step scratch (step_spikes_, the populations' spike flags;
// each is written before it is read within one step; their active flags are derived from the
// state and recomputed after LoadState), the thread split and the pool's timings
// (they choose the faster path, never the result).
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "brain_server/network_spec.h"
#include "brain_server/neurons.h"
#include "brain_server/plasticity/plasticity.h"
#include "brain_server/poisson_streams.h"
#include "brain_server/random.h"

namespace vorloop::brain {

/// One spike event; the same 12-byte layout as the records of spikes.bin.
struct SpikeRecord {
  uint32_t tick;          ///< spike time = tick * h
  uint32_t index;         ///< local index in the population
  uint16_t pop;           ///< population index (config order)
  uint16_t multiplicity;  ///< number of merged events (parrots), 1 for LIF neurons
};
static_assert(sizeof(SpikeRecord) == 12);

/// Connectivity of one projection in CSR order (row = presynaptic neuron).
struct Projection {
  ProjectionSpec spec;
  std::vector<int32_t> row_begin;  ///< size n_pre + 1
  std::vector<int32_t> post;       ///< target local indices
  /// Static weights; empty for a plastic projection (its live weights are the rule's, see
  /// Network::weights).
  std::vector<double> weight_nS;
  std::vector<int16_t> delay_steps;
  int max_delay_steps{1};
  bool constant_delay{true};
  bool contiguous_rows{false};    ///< every row's targets are post[e0] + 0, 1, 2, ... (a range)
  PfPcPlasticity* pfpc{nullptr};  ///< non-null if spec.plasticity == kPfPc
  MfVnPlasticity* mfvn{nullptr};  ///< non-null if spec.plasticity == kMfVn
  int64_t Count() const { return static_cast<int64_t>(post.size()); }
};

struct PoissonDevice {
  // Model.
  PoissonSpec spec;
  int total_delay_steps{3};  ///< relay + target delay
  // State: the rates and the streams (mu and p0 follow from the rates).
  std::vector<double> rate_Hz;  ///< per source, held for the window
  std::vector<double> mu;       ///< rate * h
  std::vector<double> p0;       ///< exp(-mu)
  PoissonStreams streams;       ///< one independent stream per source
};

struct Readout {
  // Model.
  ReadoutSpec spec;
  int delay_steps{1};
  double weight_pA{1000.0};
  double p11_{0.0}, p22_{0.0}, p21_{0.0};  ///< exact propagators of (I, V) over h
  // State: the filter.
  double i_pA{0.0};
  double v_mV{0.0};
  std::vector<double> ring_pA;  ///< power-of-two ring of input per step
};

/// A parrot spike queued by InjectSpike for the next window.
struct SpikeInjection {
  int64_t tick;
  int32_t pop;
  int32_t index;
};
static_assert(sizeof(SpikeInjection) == 16);

/// The complete mutable state of a Network between two windows, as Network::ReadState parses and
/// checks it (the Network itself keeps these values inside its components, laid out for the step
/// loop). Only for the network it was read for, or one built from the same spec.
struct NetworkState {
  uint64_t layout_fingerprint{0};  ///< Network::LayoutFingerprint of the model it fits
  int64_t step{0};                 ///< steps done, a multiple of steps_per_window
  int64_t synaptic_events{0};
  std::vector<int64_t> spike_count;            ///< per population
  std::vector<Population::State> populations;  ///< config order
  std::vector<PfPcPlasticity::State> pfpc;     ///< the pf_pc projections in config order
  std::vector<MfVnPlasticity::State> mfvn;     ///< the mf_vn projections in config order
  struct Device {
    std::vector<double> rate_Hz;   ///< per source
    std::vector<uint64_t> stream;  ///< Xoshiro256pp::kStateWords words per source
  };
  std::vector<Device> poisson;  ///< config order
  struct Filter {
    double i_pA{0.0};
    double v_mV{0.0};
    std::vector<double> ring_pA;
  };
  std::vector<Filter> readouts;            ///< config order
  std::vector<double> readout_values;      ///< mV, sampled at the end of the last window
  std::vector<SpikeRecord> window_spikes;  ///< the last window's spikes
  std::vector<SpikeInjection> injections;  ///< queued for the next window
};

/// Called after every step (e.g. to record membrane potentials). Not on the default path.
class StepObserver {
 public:
  virtual ~StepObserver() = default;
  virtual void OnStep(int64_t step) = 0;
};

class Network {
 public:
  /// Builds all populations, draws connectivity from the spec's seed and allocates every buffer.
  /// Throws std::invalid_argument (with the projection/population name) for inconsistent specs.
  explicit Network(const NetworkSpec& spec);
  ~Network();
  Network(const Network&) = delete;
  Network& operator=(const Network&) = delete;

  // --- per-window inputs -----------------------------------------------------------------------
  /// Rates (Hz, each in [0, 1e6]) of all sources of Poisson device `device` for the next window.
  /// Throws std::invalid_argument on a size mismatch or an out-of-range rate (not in the step
  /// loop).
  void SetPoissonRates(int device, std::span<const double> rates_Hz);
  /// A spike of parrot `index` of population `pop` at `tick` (time tick * h) within the next
  /// window (current_step() < tick <= current_step() + steps_per_window). Returns false (and does
  /// nothing) if the target is not a parrot, the index or tick is out of range, or the preallocated
  /// queue is full.
  bool InjectSpike(int pop, int index, int64_t tick);

  // --- advance ---------------------------------------------------------------------------------
  /// With threads() > 1 and no observer the window runs on the pool (see SetThreads); the results
  /// are bit-identical for every thread count.
  void AdvanceWindow(StepObserver* observer = nullptr);
  /// Runs the step loop on `threads` threads (1 = the caller only, the default; at most 16).
  /// Each population, with its input ring, its Poisson devices and the plasticity rules and
  /// deliveries of its incoming projections, is owned by one thread (a deterministic greedy split
  /// by estimated cost); the threads meet at one barrier per batch of batch_steps() steps,
  /// spinning briefly before they sleep. Starts or stops the worker threads, so it allocates: call
  /// it between windows, not from a step observer. Throws std::invalid_argument for a count outside
  /// [1, 16].
  void SetThreads(int threads);
  int threads() const { return static_cast<int>(thread_events_.size()); }
  /// Steps the pool runs between two barriers: the smallest synaptic delay in steps, or 1 if a
  /// Poisson target also has incoming projections (execution, not state).
  int batch_steps() const { return batch_steps_; }
  /// Per population: the thread that runs it (the current split; execution, not state).
  std::span<const int> thread_of_population() const { return owner_; }
  /// Per population: the measured cost (moving average of ns per window, integration plus the
  /// deliveries into it) that the split follows; empty with one thread or before a measurement.
  std::span<const double> measured_population_ns() const;
  /// Returns to t = 0: initial state, initial plastic weights, reseeded Poisson streams.
  void Reset();

  // --- state (between windows; see the file comment) -------------------------------------------
  /// Appends the complete state (section "brain.network"). Allocates; not for the step loop.
  void SaveState(state::StateWriter& w) const;
  /// Reads and checks a state written by SaveState of a network built from the same spec: sizes,
  /// layout and every index are verified, so a state of another config or a corrupt one throws
  /// state::StateError naming the field (and the byte offset). Changes nothing.
  NetworkState ReadState(state::StateReader& r) const;
  /// Installs a state returned by ReadState. Throws std::invalid_argument, changing nothing, if it
  /// was read for a network of another layout.
  void CommitState(NetworkState&& s);
  /// ReadState, then CommitState: on a StateError the network is unchanged. Works on a fresh
  /// network and on one that has run; the thread count does not matter.
  void LoadState(state::StateReader& r);
  /// FNV-1a hash of everything that fixes the state's layout and meaning: step and window sizes,
  /// populations (model, size, ring), connectivity and delays, plastic rules (cut-offs, paths),
  /// devices and read-outs. Parameter values (weights, time constants, learning rates) are not
  /// in it; the service compares the config's hash for those.
  uint64_t LayoutFingerprint() const;

  // --- outputs ---------------------------------------------------------------------------------
  std::span<const SpikeRecord> window_spikes() const {
    return {window_spikes_.data(), static_cast<size_t>(n_window_spikes_)};
  }
  /// Read-out values (mV) in config order, sampled at the end of the last window.
  std::span<const double> readouts() const { return readout_values_; }
  int64_t current_step() const { return step_; }
  int64_t window_index() const { return step_ / spec_.steps_per_window; }

  // --- introspection ---------------------------------------------------------------------------
  const NetworkSpec& spec() const { return spec_; }
  int num_populations() const { return static_cast<int>(populations_.size()); }
  const Population& population(int p) const { return *populations_[p]; }
  const Projection& projection(int j) const { return projections_[j]; }
  int num_projections() const { return static_cast<int>(projections_.size()); }
  int num_neurons() const;
  int64_t num_synapses() const;
  /// Current weights of projection j (plastic: from the rule, in CSR order).
  std::span<const double> weights(int projection) const;
  /// Cumulative counters since Reset (spikes count multiplicity; events = synapse transmissions).
  int64_t spike_count(int pop) const { return spike_count_[pop]; }
  int64_t synaptic_events() const { return synaptic_events_; }
  /// Index of a device / read-out by name, or -1.
  int FindPoisson(const std::string& name) const;
  int FindReadout(const std::string& name) const;
  int num_poisson() const { return static_cast<int>(poisson_.size()); }
  const PoissonDevice& poisson(int d) const { return poisson_[d]; }

 private:
  void BuildProjection(Projection& proj, uint64_t stream_id);
  /// Rows of a kFixedIndegree projection (row_begin and post; see the rule in network_spec.h).
  void BuildFixedIndegree(Projection& proj, int n_pre, int n_post, uint64_t stream_id);
  struct Pool;
  /// Per-thread counter on its own cache line.
  struct alignas(64) EventCounter {
    int64_t n{0};
  };
  /// Poisson input, injections and integration of step k for population `p`.
  void EvolvePopulation(int p, int64_t k);
  /// One window serially on the calling thread, timing each population (integration plus the
  /// deliveries into it) into the pool's per-population cost averages.
  void RunMeasuredWindow();
  /// Replaces the thread split by the greedy split of the measured costs if that is clearly
  /// better (between windows; the results do not depend on the split).
  void Resplit();
  /// The per-population cost guess used before anything is measured (arbitrary units).
  std::vector<double> EstimatedCosts() const;
  /// Greedy split of `cost` (per population) over load.size() threads into `owner`: largest
  /// first onto the least loaded thread. `order` and `load` are scratch of n_pop and n_threads.
  static void GreedySplit(std::span<const double> cost, std::span<int> order,
                          std::span<double> load, std::span<int> owner);
  /// The largest per-thread sum of `cost` under `owner` (`load`: scratch of n_threads).
  static double LargestLoad(std::span<const double> cost, std::span<const int> owner,
                            std::span<double> load);
  /// Teaching stamps, plastic updates and delivery of the spikes of step k into population `post`.
  void DeliverInto(int post, int64_t k, int64_t* events);
  /// Appends the spikes of step k to the window record and advances the read-outs (thread 0).
  void RecordStep(int64_t k);
  void RunWindowPart(int thread);
  /// Per population of `thread`: the deliveries of the spikes of steps [deliver_from, deliver_to),
  /// then the integration of steps [evolve_from, evolve_to); with `timed`, each population's time
  /// is added to the pool's window_ns.
  void BatchPart(int thread, int64_t deliver_from, int64_t deliver_to, int64_t evolve_from,
                 int64_t evolve_to, bool timed);
  const StepSpikes& Spikes(int pop, int64_t k) const;
  /// Adds m * w_e to the post ring at step k + D_e for every synapse e of row `pre`; returns the
  /// number of synapses.
  int64_t DeliverSpike(const Projection& proj, int32_t pre, uint16_t m, int64_t k, const double* w);

  /// rate_Hz, mu and p0 of source i: the one place that derives mu and p0 from a rate, so that a
  /// restored device draws exactly as the saved one.
  void SetRate(PoissonDevice& dev, size_t i, double rate_Hz) const;

  // Model (fixed at construction; the components' own model parts are inside them).
  NetworkSpec spec_;
  std::vector<std::unique_ptr<Population>> populations_;  ///< model and state (Population::State)
  std::vector<Projection> projections_;
  std::vector<std::unique_ptr<PfPcPlasticity>> pfpc_;  ///< model and state (State)
  std::vector<std::unique_ptr<MfVnPlasticity>> mfvn_;  ///< model and state (State)
  std::vector<int> teaching_projections_;  ///< port-3 projections, processed first (step c)
  std::vector<int> other_projections_;     ///< step d
  /// Per projection: the plastic projections onto the same post population (config order), the
  /// receivers of its teaching stamps in step c. Rebuilt by Reset().
  std::vector<std::vector<int>> stamp_receivers_;
  std::vector<PoissonDevice> poisson_;      ///< model and state (rates, streams)
  std::vector<Readout> readouts_;           ///< model and state (filter)
  std::vector<std::vector<int>> incoming_;  ///< per post population: port-3, then other projections

  // Execution (not state): per-step scratch, thread split, worker pool.
  /// Spikes of step k (index (k & spike_slot_mask_) * n_pop + pop): the last two batches, so that
  /// one thread can deliver a batch while another writes the next. Every step's spikes are
  /// delivered within the window, so nothing here outlives a window.
  std::vector<StepSpikes> step_spikes_;
  int spike_slot_mask_{1};
  /// Steps per batch of the pool: the smallest synaptic delay in steps (1 if a Poisson target has
  /// inputs; see the constructor).
  int batch_steps_{1};
  std::vector<int> owner_;                   ///< per population: its thread
  std::vector<EventCounter> thread_events_;  ///< per thread: events of the running window (0
                                             ///< between windows)
  std::unique_ptr<Pool> pool_;               ///< worker threads 1.. (null for one thread)
  std::vector<double> measured_ns_;          ///< RunMeasuredWindow scratch, per population

  // State (besides that inside the populations, rules, devices and read-outs above).
  std::vector<double> readout_values_;
  std::vector<SpikeRecord> window_spikes_;  ///< preallocated; the first n_window_spikes_ are valid
  int n_window_spikes_{0};
  std::vector<SpikeInjection> injections_;  ///< preallocated queue, sorted at AdvanceWindow
  int n_injections_{0};
  int64_t step_{0};
  std::vector<int64_t> spike_count_;
  int64_t synaptic_events_{0};
};

}  // namespace vorloop::brain
