// The two long-term plasticity rules of the cerebellar VOR model (docs/model.md §5):
//   PfPcPlasticity  — `stdp_sin_synapse`, PF→PC, LTD driven by complex spikes (docs/model.md §5.1);
//   MfVnPlasticity  — `stdp_cos_synapse` + VN teaching trace, MF→VN, LTD driven by PC spikes
//   (docs/model.md §5.2).
//
// Time is integer ticks of h (default 0.5 ms). A spike emitted in neural step k has tick k+1 (time
// (k+1)·h); a teaching stamp (τ_CS, τ_T) is the teaching spike's tick + 1 (spike time + 0.5 ms,
// docs/model.md §5 preamble). Weights are NEST weight units (nS) and live in CSR order of the
// projection: row = presynaptic neuron, entries = its targets (docs/model.md §4.1 order is the
// caller's business).
//
// Calling contract (the brain's per-step schedule, docs/model.md §5 preamble): after neural step k,
//   1. Record*() for every teaching event of step k (stamp tick k+2),
//   2. OnPreSpike() for every presynaptic spike of step k (tick k+1).
// Stamps are non-decreasing over all calls of one object, spike ticks are ≥ 1 and non-decreasing
// over all calls, and every OnPreSpike tick is ≥ (latest recorded stamp − 1). Calls that break this
// contract are not applied and are counted in rejected_calls() (a hot path never throws).
//
// Representation (why it is exact, see README.md): a trace that depends only on the presynaptic
// train is kept once per presynaptic neuron; per synapse only w (and Δw_p for MF–VN). Kernel and
// advance factors are tabulated per tick lag up to the history cut-off of docs/model.md §5.4
// (beyond it a trace is exactly zero). Teaching stamps live in one chronological log of all
// postsynaptic cells (or, for projections with multapses, one ring per cell); LTD windows that can
// no longer receive stamps are applied early, which bounds that storage by the cut-off. weights()
// may therefore show a change before the literal rule would apply it; transmitted weights are
// identical.
//
// Model and state: a rule object holds its model (parameters, topology, per-lag tables, pair map;
// fixed at construction) and its mutable state, grouped in one struct (PfPcPlasticity::State,
// MfVnPlasticity::State, both extending RuleState). SaveState writes the state; ReadState parses
// and checks one against the model without changing anything; CommitState installs it. A restored
// object continues bit-identically.
//
// Threads: an object is not thread-safe; all calls from one thread. Nothing allocates after
// construction (except the state I/O: SaveState, ReadState, CommitState).
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <utility>
#include <vector>

namespace vorloop::state {
class StateWriter;
class StateReader;
}  // namespace vorloop::state

namespace vorloop::brain {

/// Tick value meaning "no stamp yet" (far below any real tick, and far from overflow).
inline constexpr int64_t kNoStamp = INT64_MIN / 4;

/// The presynaptic neurons whose LTD window is still open, oldest t_last first: a doubly linked
/// list threaded through two index arrays (sized once; no allocation afterwards). Shared by both
/// rules.
struct OpenWindowList {
  std::vector<int32_t> prev, next;  // -1: none
  int32_t head{-1}, tail{-1};
  void Reset(size_t n_pre) {
    prev.assign(n_pre, -1);
    next.assign(n_pre, -1);
    head = tail = -1;
  }
  void Unlink(int32_t pre);
  void AppendToTail(int32_t pre);
};

/// Parameters of `stdp_sin_synapse` (docs/model.md §5.1 table; defaults are the script values).
struct PfPcParams {
  int exponent{10};        ///< n, even integer in [2, 20] (paper: 20).
  double peak_ms{100.0};   ///< T_p, lag τ_CS − t_PF of the kernel maximum.
  double a_plus{1.4e-5};   ///< LTP per PF spike [nS], applied at the next PF spike of the synapse.
  double a_minus{8.0e-5};  ///< LTD scale per complex spike [nS].
  double w_min_nS{0.0};    ///< lower clip.
  double w_max_nS{0.010};  ///< upper clip.
  /// docs/model.md §3.1 switch: a multiplicity-m event counts as m spikes.
  bool counts_multiplicity{false};
  bool emulate_luts{
      /// docs/model.md §5.4: floor-quantised exp table, 2^20 trig table, float kernels.
      false};
  double h_ms{0.5};  ///< length of one tick.
  /// Throws std::invalid_argument naming the field, its value and the allowed range.
  void Validate() const;
};

/// Parameters of `stdp_cos_synapse` (synapse side, docs/model.md §5.2) and of the VN teaching trace
/// (neuron side).
struct MfVnParams {
  double n_s{2.0};         ///< synapse-side exponent (decay rate n_s/τ_s).
  double tau_s_ms{5.0};    ///< synapse-side width τ_s (MF before teaching); kernel zero at τ_s.
  double n_v{2.0};         ///< VN-side exponent.
  double tau_v_ms{10.0};   ///< VN-side width τ_v (teaching before MF).
  double a_plus{9.0e-7};   ///< LTP per MF spike [nS] (deferred to the next MF spike).
  double a_minus{1.0e-5};  ///< LTD scale [nS].
  double w_min_nS{0.0005};
  double w_max_nS{0.007};
  /// docs/model.md §5.2 caveat / Q2: off = no MF-before-teaching LTD.
  bool mfvn_pre_side_ltd{true};
  bool counts_multiplicity{false};
  bool emulate_luts{false};
  double h_ms{0.5};
  void Validate() const;
};

/// Synapses of one projection in CSR order: the targets of presynaptic neuron i are
/// post[row_begin[i] .. row_begin[i+1]). row_begin.size() == n_pre + 1.
struct CsrTopology {
  std::vector<int32_t> row_begin;
  std::vector<int32_t> post;
};

/// Per-lag tables of one trace family, shared by the rules. Built once from the parameters.
struct LagTables {
  int dim{0};  ///< state size (1 + 2m for PF–PC, 3 for P, Q, R).
  int64_t cutoff_ticks{
      0};  ///< largest lag whose decay exponent is ≤ 20 (docs/model.md §5.4); beyond: trace = 0.
  std::vector<double> advance;  ///< (cutoff_ticks+1) × dim factors of the state advance by a lag.
  std::vector<double> readout;  ///< (cutoff_ticks+1) × dim: kernel read-out a(lag) = row · state.
};

/// Chronological log of the teaching stamps of all postsynaptic cells of one projection (a building
/// block of both rules). It keeps every stamp of the last cutoff_ticks+1 ticks: capacity
/// (cutoff_ticks+2)·n_post entries, one per cell and tick; a repeated stamp of a cell at the same
/// tick raises that entry's count. Stamps must be appended in non-decreasing tick order. Nothing
/// allocates after Init.
class StampLog {
 public:
  void Init(int64_t cutoff_ticks, int n_post);
  void Append(int32_t post, int64_t tick);
  /// Log index of the first entry with tick > `tick`; exact for ticks ≥ latest_tick() −
  /// (cutoff_ticks+1).
  int64_t FirstAfter(int64_t tick) const;
  int64_t written() const { return written_; }
  int64_t latest_tick() const { return latest_tick_; }
  size_t Slot(int64_t index) const { return static_cast<size_t>(index % capacity_); }
  int64_t capacity() const { return capacity_; }

  /// Writes the counters and the live entries under "<prefix>.log.*". Live are the entries with
  /// tick >= latest_tick() - cutoff_ticks: the rules read no others (an open window starts at
  /// t_last >= latest stamp - 1 - cutoff_ticks, see README), so older slots are not saved.
  void SaveState(state::StateWriter& w, const std::string& prefix) const;
  /// Reads a log saved by SaveState from a log of the same shape (cut-off, cells) and checks its
  /// consistency; the slots not saved get their initial values. Throws state::StateError.
  StampLog ReadState(state::StateReader& r, const std::string& prefix) const;

  std::vector<int64_t> tick;   ///< by slot
  std::vector<int32_t> post;   ///< by slot
  std::vector<int32_t> count;  ///< by slot

 private:
  /// Index of the first live entry (see SaveState).
  int64_t LiveBegin() const;

  int64_t capacity_{1};
  int64_t written_{0};
  int64_t latest_tick_{kNoStamp};
  std::vector<int64_t> count_upto_;  // [T mod (cutoff+2)]: entries with tick ≤ T, for recent T
  std::vector<int64_t> last_entry_;  // per cell: index of its newest entry
  std::vector<int64_t> last_tick_;   // per cell: tick of its newest entry
};

/// The mutable state both rules share. Per presynaptic neuron: its last spike and its LTD window;
/// per synapse: the weight; the teaching stamps still needed (the chronological log on the dense
/// path, per-cell rings otherwise); the contract bookkeeping.
struct RuleState {
  std::vector<int64_t> t_last;       ///< per presynaptic neuron: tick of its last spike (0: none)
  std::vector<uint8_t> window_open;  ///< per presynaptic neuron: 1 = stamps in (t_last, t_last +
                                     ///< cut-off] not yet applied
  OpenWindowList open;               ///< the neurons with an open window, oldest t_last first
  std::vector<double> w_nS;          ///< per synapse, CSR order
  StampLog log;                      ///< dense path: the stamps of all postsynaptic cells
  // Per postsynaptic neuron: a ring (capacity ring_capacity_) of distinct stamp ticks with their
  // counts (empty where the rule does not use it), entries written, newest stamp.
  std::vector<int64_t> ring_tick;
  std::vector<int32_t> ring_count;
  std::vector<int64_t> n_written;
  std::vector<int64_t> newest_tick;
  int64_t latest_stamp{kNoStamp};
  int64_t latest_spike{0};
  int64_t rejected_calls{0};
};

/// PF→PC plasticity (stdp_sin_synapse). Kernel K_PF(Δ) = F e^{−βΔ} sin^n(βΔ), Δ = τ_CS − t_PF > 0.
class PfPcPlasticity {
 public:
  /// RuleState plus, per presynaptic neuron (GrC), the trace (E, C_1..C_m, S_1..S_m) at t_last
  /// and whether the LTP quantum of its last spike is still to be applied.
  struct State : RuleState {
    std::vector<double> x;
    std::vector<uint8_t> ltp_pending;
  };

  /// Throws std::invalid_argument for bad parameters, topology or initial weight.
  PfPcPlasticity(const PfPcParams& p, CsrTopology topo, int n_post, double w_init_nS);

  /// Records a complex-spike stamp τ_CS (tick) of PC `post`. May apply the pending changes of
  /// presynaptic neurons whose LTD window (t_last, t_last + cut-off] has closed (exact, see
  /// README).
  void RecordComplexSpike(int32_t post, int64_t stamp_tick);
  /// Runs the rule for a spike of `pre` at tick t; returns the row's up-to-date weights (CSR order)
  /// to transmit. `multiplicity` is used only if counts_multiplicity.
  std::span<const double> OnPreSpike(int32_t pre, int64_t t_tick, int multiplicity);

  std::span<const double> weights() const { return st_.w_nS; }
  const CsrTopology& topology() const { return topo_; }
  const PfPcParams& params() const { return p_; }

  /// Writes the state under the fields "<prefix>.*" (e.g. prefix "proj.pf_pc").
  void SaveState(state::StateWriter& w, const std::string& prefix) const;
  /// Reads and checks a state saved by SaveState of a rule with the same model (sizes, cut-off,
  /// path); throws state::StateError naming the field and changes nothing.
  State ReadState(state::StateReader& r, const std::string& prefix) const;
  /// Installs a state returned by ReadState of this object (or of one with the same model).
  void CommitState(State&& s) noexcept { st_ = std::move(s); }
  const State& state() const { return st_; }
  /// K_PF at a lag of `lag_ticks` as used by the rule (tabulated; 0 for lag ≤ 0 or beyond the
  /// cut-off).
  double Kernel(int64_t lag_ticks) const;
  int64_t cutoff_ticks() const { return tables_.cutoff_ticks; }
  /// True if the projection has at most one synapse per (pre, post) pair and a dense pair map fits
  /// (≤ 2^26 pairs): then the LTD runs over one chronological log of all stamps (see README).
  bool uses_stamp_log() const { return dense_; }
  int64_t rejected_calls() const { return st_.rejected_calls; }

 private:
  double ApplyWindowLtd(int32_t post, int64_t lo_tick, int64_t hi_tick, const double* x,
                        double w) const;
  void ApplyLogLtd(int32_t pre, int64_t lo_tick, int64_t hi_tick);
  /// ltd_quantum_[L] = A_minus * a(t_last + L) for L in [first_lag, last_lag], a the kernel
  /// activity of the presynaptic trace x.
  void KernelActivities(const double* x, int64_t first_lag, int64_t last_lag);
  void LtdOfWindow(int32_t pre, int64_t lo_tick, int64_t hi_tick);
  void CloseWindowsBefore(int64_t tick);

  // Model (fixed at construction).
  PfPcParams p_;
  CsrTopology topo_;
  int n_pre_;
  int n_post_;
  LagTables tables_;
  std::vector<double> readout_by_coeff_;  // readout transposed: [coefficient][lag]
  // Dense path: synapse index of each (pre, post) pair (−1: none); the stamps of all PCs go into
  // st_.log. Sparse path: per-PC rings st_.ring_* of ring_capacity_ entries.
  bool dense_{false};
  bool full_rows_{false};  // every row is all n_post cells in order (all-to-all)
  std::vector<int32_t> pair_syn_;
  int ring_capacity_;
  // State.
  State st_;
  // Scratch (nothing carried between calls): A_minus·a(t_last + lag) of the window being applied.
  std::vector<double> ltd_quantum_;
};

/// MF→VN plasticity (stdp_cos_synapse and the VN teaching trace).
/// K_s(Δ) = e^{−n_s Δ/τ_s} cos²(1.5708 Δ/τ_s) (MF before teaching), K_v likewise with (n_v, τ_v).
class MfVnPlasticity {
 public:
  /// RuleState plus the MF trace (P_s, Q_s, R_s) at t_last per presynaptic neuron, the deferred
  /// change Δw_p per synapse, the teaching snapshots (P_v, Q_v, R_v) of the per-VN rings and the
  /// per-VN K_post cache (tick, value).
  struct State : RuleState {
    std::vector<double> x;
    std::vector<double> dw_pending_nS;
    std::vector<double> ring_pqr;
    std::vector<int64_t> k_post_tick;
    std::vector<double> k_post;
  };

  MfVnPlasticity(const MfVnParams& p, CsrTopology topo, int n_post, double w_init_nS);

  /// Records a teaching stamp τ_T (tick) of VN `post` and updates that VN's teaching trace.
  void RecordTeaching(int32_t post, int64_t stamp_tick);
  std::span<const double> OnPreSpike(int32_t pre, int64_t t_tick, int multiplicity);

  std::span<const double> weights() const { return st_.w_nS; }
  const CsrTopology& topology() const { return topo_; }
  const MfVnParams& params() const { return p_; }

  /// As PfPcPlasticity::SaveState / ReadState / CommitState.
  void SaveState(state::StateWriter& w, const std::string& prefix) const;
  State ReadState(state::StateReader& r, const std::string& prefix) const;
  void CommitState(State&& s) noexcept { st_ = std::move(s); }
  const State& state() const { return st_; }
  /// K_post(t) of VN `post` = Σ_{τ_T < t} K_v(t − τ_T) (uses the stored snapshots; t ≥ latest stamp
  /// − 1).
  double TeachingTrace(int32_t post, int64_t t_tick) const;
  /// Tabulated kernels, 0 beyond their cut-off: K_s(lag) and K_v(lag), lag in ticks ≥ 0.
  double KernelPre(int64_t lag_ticks) const;
  double KernelPost(int64_t lag_ticks) const;
  int64_t cutoff_pre_ticks() const { return pre_.cutoff_ticks; }
  /// True if the pre-side LTD runs over the stamp log (no multapses, ≤ 2^26 pairs, pre-side LTD
  /// on).
  bool uses_stamp_log() const { return dense_; }
  int64_t cutoff_post_ticks() const { return post_.cutoff_ticks; }
  int64_t rejected_calls() const { return st_.rejected_calls; }

 private:
  double ApplyWindowLtd(int32_t post, int64_t lo_tick, int64_t hi_tick, const double* x,
                        double w) const;
  void LtdOfWindow(int32_t pre, int64_t lo_tick, int64_t hi_tick);
  void CloseWindowsBefore(int64_t tick);

  // Model (fixed at construction).
  MfVnParams p_;
  CsrTopology topo_;
  int n_pre_;
  int n_post_;
  LagTables pre_;   // (n_s, τ_s): MF trace P_s, Q_s, R_s
  LagTables post_;  // (n_v, τ_v): VN teaching trace P_v, Q_v, R_v
  // Dense path (as PfPcPlasticity): pair map; st_.log holds all teaching stamps for the pre-side
  // LTD. The per-VN rings st_.ring_* (ring_capacity_ entries) hold the teaching snapshots (tick,
  // count, P_v, Q_v, R_v) on both paths.
  bool dense_{false};
  std::vector<int32_t> pair_syn_;
  int ring_capacity_;
  // State. Its K_post cache: K_post of VN p at tick k_post_tick[p] (all MF spikes of a step share
  // it); RecordTeaching invalidates its VN's entry.
  State st_;
  // Scratch (nothing carried between calls): A_minus·P_s(lo + lag) of the window being applied.
  std::vector<double> ltd_by_lag_;
};

}  // namespace vorloop::brain
