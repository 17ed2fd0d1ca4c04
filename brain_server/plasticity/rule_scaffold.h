// Internal to brain_server/plasticity/ (not part of the public API): what the two rules share.
//   * the small numerics of their hot paths (inline: called per stamp or per synapse);
//   * the per-lag table builders (tables.cpp) and the construction checks (rule_common.cpp);
//   * the scaffold of both updates: the contract checks and bookkeeping that RecordComplexSpike /
//     RecordTeaching and both OnPreSpike run before and after their rule-specific part, and the
//     closing of expired LTD windows (README "Closing windows early");
//   * the state I/O of RuleState (rule_common.cpp).
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "brain_server/plasticity/plasticity.h"
#include "common/state/state_io.h"

namespace vorloop::brain::detail {

// ---- numerics ----------------------------------------------------------------------------------

inline double Clip(double w, double lo, double hi) { return std::min(std::max(w, lo), hi); }

// Dot product with four independent partial sums: the kernel read-out is on the critical path of
// every LTD event, and a single accumulator would chain all 11 additions.
inline double Dot(const double* a, const double* b, int n) {
  double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;
  int i = 0;
  for (; i + 4 <= n; i += 4) {
    s0 += a[i] * b[i];
    s1 += a[i + 1] * b[i + 1];
    s2 += a[i + 2] * b[i + 2];
    s3 += a[i + 3] * b[i + 3];
  }
  for (; i < n; ++i) s0 += a[i] * b[i];
  return (s0 + s1) + (s2 + s3);
}

// The P read-out of a cos² state: row · (P, Q, R).
inline double Dot3(const double* row, const double* pqr) {
  return row[0] * pqr[0] + row[1] * pqr[1] + row[2] * pqr[2];
}

// Width of a row of the cos² advance table (see BuildCosTables).
inline constexpr int kCosAdvanceWidth = 5;

// Advances a cos² state (P, Q, R) in place by `lag` ticks; beyond the cut-off the state becomes 0.
inline void AdvanceCos(const LagTables& t, int64_t lag, double* pqr) {
  if (lag > t.cutoff_ticks) {
    pqr[0] = pqr[1] = pqr[2] = 0.0;
    return;
  }
  const double* a = &t.advance[static_cast<size_t>(lag) * kCosAdvanceWidth];
  const double p = pqr[0], q = pqr[1], r = pqr[2];
  pqr[0] = a[0] * p + a[1] * q - a[2] * r;
  pqr[1] = a[0] * q + a[1] * p + a[2] * r;
  pqr[2] = a[3] * r + a[4] * (p - q);
}

// ---- tables (tables.cpp) -----------------------------------------------------------------------

/// PF–PC tables: state (E, C_1..C_m, S_1..S_m), dim 1 + 2m (docs/model.md §5.1).
LagTables BuildPfPcTables(const PfPcParams& p);
/// Tables of one cos² trace family (n, τ): state (P, Q, R), advance rows of kCosAdvanceWidth.
LagTables BuildCosTables(double n, double tau_ms, double h_ms, bool emulate);

// ---- construction (rule_common.cpp) ------------------------------------------------------------

/// Throws std::invalid_argument "<type>.<field>: value <value> is invalid; expected <expected>".
[[noreturn]] void Bad(const char* type, const char* field, double value,
                      const std::string& expected);
void ValidateTopology(const char* type, const CsrTopology& topo, int n_post);
void ValidateInitialWeight(const char* type, double w_init_nS, double w_min_nS, double w_max_nS);
/// Dense map (pre, post) → synapse index; false if the projection has multapses, too many pairs
/// (> 2^26) or fewer than one synapse per 8 pairs.
bool BuildPairMap(const CsrTopology& topo, int n_pre, int n_post, std::vector<int32_t>* pair);
/// Ring capacity for one postsynaptic cell: every stamp that an open window can still need lies in
/// the last cutoff+1 ticks (README "Closing windows early"), and a ring entry holds one distinct
/// tick.
int RingCapacity(int64_t cutoff_ticks);
/// The initial RuleState: no spikes, no stamps, every weight w_init_nS; rings of `ring_capacity`
/// per cell if `rings`, else none.
void InitRuleState(size_t n_pre, size_t n_syn, int n_post, double w_init_nS, bool rings,
                   int ring_capacity, RuleState* s);

// ---- the update scaffold -----------------------------------------------------------------------

/// Start of RecordComplexSpike / RecordTeaching: the contract check (cell in range, stamps
/// non-decreasing). A refused stamp is counted and not applied.
inline bool AcceptStamp(RuleState& s, int32_t post, int n_post, int64_t stamp_tick) {
  if (post < 0 || post >= n_post || stamp_tick < s.latest_stamp) {
    ++s.rejected_calls;
    return false;
  }
  s.latest_stamp = stamp_tick;
  return true;
}

/// An accepted presynaptic spike as both OnPreSpike start from it.
struct PreSpike {
  size_t g;        ///< presynaptic neuron
  int32_t b, e;    ///< its synapses [b, e) in CSR order
  int spikes;      ///< spikes the event counts (the multiplicity if counted, else 1)
  int64_t lo, hi;  ///< the LTD window (lo, hi]: lo = t_last, hi = min(t, lo + cut-off)
};

/// Start of both OnPreSpike: the contract checks (neuron in range; spike ticks >= 1,
/// non-decreasing and >= latest stamp - 1; at least one spike). Sets *row to the row's weights
/// (empty for a neuron out of range), which are what a refused call transmits. Returns false for
/// a refused call (counted, not applied).
inline bool BeginPreSpike(RuleState& s, const CsrTopology& topo, int n_pre, int32_t pre,
                          int64_t t_tick, int multiplicity, bool counts_multiplicity,
                          int64_t cutoff_ticks, PreSpike* spike, std::span<const double>* row) {
  if (pre < 0 || pre >= n_pre) {
    ++s.rejected_calls;
    *row = {};
    return false;
  }
  const size_t g = static_cast<size_t>(pre);
  const int32_t b = topo.row_begin[g];
  const int32_t e = topo.row_begin[g + 1];
  *row = std::span<const double>(s.w_nS.data() + b, static_cast<size_t>(e - b));
  const int spikes = counts_multiplicity ? multiplicity : 1;
  if (t_tick < 1 || t_tick < s.t_last[g] || t_tick < s.latest_stamp - 1 || spikes < 1 ||
      t_tick < s.latest_spike) {
    ++s.rejected_calls;
    return false;
  }
  s.latest_spike = t_tick;
  const int64_t lo = s.t_last[g];
  *spike = PreSpike{g, b, e, spikes, lo, std::min(t_tick, lo + cutoff_ticks)};
  return true;
}

/// End of both OnPreSpike (with an LTD window): the spike at t_last opens the neuron's new
/// window, which moves to the tail of the open list (t_last is the newest).
inline void ReopenWindow(RuleState& s, int32_t pre) {
  const size_t g = static_cast<size_t>(pre);
  if (s.window_open[g]) s.open.Unlink(pre);
  s.window_open[g] = 1;
  s.open.AppendToTail(pre);
}

/// Closes, oldest first, every open window whose end t_last + cut-off is before `tick`:
/// apply(pre, lo) applies that neuron's pending changes (lo = its t_last). Exact (README "Closing
/// windows early"): the literal rule applies exactly these changes, in this order, at that
/// neuron's next spike, later stamps fall beyond the cut-off, and the weight is not read between.
template <class Apply>
inline void CloseWindowsBefore(RuleState& s, int64_t cutoff_ticks, int64_t tick, Apply&& apply) {
  while (s.open.head >= 0 && s.t_last[static_cast<size_t>(s.open.head)] + cutoff_ticks < tick) {
    const int32_t pre = s.open.head;
    const size_t g = static_cast<size_t>(pre);
    apply(pre, s.t_last[g]);
    s.window_open[g] = 0;
    s.open.Unlink(pre);
  }
}

/// Sparse path: index of the first entry of the ring of `post` with tick > lo_tick (entries hold
/// increasing ticks; the oldest kept is n_written - ring_capacity).
inline int64_t RingFirstAfter(const RuleState& s, int ring_capacity, int32_t post,
                              int64_t lo_tick) {
  const int64_t n = s.n_written[static_cast<size_t>(post)];
  const int64_t oldest = std::max<int64_t>(0, n - ring_capacity);
  const size_t base = static_cast<size_t>(post) * static_cast<size_t>(ring_capacity);
  const int64_t mask = ring_capacity - 1;
  int64_t i = n - 1;
  while (i >= oldest && s.ring_tick[base + static_cast<size_t>(i & mask)] > lo_tick) --i;
  return i + 1;
}

// ---- state I/O (rule_common.cpp) ---------------------------------------------------------------

/// Largest tick a loaded state may hold: far from overflow in every tick sum of the rules.
inline constexpr int64_t kMaxStateTick = int64_t{1} << 62;

/// Reads the array `field` into *out, whose size must be that of `model` (the model fixes it).
template <class T>
void ReadSized(state::StateReader& r, const std::string& field, const std::vector<T>& model,
               std::vector<T>* out) {
  out->resize(model.size());
  r.GetVec(field, out);
}

/// What the checks of a loaded RuleState need of the model.
struct RuleShape {
  int n_pre;
  int64_t cutoff_ticks;  ///< of the presynaptic trace (the LTD window length)
  int ring_capacity;
};

/// Writes `s` under "<prefix>.*".
void SaveRuleState(state::StateWriter& w, const std::string& prefix, const RuleState& s);
/// Reads a RuleState saved by SaveRuleState into *out, with the sizes of `model` (the rule's
/// current state), and checks every index and the invariants the update code relies on (open
/// list, window bounds, rings, log), so that a corrupt state is refused instead of read out of
/// bounds. Throws state::StateError naming the field.
void ReadRuleState(state::StateReader& r, const std::string& prefix, const RuleState& model,
                   const RuleShape& shape, RuleState* out);

}  // namespace vorloop::brain::detail
