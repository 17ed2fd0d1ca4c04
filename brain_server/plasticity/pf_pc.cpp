// PF→PC plasticity, stdp_sin_synapse (docs/model.md §5.1): construction, the two update entry
// points (on the shared scaffold of rule_scaffold.h), the LTD of a window on both paths, and the
// state I/O.
#include <algorithm>
#include <cstdint>
#include <cstring>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "brain_server/fast_exp.h"
#include "brain_server/plasticity/plasticity.h"
#include "brain_server/plasticity/rule_scaffold.h"

// KernelActivities passes GCC vectors to the always-inlined Fma (fast_exp.h): no call with a
// vector argument crosses an ABI boundary, so g++'s note on the AVX calling convention (-Wpsabi)
// does not apply.
#pragma GCC diagnostic ignored "-Wpsabi"

namespace vorloop::brain {

using namespace detail;

namespace {

// w[j] = Clip(w[j] + a) for a row of weights: an LTP quantum. Add, max and min only (no FMA), so
// every clone gives the same bits.
__attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default"))) void AddClipped(
    int n, double a, double lo, double hi, double* __restrict w) {
  for (int j = 0; j < n; ++j) w[j] = std::min(std::max(w[j] + a, lo), hi);
}

}  // namespace

PfPcPlasticity::PfPcPlasticity(const PfPcParams& p, CsrTopology topo, int n_post, double w_init_nS)
    : p_(p), topo_(std::move(topo)), n_pre_(0), n_post_(n_post), ring_capacity_(0) {
  p_.Validate();
  ValidateTopology("PfPcPlasticity", topo_, n_post);
  ValidateInitialWeight("PfPcPlasticity", w_init_nS, p_.w_min_nS, p_.w_max_nS);
  n_pre_ = static_cast<int>(topo_.row_begin.size()) - 1;
  tables_ = BuildPfPcTables(p_);
  {
    const size_t rows = static_cast<size_t>(tables_.cutoff_ticks) + 1;
    const size_t dim = static_cast<size_t>(tables_.dim);
    readout_by_coeff_.assign(rows * dim, 0.0);
    for (size_t lag = 0; lag < rows; ++lag) {
      for (size_t c = 0; c < dim; ++c)
        readout_by_coeff_[c * rows + lag] = tables_.readout[lag * dim + c];
    }
    ltd_quantum_.assign(rows, 0.0);
  }
  dense_ = BuildPairMap(topo_, n_pre_, n_post, &pair_syn_);
  full_rows_ = true;
  for (int32_t i = 0; i < n_pre_ && full_rows_; ++i) {
    const int32_t b = topo_.row_begin[static_cast<size_t>(i)];
    full_rows_ = topo_.row_begin[static_cast<size_t>(i) + 1] - b == n_post;
    for (int32_t p = 0; p < n_post && full_rows_; ++p)
      full_rows_ = topo_.post[static_cast<size_t>(b + p)] == p;
  }
  ring_capacity_ = RingCapacity(tables_.cutoff_ticks);
  const size_t n_pre = static_cast<size_t>(n_pre_);
  // Dense path: one log of all stamps; every stamp an open window can need lies in the last
  // cut-off+1 ticks (see README). Sparse path: one ring per PC.
  InitRuleState(n_pre, topo_.post.size(), n_post, w_init_nS, !dense_, ring_capacity_, &st_);
  if (dense_) st_.log.Init(tables_.cutoff_ticks, n_post);
  st_.x.assign(n_pre * static_cast<size_t>(tables_.dim), 0.0);
  st_.ltp_pending.assign(n_pre, 0);
}

double PfPcPlasticity::Kernel(int64_t lag_ticks) const {
  if (lag_ticks <= 0 || lag_ticks > tables_.cutoff_ticks) return 0.0;
  // A single spike at lag 0 has the state (E, C_k, S_k) = (1, 1, 0).
  const int m = p_.exponent / 2;
  const double* out =
      &tables_.readout[static_cast<size_t>(lag_ticks) * static_cast<size_t>(tables_.dim)];
  double a = 0.0;
  for (int k = 0; k <= m; ++k) a += out[k];
  return a;
}

void PfPcPlasticity::RecordComplexSpike(int32_t post, int64_t stamp_tick) {
  if (!AcceptStamp(st_, post, n_post_, stamp_tick)) return;
  // Spikes still to come have ticks ≥ stamp − 1, so windows ending before that can be closed now.
  // This keeps every stamp an open window needs within the last cutoff+1 ticks, i.e. inside the
  // ring.
  CloseWindowsBefore(stamp_tick - 1);
  const size_t p = static_cast<size_t>(post);
  if (dense_) {
    st_.log.Append(post, stamp_tick);
    st_.newest_tick[p] = stamp_tick;
    return;
  }
  const size_t base = p * static_cast<size_t>(ring_capacity_);
  const int64_t mask = ring_capacity_ - 1;
  if (st_.newest_tick[p] == stamp_tick) {
    ++st_.ring_count[base + static_cast<size_t>((st_.n_written[p] - 1) & mask)];
    return;
  }
  const size_t slot = base + static_cast<size_t>(st_.n_written[p] & mask);
  st_.ring_tick[slot] = stamp_tick;
  st_.ring_count[slot] = 1;
  ++st_.n_written[p];
  st_.newest_tick[p] = stamp_tick;
}

std::span<const double> PfPcPlasticity::OnPreSpike(int32_t pre, int64_t t_tick, int multiplicity) {
  std::span<const double> row;
  PreSpike s;
  if (!BeginPreSpike(st_, topo_, n_pre_, pre, t_tick, multiplicity, p_.counts_multiplicity,
                     tables_.cutoff_ticks, &s, &row)) {
    return row;
  }
  const size_t g = s.g;
  const int32_t b = s.b, e = s.e;
  const int spikes = s.spikes;
  const int64_t lo = s.lo, hi = s.hi;
  const int dim = tables_.dim;
  double* x = &st_.x[g * static_cast<size_t>(dim)];
  const double a_plus = st_.ltp_pending[g] ? p_.a_plus : 0.0;
  const double lo_w = p_.w_min_nS, hi_w = p_.w_max_nS;
  // 1. pending LTP of the previous spike (one vectorisable pass), 2. the LTD of the new complex
  // spikes of the target PCs in chronological order. Per synapse this is the literal order LTP,
  // LTD, LTD, …
  if (a_plus != 0.0) AddClipped(e - b, a_plus, lo_w, hi_w, st_.w_nS.data() + b);
  if (st_.window_open[g]) LtdOfWindow(pre, lo, hi);
  // Extra spikes of a multiplicity event: each is a spike at the same tick, i.e. one more LTP
  // quantum.
  for (int r = 1; r < spikes; ++r) AddClipped(e - b, p_.a_plus, lo_w, hi_w, st_.w_nS.data() + b);
  // 3. advance the trace to t and add the spike(s).
  const int64_t lag = t_tick - lo;
  const int m = p_.exponent / 2;
  if (lo == 0 || lag > tables_.cutoff_ticks) {
    std::fill(x, x + dim, 0.0);
  } else {
    const double* a = &tables_.advance[static_cast<size_t>(lag) * static_cast<size_t>(dim)];
    x[0] *= a[0];
    for (int k = 1; k <= m; ++k) {
      const double c = x[k], s_k = x[m + k];
      x[k] = a[k] * c - a[m + k] * s_k;
      x[m + k] = a[k] * s_k + a[m + k] * c;
    }
  }
  for (int k = 0; k <= m; ++k) x[k] += static_cast<double>(spikes);
  st_.t_last[g] = t_tick;
  st_.ltp_pending[g] = 1;
  ReopenWindow(st_, pre);
  return row;
}

// Applies the pending LTP and all window LTDs of every presynaptic neuron whose window (t_last,
// t_last + cut-off] ends before `tick` (see detail::CloseWindowsBefore).
void PfPcPlasticity::CloseWindowsBefore(int64_t tick) {
  detail::CloseWindowsBefore(st_, tables_.cutoff_ticks, tick, [this](int32_t pre, int64_t lo) {
    const size_t g = static_cast<size_t>(pre);
    if (st_.ltp_pending[g]) {
      AddClipped(topo_.row_begin[g + 1] - topo_.row_begin[g], p_.a_plus, p_.w_min_nS, p_.w_max_nS,
                 st_.w_nS.data() + topo_.row_begin[g]);
    }
    LtdOfWindow(pre, lo, lo + tables_.cutoff_ticks);
    st_.ltp_pending[g] = 0;
  });
}

// The LTD of the stamps in (lo, hi] on all synapses of `pre` (after their pending LTP).
void PfPcPlasticity::LtdOfWindow(int32_t pre, int64_t lo_tick, int64_t hi_tick) {
  const size_t g = static_cast<size_t>(pre);
  if (dense_) {
    ApplyLogLtd(pre, lo_tick, hi_tick);
    return;
  }
  const double* x = &st_.x[g * static_cast<size_t>(tables_.dim)];
  for (int32_t j = topo_.row_begin[g]; j < topo_.row_begin[g + 1]; ++j) {
    const int32_t post = topo_.post[static_cast<size_t>(j)];
    if (st_.newest_tick[static_cast<size_t>(post)] > lo_tick) {
      st_.w_nS[static_cast<size_t>(j)] =
          ApplyWindowLtd(post, lo_tick, hi_tick, x, st_.w_nS[static_cast<size_t>(j)]);
    }
  }
}

// Dense path: the LTD of all stamps in (lo, hi] for every synapse of `pre`, walking the stamp log
// once in chronological order (per synapse this is the literal order). a(τ) depends only on the
// presynaptic trace and τ, so it is computed once per distinct tick and shared by all PCs stamped
// at that tick.
void PfPcPlasticity::ApplyLogLtd(int32_t pre, int64_t lo_tick, int64_t hi_tick) {
  const size_t g = static_cast<size_t>(pre);
  const int dim = tables_.dim;
  const double* x = &st_.x[g * static_cast<size_t>(dim)];
  const int32_t* pair = &pair_syn_[g * static_cast<size_t>(n_post_)];
  int64_t i = st_.log.FirstAfter(lo_tick);
  if (i >= st_.log.written()) return;
  size_t slot = st_.log.Slot(i);
  const int64_t first_lag = st_.log.tick[slot] - lo_tick;
  const int64_t last_lag = std::min(hi_tick, st_.log.latest_tick()) - lo_tick;
  if (first_lag > last_lag) return;
  // The LTD quantum A_minus·a(lo + L) for every lag of the window at once, a = Σ_c x_c·T_c[L] over
  // contiguous lags (vectorises; the per-lag summation order is fixed, so the result does not
  // depend on the vector width; the product with A_minus is the walk's former multiply, now
  // vectorised, so the bits are the same).
  KernelActivities(x, first_lag, last_lag);
  // The walk reads the log through local pointers: the compiler cannot see that the weight stores
  // leave the vectors' members unchanged, and reloading them per entry doubled the walk's cost.
  const double* const d_ltd = ltd_quantum_.data();  // A_minus * a(tau), at tau - lo_tick
  const int64_t* const log_tick = st_.log.tick.data();
  const int32_t* const log_post = st_.log.post.data();
  const int32_t* const log_count = st_.log.count.data();
  double* const w_nS = st_.w_nS.data();
  const double w_min = p_.w_min_nS, w_max = p_.w_max_nS;
  const int64_t capacity = st_.log.capacity();
  // All-to-all rows (synapse of PC p = row start + p) skip the pair map: one dependent load less.
  const bool full_row = full_rows_;
  const int32_t row0 = topo_.row_begin[g];
  int64_t remaining = st_.log.written() - i;
  size_t s = slot;
  while (remaining > 0) {
    // Entries up to the end of the ring storage, then wrap.
    const int64_t run = std::min<int64_t>(remaining, capacity - static_cast<int64_t>(s));
    const size_t end = s + static_cast<size_t>(run);
    for (; s < end; ++s) {
      const int64_t tau = log_tick[s];
      if (tau > hi_tick) return;
      const int32_t j = full_row ? row0 + log_post[s] : pair[log_post[s]];
      if (j < 0) continue;
      const double d = d_ltd[tau - lo_tick];
      double w = Clip(w_nS[j] - d, w_min, w_max);
      for (int32_t c = 1, n = log_count[s]; c < n; ++c) w = Clip(w - d, w_min, w_max);
      w_nS[j] = w;
    }
    remaining -= run;
    s = 0;
  }
}

// Blocks of 16 lags are accumulated in registers over all coefficients (one pass over the output
// instead of dim); per lag the sum is still x_0 T_0 + x_1 T_1 + ... in this order, in fused
// multiply-adds written out (Fma, fast_exp.h: the same bits in every clone). The
// block is four GCC vectors of 4 doubles: one AVX2 register each. (Vectors of 8 doubles, wider
// than an AVX2 register, made g++ 12 move every broadcast and partial sum through the stack with
// failed store forwarding: 35 % of the whole run went into that loop, measured with perf.)
namespace {
typedef double V4 __attribute__((vector_size(32)));
}  // namespace

// clang refuses to make a member function multiversioned after its first use in this file (and
// has no optimize attribute; -ffp-contract=off of vorloop::build_flags applies anyway). clang
// builds only the fuzz targets, which need the brain library but not its speed: one version there.
#if defined(__clang__)
#define VL_PFPC_KERNEL_DISPATCH
#else
#define VL_PFPC_KERNEL_DISPATCH                                                \
  __attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default"), \
                 optimize("fp-contract=off")))
#endif
VL_PFPC_KERNEL_DISPATCH void PfPcPlasticity::KernelActivities(const double* x, int64_t first_lag,
                                                              int64_t last_lag) {
  const size_t rows = static_cast<size_t>(tables_.cutoff_ticks) + 1;
  double* out = ltd_quantum_.data();
  const double* col0 = readout_by_coeff_.data();
  const int dim = tables_.dim;
  const double a_minus = p_.a_minus;
  int64_t L = first_lag;
  // Each memcpy below is one unaligned 32-byte load or store into or from a register. (Copying
  // the block of four V4 through an array made g++ 12's x86-64-v4 clone move it with two 64-byte
  // stores to the stack and read it back in 32-byte halves, and the forwarding of those stores
  // failed (perf annotate on the AVX-512 machine of 25 Dec). Registers only: the 60 s drive
  // about 7 % faster, docs/brain.md.)
  for (; L + 16 <= last_lag + 1; L += 16) {
    V4 t0, t1, t2, t3;
    std::memcpy(&t0, col0 + L, sizeof t0);
    std::memcpy(&t1, col0 + L + 4, sizeof t1);
    std::memcpy(&t2, col0 + L + 8, sizeof t2);
    std::memcpy(&t3, col0 + L + 12, sizeof t3);
    const V4 x0 = {x[0], x[0], x[0], x[0]};
    V4 acc0 = x0 * t0, acc1 = x0 * t1, acc2 = x0 * t2, acc3 = x0 * t3;
    for (int c = 1; c < dim; ++c) {
      const double* t = col0 + static_cast<size_t>(c) * rows + L;
      std::memcpy(&t0, t, sizeof t0);
      std::memcpy(&t1, t + 4, sizeof t1);
      std::memcpy(&t2, t + 8, sizeof t2);
      std::memcpy(&t3, t + 12, sizeof t3);
      const V4 xc = {x[c], x[c], x[c], x[c]};
      acc0 = Fma(xc, t0, acc0);
      acc1 = Fma(xc, t1, acc1);
      acc2 = Fma(xc, t2, acc2);
      acc3 = Fma(xc, t3, acc3);
    }
    acc0 *= a_minus;
    acc1 *= a_minus;
    acc2 *= a_minus;
    acc3 *= a_minus;
    std::memcpy(out + L, &acc0, sizeof acc0);
    std::memcpy(out + L + 4, &acc1, sizeof acc1);
    std::memcpy(out + L + 8, &acc2, sizeof acc2);
    std::memcpy(out + L + 12, &acc3, sizeof acc3);
  }
  for (; L <= last_lag; ++L) {
    double acc = x[0] * col0[L];
    for (int c = 1; c < dim; ++c) acc = Fma(x[c], col0[static_cast<size_t>(c) * rows + L], acc);
    out[L] = a_minus * acc;
  }
}

// Applies, in chronological order, the LTD of every stamp τ of `post` with lo < τ ≤ hi (hi ≤ lo +
// cut-off):
//   w ← clip(w − A_minus·a(τ)),  a(τ) = readout(τ − lo) · x,  x = the presynaptic trace at lo.
double PfPcPlasticity::ApplyWindowLtd(int32_t post, int64_t lo_tick, int64_t hi_tick,
                                      const double* x, double w) const {
  const int64_t n = st_.n_written[static_cast<size_t>(post)];
  const size_t base = static_cast<size_t>(post) * static_cast<size_t>(ring_capacity_);
  const int64_t mask = ring_capacity_ - 1;
  const int dim = tables_.dim;
  for (int64_t i = RingFirstAfter(st_, ring_capacity_, post, lo_tick); i < n; ++i) {
    const size_t slot = base + static_cast<size_t>(i & mask);
    const int64_t tau = st_.ring_tick[slot];
    if (tau > hi_tick) break;
    const double a = Dot(
        &tables_.readout[static_cast<size_t>(tau - lo_tick) * static_cast<size_t>(dim)], x, dim);
    for (int32_t c = 0; c < st_.ring_count[slot]; ++c)
      w = Clip(w - p_.a_minus * a, p_.w_min_nS, p_.w_max_nS);
  }
  return w;
}

void PfPcPlasticity::SaveState(state::StateWriter& w, const std::string& prefix) const {
  SaveRuleState(w, prefix, st_);
  w.PutVec(prefix + ".x", st_.x);
  w.PutVec(prefix + ".ltp_pending", st_.ltp_pending);
}

PfPcPlasticity::State PfPcPlasticity::ReadState(state::StateReader& r,
                                                const std::string& prefix) const {
  State s;
  ReadRuleState(r, prefix, st_, RuleShape{n_pre_, tables_.cutoff_ticks, ring_capacity_}, &s);
  ReadSized(r, prefix + ".x", st_.x, &s.x);
  ReadSized(r, prefix + ".ltp_pending", st_.ltp_pending, &s.ltp_pending);
  for (size_t g = 0; g < s.ltp_pending.size(); ++g) {
    if (s.ltp_pending[g] > 1) {
      r.Fail(prefix + ".ltp_pending", "0 or 1",
             std::to_string(s.ltp_pending[g]) + " at neuron " + std::to_string(g));
    }
  }
  return s;
}

}  // namespace vorloop::brain
