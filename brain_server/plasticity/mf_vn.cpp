// MF→VN plasticity, stdp_cos_synapse with the VN teaching trace (docs/model.md §5.2): construction,
// the teaching trace, the two update entry points (on the shared scaffold of rule_scaffold.h), the
// pre-side LTD of a window on both paths, and the state I/O.
#include <algorithm>
#include <cstdint>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "brain_server/plasticity/plasticity.h"
#include "brain_server/plasticity/rule_scaffold.h"

namespace vorloop::brain {

using namespace detail;

MfVnPlasticity::MfVnPlasticity(const MfVnParams& p, CsrTopology topo, int n_post, double w_init_nS)
    : p_(p), topo_(std::move(topo)), n_pre_(0), n_post_(n_post), ring_capacity_(0) {
  p_.Validate();
  ValidateTopology("MfVnPlasticity", topo_, n_post);
  ValidateInitialWeight("MfVnPlasticity", w_init_nS, p_.w_min_nS, p_.w_max_nS);
  n_pre_ = static_cast<int>(topo_.row_begin.size()) - 1;
  pre_ = BuildCosTables(p_.n_s, p_.tau_s_ms, p_.h_ms, p_.emulate_luts);
  post_ = BuildCosTables(p_.n_v, p_.tau_v_ms, p_.h_ms, p_.emulate_luts);
  dense_ = p_.mfvn_pre_side_ltd && BuildPairMap(topo_, n_pre_, n_post, &pair_syn_);
  ltd_by_lag_.assign(static_cast<size_t>(pre_.cutoff_ticks) + 1, 0.0);
  ring_capacity_ = RingCapacity(pre_.cutoff_ticks);
  const size_t n_pre = static_cast<size_t>(n_pre_);
  const size_t n_syn = topo_.post.size();
  InitRuleState(n_pre, n_syn, n_post, w_init_nS, true, ring_capacity_, &st_);
  if (dense_) st_.log.Init(pre_.cutoff_ticks, n_post);
  st_.x.assign(n_pre * 3, 0.0);
  st_.dw_pending_nS.assign(n_syn, 0.0);
  st_.ring_pqr.assign(st_.ring_tick.size() * 3, 0.0);
  st_.k_post_tick.assign(static_cast<size_t>(n_post), -1);
  st_.k_post.assign(static_cast<size_t>(n_post), 0.0);
}

double MfVnPlasticity::KernelPre(int64_t lag_ticks) const {
  if (lag_ticks < 0 || lag_ticks > pre_.cutoff_ticks) return 0.0;
  return pre_.readout[static_cast<size_t>(lag_ticks) * 3];
}

double MfVnPlasticity::KernelPost(int64_t lag_ticks) const {
  if (lag_ticks < 0 || lag_ticks > post_.cutoff_ticks) return 0.0;
  return post_.readout[static_cast<size_t>(lag_ticks) * 3];
}

double MfVnPlasticity::TeachingTrace(int32_t post, int64_t t_tick) const {
  if (post < 0 || post >= n_post_) return 0.0;
  const size_t p = static_cast<size_t>(post);
  const int64_t n = st_.n_written[p];
  const int64_t oldest = std::max<int64_t>(0, n - ring_capacity_);
  const size_t base = p * static_cast<size_t>(ring_capacity_);
  const int64_t mask = ring_capacity_ - 1;
  // The latest snapshot strictly earlier than t (docs/model.md §5.2: K_post excludes zero-lag
  // pairs).
  for (int64_t i = n - 1; i >= oldest; --i) {
    const size_t slot = base + static_cast<size_t>(i & mask);
    const int64_t tau = st_.ring_tick[slot];
    if (tau >= t_tick) continue;
    const int64_t lag = t_tick - tau;
    if (lag > post_.cutoff_ticks) return 0.0;
    return Dot3(&post_.readout[static_cast<size_t>(lag) * 3], &st_.ring_pqr[slot * 3]);
  }
  return 0.0;
}

// LTD of every teaching stamp τ of `post` with lo < τ ≤ hi: w ← clip(w − A_minus·P_s(τ)), P_s(τ) =
// the MF trace at lo advanced to τ. A stamp at τ = t_s is a zero-lag pair: the new spike is not yet
// in x, as in the module.
inline double MfVnPlasticity::ApplyWindowLtd(int32_t post, int64_t lo_tick, int64_t hi_tick,
                                             const double* x, double w) const {
  const int64_t n = st_.n_written[static_cast<size_t>(post)];
  const size_t base = static_cast<size_t>(post) * static_cast<size_t>(ring_capacity_);
  const int64_t mask = ring_capacity_ - 1;
  for (int64_t i = RingFirstAfter(st_, ring_capacity_, post, lo_tick); i < n; ++i) {
    const size_t slot = base + static_cast<size_t>(i & mask);
    const int64_t tau = st_.ring_tick[slot];
    if (tau > hi_tick) break;
    const double p_s = Dot3(&pre_.readout[static_cast<size_t>(tau - lo_tick) * 3], x);
    for (int32_t c = 0; c < st_.ring_count[slot]; ++c)
      w = Clip(w - p_.a_minus * p_s, p_.w_min_nS, p_.w_max_nS);
  }
  return w;
}

// The pre-side LTD of the stamps in (lo, hi] on all synapses of `pre` (after their deferred
// change). Dense path: one chronological walk over the log of all VNs' stamps (per synapse the
// literal order).
void MfVnPlasticity::LtdOfWindow(int32_t pre, int64_t lo_tick, int64_t hi_tick) {
  const size_t g = static_cast<size_t>(pre);
  const double* x = &st_.x[g * 3];
  if (!dense_) {
    for (int32_t j = topo_.row_begin[g]; j < topo_.row_begin[g + 1]; ++j) {
      const size_t sj = static_cast<size_t>(j);
      const int32_t post = topo_.post[sj];
      if (st_.newest_tick[static_cast<size_t>(post)] > lo_tick) {
        st_.w_nS[sj] = ApplyWindowLtd(post, lo_tick, hi_tick, x, st_.w_nS[sj]);
      }
    }
    return;
  }
  const int32_t* pair = &pair_syn_[g * static_cast<size_t>(n_post_)];
  // Local pointers, as in PfPcPlasticity::ApplyLogLtd.
  const int64_t* const log_tick = st_.log.tick.data();
  const int32_t* const log_post = st_.log.post.data();
  const int32_t* const log_count = st_.log.count.data();
  const double* const readout = pre_.readout.data();
  double* const w_nS = st_.w_nS.data();
  const double a_minus = p_.a_minus, w_min = p_.w_min_nS, w_max = p_.w_max_nS;
  const size_t capacity = static_cast<size_t>(st_.log.capacity());
  const int64_t written = st_.log.written();
  int64_t i = st_.log.FirstAfter(lo_tick);
  if (i >= written) return;
  size_t slot = st_.log.Slot(i);
  // The LTD step A_minus·P_s(τ) depends only on the lag τ − lo: computed once per lag of the
  // window (there are many more stamps than lags), with the same operations as per stamp.
  const int64_t first_lag = log_tick[slot] - lo_tick;
  const int64_t last_lag = std::min(hi_tick, st_.log.latest_tick()) - lo_tick;
  double* const ltd = ltd_by_lag_.data();
  for (int64_t L = std::max<int64_t>(first_lag, 0); L <= last_lag; ++L)
    ltd[L] = a_minus * Dot3(&readout[static_cast<size_t>(L) * 3], x);
  for (; i < written; ++i) {
    const int64_t tau = log_tick[slot];
    if (tau > hi_tick) break;
    const int32_t j = pair[log_post[slot]];
    if (j >= 0) {
      const double d = ltd[tau - lo_tick];
      double w = Clip(w_nS[j] - d, w_min, w_max);
      for (int32_t c = 1, n = log_count[slot]; c < n; ++c) w = Clip(w - d, w_min, w_max);
      w_nS[j] = w;
    }
    if (++slot == capacity) slot = 0;
  }
}

// Same identity as PfPcPlasticity::CloseWindowsBefore: the deferred change Δw_p and the window LTDs
// are applied now (in the literal order) instead of at the next MF spike; Δw_p is then 0 so the
// next spike adds nothing.
void MfVnPlasticity::CloseWindowsBefore(int64_t tick) {
  detail::CloseWindowsBefore(st_, pre_.cutoff_ticks, tick, [this](int32_t pre, int64_t lo) {
    const size_t g = static_cast<size_t>(pre);
    for (int32_t j = topo_.row_begin[g]; j < topo_.row_begin[g + 1]; ++j) {
      const size_t sj = static_cast<size_t>(j);
      st_.w_nS[sj] = Clip(st_.w_nS[sj] + st_.dw_pending_nS[sj], p_.w_min_nS, p_.w_max_nS);
      st_.dw_pending_nS[sj] = 0.0;
    }
    LtdOfWindow(pre, lo, lo + pre_.cutoff_ticks);
  });
}

void MfVnPlasticity::RecordTeaching(int32_t post, int64_t stamp_tick) {
  if (!AcceptStamp(st_, post, n_post_, stamp_tick)) return;
  if (p_.mfvn_pre_side_ltd) CloseWindowsBefore(stamp_tick - 1);
  const size_t p = static_cast<size_t>(post);
  st_.k_post_tick[p] = -1;
  if (dense_) st_.log.Append(post, stamp_tick);
  const size_t base = p * static_cast<size_t>(ring_capacity_);
  const int64_t mask = ring_capacity_ - 1;
  const int64_t n = st_.n_written[p];
  double pqr[3] = {0.0, 0.0, 0.0};
  if (n > 0) {
    const size_t last = base + static_cast<size_t>((n - 1) & mask);
    std::copy_n(&st_.ring_pqr[last * 3], 3, pqr);
    AdvanceCos(post_, stamp_tick - st_.newest_tick[p], pqr);
  }
  pqr[0] += 1.0;
  size_t slot;
  if (n > 0 && st_.newest_tick[p] == stamp_tick) {  // a second teaching event at the same tick
    slot = base + static_cast<size_t>((n - 1) & mask);
    ++st_.ring_count[slot];
  } else {
    slot = base + static_cast<size_t>(n & mask);
    st_.ring_tick[slot] = stamp_tick;
    st_.ring_count[slot] = 1;
    ++st_.n_written[p];
    st_.newest_tick[p] = stamp_tick;
  }
  std::copy_n(pqr, 3, &st_.ring_pqr[slot * 3]);
}

std::span<const double> MfVnPlasticity::OnPreSpike(int32_t pre, int64_t t_tick, int multiplicity) {
  std::span<const double> row;
  PreSpike s;
  if (!BeginPreSpike(st_, topo_, n_pre_, pre, t_tick, multiplicity, p_.counts_multiplicity,
                     pre_.cutoff_ticks, &s, &row)) {
    return row;
  }
  const size_t g = s.g;
  const int32_t b = s.b, e = s.e;
  const int spikes = s.spikes;
  const int64_t lo = s.lo, hi = s.hi;
  double* x = &st_.x[g * 3];
  const bool scan = p_.mfvn_pre_side_ltd && st_.window_open[g] != 0;
  const double lo_w = p_.w_min_nS, hi_w = p_.w_max_nS;
  // 1. deferred change of the previous spike, 2. LTD of the new teaching stamps vs earlier MF
  // spikes.
  for (int32_t j = b; j < e; ++j) {
    const size_t sj = static_cast<size_t>(j);
    st_.w_nS[sj] = Clip(st_.w_nS[sj] + st_.dw_pending_nS[sj], lo_w, hi_w);
  }
  if (scan) LtdOfWindow(pre, lo, hi);
  // 3. advance the MF trace and add the spike(s).
  AdvanceCos(pre_, lo == 0 ? pre_.cutoff_ticks + 1 : t_tick - lo, x);
  x[0] += static_cast<double>(spikes);
  // 4. Δw_p = A_plus − A_minus·K_post(t); the extra spikes of a multiplicity event apply it at
  // once.
  for (int32_t j = b; j < e; ++j) {
    const size_t sj = static_cast<size_t>(j);
    const size_t post = static_cast<size_t>(topo_.post[sj]);
    if (st_.k_post_tick[post] != t_tick) {
      st_.k_post[post] = TeachingTrace(static_cast<int32_t>(post), t_tick);
      st_.k_post_tick[post] = t_tick;
    }
    const double dw = p_.a_plus - p_.a_minus * st_.k_post[post];
    st_.dw_pending_nS[sj] = dw;
    for (int r = 1; r < spikes; ++r) st_.w_nS[sj] = Clip(st_.w_nS[sj] + dw, lo_w, hi_w);
  }
  // 5.
  st_.t_last[g] = t_tick;
  if (p_.mfvn_pre_side_ltd) ReopenWindow(st_, pre);
  return row;
}

void MfVnPlasticity::SaveState(state::StateWriter& w, const std::string& prefix) const {
  SaveRuleState(w, prefix, st_);
  w.PutVec(prefix + ".x", st_.x);
  w.PutVec(prefix + ".dw_pending_nS", st_.dw_pending_nS);
  w.PutVec(prefix + ".ring_pqr", st_.ring_pqr);
  w.PutVec(prefix + ".k_post_tick", st_.k_post_tick);
  w.PutVec(prefix + ".k_post", st_.k_post);
}

MfVnPlasticity::State MfVnPlasticity::ReadState(state::StateReader& r,
                                                const std::string& prefix) const {
  State s;
  ReadRuleState(r, prefix, st_, RuleShape{n_pre_, pre_.cutoff_ticks, ring_capacity_}, &s);
  ReadSized(r, prefix + ".x", st_.x, &s.x);
  ReadSized(r, prefix + ".dw_pending_nS", st_.dw_pending_nS, &s.dw_pending_nS);
  ReadSized(r, prefix + ".ring_pqr", st_.ring_pqr, &s.ring_pqr);
  ReadSized(r, prefix + ".k_post_tick", st_.k_post_tick, &s.k_post_tick);
  ReadSized(r, prefix + ".k_post", st_.k_post, &s.k_post);
  return s;
}

}  // namespace vorloop::brain
