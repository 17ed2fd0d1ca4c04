#include "brain_server/plasticity/plasticity.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <numbers>
#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>

namespace vorloop::brain {

void OpenWindowList::Unlink(int32_t pre) {
  const int32_t a = prev[static_cast<size_t>(pre)];
  const int32_t b = next[static_cast<size_t>(pre)];
  if (a >= 0)
    next[static_cast<size_t>(a)] = b;
  else
    head = b;
  if (b >= 0)
    prev[static_cast<size_t>(b)] = a;
  else
    tail = a;
  prev[static_cast<size_t>(pre)] = next[static_cast<size_t>(pre)] = -1;
}

void OpenWindowList::AppendToTail(int32_t pre) {
  prev[static_cast<size_t>(pre)] = tail;
  next[static_cast<size_t>(pre)] = -1;
  if (tail >= 0)
    next[static_cast<size_t>(tail)] = pre;
  else
    head = pre;
  tail = pre;
}
namespace {

// ---- parameter validation
// ------------------------------------------------------------------------

[[noreturn]] void Bad(const char* type, const char* field, double value,
                      const std::string& expected) {
  std::ostringstream os;
  os.precision(17);
  os << type << "." << field << ": value " << value << " is invalid; expected " << expected;
  throw std::invalid_argument(os.str());
}

void CheckRange(const char* type, const char* field, double value, double lo, double hi) {
  if (!std::isfinite(value) || value < lo || value > hi) {
    std::ostringstream range;
    range.precision(17);
    range << "a finite number in [" << lo << ", " << hi << "]";
    Bad(type, field, value, range.str());
  }
}

void CheckPositive(const char* type, const char* field, double value, double hi) {
  if (!std::isfinite(value) || value <= 0.0 || value > hi) {
    std::ostringstream range;
    range.precision(17);
    range << "a finite number in (0, " << hi << "]";
    Bad(type, field, value, range.str());
  }
}

void CheckWeightBounds(const char* type, double w_min_nS, double w_max_nS) {
  CheckRange(type, "w_min_nS", w_min_nS, 0.0, 1e6);
  CheckRange(type, "w_max_nS", w_max_nS, 0.0, 1e6);
  if (!(w_max_nS > w_min_nS)) {
    std::ostringstream expected;
    expected.precision(17);
    expected << "a value > w_min_nS (" << w_min_nS << ")";
    Bad(type, "w_max_nS", w_max_nS, expected.str());
  }
}

// ---- exp / sin / cos, exact or as the module's look-up tables (spec 5.4)
// -------------------------

// The module's exponential table: 16384 floats exp(x_i), x_i = −20 + 40·i/16383, on [−20, 20]; the
// index is the truncated position, so exp is under-estimated by up to 0.24 % (exp(0) → 0.99878).
// Below −20: 0.
double LutExp(float x) {
  constexpr float kMin = -20.0f;
  constexpr float kMax = 20.0f;
  constexpr int kSize = 16384;
  if (x < kMin) return 0.0;
  if (x > kMax) return static_cast<double>(std::exp(x));
  const int i =
      static_cast<int>(((x - kMin) * (1.0f / (kMax - kMin))) * static_cast<float>(kSize - 1));
  const float x_i = kMin + ((kMax - kMin) * static_cast<float>(i)) / static_cast<float>(kSize - 1);
  return static_cast<double>(std::exp(x_i));
}

// The module's trigonometric table: 2^20 float samples over [0, 2π), index rounded to nearest,
// wrapped.
std::pair<float, float> LutSinCos(double angle_rad) {
  constexpr int64_t kSize = int64_t{1} << 20;
  const double step = 2.0 * std::numbers::pi / static_cast<double>(kSize);
  const int64_t i = static_cast<int64_t>(std::llround(angle_rad / step)) & (kSize - 1);
  const double a = static_cast<double>(i) * step;
  return {static_cast<float>(std::sin(a)), static_cast<float>(std::cos(a))};
}

// Largest lag (ticks) whose decay exponent rate·lag·h is ≤ 20; from lag+1 on a trace is exactly 0
// (spec 5.4: the exp table returns 0 for arguments below −20). The exponent is evaluated exactly as
// the table builders below evaluate it, so the cut-off and the tables agree.
int64_t CutoffTicks(double rate_per_ms, double h_ms, bool emulate) {
  auto exponent = [&](int64_t lag) {
    const double x = rate_per_ms * (static_cast<double>(lag) * h_ms);
    return emulate ? static_cast<double>(static_cast<float>(x)) : x;
  };
  int64_t lag = static_cast<int64_t>(std::floor(20.0 / (rate_per_ms * h_ms)));
  while (lag > 0 && exponent(lag) > 20.0) --lag;
  while (exponent(lag + 1) <= 20.0) ++lag;
  return lag;
}

double Clip(double w, double lo, double hi) { return std::min(std::max(w, lo), hi); }

// w[j] = Clip(w[j] + a) for a row of weights: an LTP quantum. Add, max and min only (no FMA), so
// every clone gives the same bits.
__attribute__((target_clones("arch=x86-64-v4", "avx2", "default"))) void AddClipped(
    int n, double a, double lo, double hi, double* __restrict w) {
  for (int j = 0; j < n; ++j) w[j] = std::min(std::max(w[j] + a, lo), hi);
}

// Binomial coefficient C(n, k) for n ≤ 20 (exact in double).
double Binomial(int n, int k) {
  double c = 1.0;
  for (int i = 1; i <= k; ++i) c = c * static_cast<double>(n - k + i) / static_cast<double>(i);
  return c;
}

// PF–PC tables. State x = (E, C_1..C_m, S_1..S_m). For a lag L (Δ = L·h), ρ = e^{−βΔ}, φ_k = 2kβΔ:
//   advance row = (ρ, ρcos φ_1..ρcos φ_m, ρsin φ_1..ρsin φ_m):
//       E ← ρE,  C_k ← ρ(C_k cos φ_k − S_k sin φ_k),  S_k ← ρ(S_k cos φ_k + C_k sin φ_k);
//   readout row = F·(c_0ρ, c_kρcos φ_k, −c_kρ sin φ_k) so that a(t_last + Δ) = readout · x is the
//   LTD activity
//       F[c_0 E + Σ c_k C_k] of the state advanced by Δ (spec 5.1), folded into one 11-term dot
//       product.
LagTables BuildPfPcTables(const PfPcParams& p) {
  const int m = p.exponent / 2;
  const int dim = 1 + 2 * m;
  std::vector<double> c(static_cast<size_t>(m) + 1);
  const double scale = std::ldexp(1.0, -p.exponent);  // 2^{−2m}
  c[0] = Binomial(p.exponent, m) * scale;
  for (int k = 1; k <= m; ++k) {
    c[static_cast<size_t>(k)] = ((k % 2 == 0) ? 2.0 : -2.0) * Binomial(p.exponent, m - k) * scale;
  }
  const double n = static_cast<double>(p.exponent);
  double beta_per_ms = std::atan(n) / p.peak_ms;
  double f_norm = 1.0 / (std::exp(-std::atan(n)) * std::pow(std::sin(std::atan(n)), n));
  if (p.emulate_luts) {  // the module computes β and F in single precision
    const float atan_n = std::atan(static_cast<float>(n));
    beta_per_ms = static_cast<double>(atan_n / static_cast<float>(p.peak_ms));
    f_norm = static_cast<double>(
        1.0f / (std::exp(-atan_n) * std::pow(std::sin(atan_n), static_cast<float>(n))));
  }
  LagTables t;
  t.dim = dim;
  t.cutoff_ticks = CutoffTicks(beta_per_ms, p.h_ms, p.emulate_luts);
  const size_t rows = static_cast<size_t>(t.cutoff_ticks) + 1;
  t.advance.assign(rows * static_cast<size_t>(dim), 0.0);
  t.readout.assign(rows * static_cast<size_t>(dim), 0.0);
  for (size_t lag = 0; lag < rows; ++lag) {
    const double delta_ms = static_cast<double>(lag) * p.h_ms;
    const double x = beta_per_ms * delta_ms;
    double* adv = &t.advance[lag * static_cast<size_t>(dim)];
    double* out = &t.readout[lag * static_cast<size_t>(dim)];
    if (p.emulate_luts) {
      const float rho = static_cast<float>(LutExp(-static_cast<float>(x)));
      const float f = static_cast<float>(f_norm);
      adv[0] = rho;
      out[0] = static_cast<double>(f * static_cast<float>(c[0]) * rho);
      for (int k = 1; k <= m; ++k) {
        const auto [s, co] = LutSinCos(static_cast<double>(static_cast<float>(2.0 * k * x)));
        const float ck = static_cast<float>(c[static_cast<size_t>(k)]);
        adv[k] = static_cast<double>(rho * co);
        adv[m + k] = static_cast<double>(rho * s);
        out[k] = static_cast<double>(f * ck * rho * co);
        out[m + k] = static_cast<double>(-(f * ck * rho * s));
      }
    } else {
      const double rho = std::exp(-x);
      adv[0] = rho;
      out[0] = f_norm * c[0] * rho;
      for (int k = 1; k <= m; ++k) {
        const double phi = 2.0 * k * x;
        const double ck = c[static_cast<size_t>(k)];
        adv[k] = rho * std::cos(phi);
        adv[m + k] = rho * std::sin(phi);
        out[k] = f_norm * ck * adv[k];
        out[m + k] = -f_norm * ck * adv[m + k];
      }
    }
  }
  return t;
}

// MF–VN tables. State (P, Q, R) of one cos² trace family with decay n/τ and ω = 1.5708/τ (truncated
// π/2, spec 5.2). For a lag L: ε = e^{−nΔ/τ}, c = cos ωΔ, s = sin ωΔ;
//   advance row = (εc², εs², 2εcs, ε(c² − s²), εcs):
//       P ← εc²P + εs²Q − 2εcs R,  Q ← εc²Q + εs²P + 2εcs R,  R ← ε(c² − s²)R + εcs(P − Q);
//   readout row = (εc², εs², −2εcs): the advanced P, i.e. the kernel sum Σ_j K(t − t_j).
constexpr int kCosAdvanceWidth = 5;
LagTables BuildCosTables(double n, double tau_ms, double h_ms, bool emulate) {
  LagTables t;
  t.dim = 3;
  t.cutoff_ticks = CutoffTicks(n / tau_ms, h_ms, emulate);
  const size_t rows = static_cast<size_t>(t.cutoff_ticks) + 1;
  t.advance.assign(rows * kCosAdvanceWidth, 0.0);
  t.readout.assign(rows * 3, 0.0);
  for (size_t lag = 0; lag < rows; ++lag) {
    const double delta_ms = static_cast<double>(lag) * h_ms;
    const double x = (n / tau_ms) * delta_ms;
    double eps, c2, s2, cs;
    if (emulate) {
      const float e = static_cast<float>(LutExp(-static_cast<float>(x)));
      const float angle = static_cast<float>(delta_ms / tau_ms) * 1.5708f;
      const auto [s, c] = LutSinCos(static_cast<double>(angle));
      eps = e;
      c2 = static_cast<double>(c * c);
      s2 = static_cast<double>(s * s);
      cs = static_cast<double>(c * s);
    } else {
      eps = std::exp(-x);
      const double angle = 1.5708 * delta_ms / tau_ms;
      const double c = std::cos(angle);
      const double s = std::sin(angle);
      c2 = c * c;
      s2 = s * s;
      cs = c * s;
    }
    double* adv = &t.advance[lag * kCosAdvanceWidth];
    adv[0] = eps * c2;
    adv[1] = eps * s2;
    adv[2] = 2.0 * eps * cs;
    adv[3] = eps * (c2 - s2);
    adv[4] = eps * cs;
    double* out = &t.readout[lag * 3];
    out[0] = adv[0];
    out[1] = adv[1];
    out[2] = -adv[2];
  }
  return t;
}

// Advances a cos² state (P, Q, R) in place by `lag` ticks; beyond the cut-off the state becomes 0.
void AdvanceCos(const LagTables& t, int64_t lag, double* pqr) {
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

// Dot product with four independent partial sums: the kernel read-out is on the critical path of
// every LTD event, and a single accumulator would chain all 11 additions.
double Dot(const double* a, const double* b, int n) {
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

void ValidateTopology(const char* type, const CsrTopology& topo, int n_post) {
  if (n_post < 1) Bad(type, "n_post", n_post, "an integer >= 1");
  if (topo.row_begin.empty()) Bad(type, "topology.row_begin.size", 0, "n_pre + 1 >= 2 entries");
  if (topo.row_begin.front() != 0) Bad(type, "topology.row_begin[0]", topo.row_begin.front(), "0");
  for (size_t i = 1; i < topo.row_begin.size(); ++i) {
    if (topo.row_begin[i] < topo.row_begin[i - 1]) {
      Bad(type, ("topology.row_begin[" + std::to_string(i) + "]").c_str(), topo.row_begin[i],
          "a value >= row_begin[i-1] (" + std::to_string(topo.row_begin[i - 1]) + ")");
    }
  }
  if (static_cast<size_t>(topo.row_begin.back()) != topo.post.size()) {
    Bad(type, "topology.row_begin.back", topo.row_begin.back(),
        "post.size() (" + std::to_string(topo.post.size()) + ")");
  }
  for (size_t j = 0; j < topo.post.size(); ++j) {
    if (topo.post[j] < 0 || topo.post[j] >= n_post) {
      Bad(type, ("topology.post[" + std::to_string(j) + "]").c_str(), topo.post[j],
          "a postsynaptic index in [0, " + std::to_string(n_post - 1) + "]");
    }
  }
}

void ValidateInitialWeight(const char* type, double w_init_nS, double w_min_nS, double w_max_nS) {
  if (!std::isfinite(w_init_nS) || w_init_nS < w_min_nS || w_init_nS > w_max_nS) {
    std::ostringstream expected;
    expected.precision(17);
    expected << "a weight in [w_min_nS, w_max_nS] = [" << w_min_nS << ", " << w_max_nS << "]";
    Bad(type, "w_init_nS", w_init_nS, expected.str());
  }
}

// Ring capacity for one postsynaptic cell: every stamp that an open window can still need lies in
// the last cutoff+1 ticks (see README "stamp rings"), and a ring entry holds one distinct tick.
int RingCapacity(int64_t cutoff_ticks) {
  return static_cast<int>(std::bit_ceil(static_cast<uint64_t>(cutoff_ticks) + 2));
}

constexpr int64_t kNoStamp = INT64_MIN / 4;

// Index of tick `t` in a ring of `w` ticks; ticks may be ≤ 0 (stamps and the fill-in loop start
// anywhere).
size_t TickSlot(int64_t t, int64_t w) { return static_cast<size_t>(((t % w) + w) % w); }

}  // namespace

// ---- stamp log: see plasticity.h
// ------------------------------------------------------------------

void StampLog::Init(int64_t cutoff_ticks, int n_post) {
  capacity_ = (cutoff_ticks + 2) * static_cast<int64_t>(n_post);
  tick.assign(static_cast<size_t>(capacity_), kNoStamp);
  post.assign(static_cast<size_t>(capacity_), 0);
  count.assign(static_cast<size_t>(capacity_), 0);
  count_upto_.assign(static_cast<size_t>(cutoff_ticks) + 2, 0);
  last_entry_.assign(static_cast<size_t>(n_post), -1);
  last_tick_.assign(static_cast<size_t>(n_post), kNoStamp);
  written_ = 0;
  latest_tick_ = kNoStamp;
}

void StampLog::Append(int32_t cell, int64_t stamp_tick) {
  const size_t c = static_cast<size_t>(cell);
  if (last_tick_[c] == stamp_tick) {  // a repeated stamp of this cell at this tick
    ++count[Slot(last_entry_[c])];
    return;
  }
  // Entries-up-to-tick for the ticks since the previous stamp (none of them has entries).
  const int64_t w = static_cast<int64_t>(count_upto_.size());
  for (int64_t tk = std::max(latest_tick_ + 1, stamp_tick - w + 1); tk < stamp_tick; ++tk) {
    count_upto_[TickSlot(tk, w)] = written_;
  }
  const size_t slot = Slot(written_);
  tick[slot] = stamp_tick;
  post[slot] = cell;
  count[slot] = 1;
  last_entry_[c] = written_;
  last_tick_[c] = stamp_tick;
  ++written_;
  count_upto_[TickSlot(stamp_tick, w)] = written_;
  latest_tick_ = stamp_tick;
}

int64_t StampLog::FirstAfter(int64_t t) const {
  if (t >= latest_tick_) return written_;
  const int64_t w = static_cast<int64_t>(count_upto_.size());
  if (t <= latest_tick_ - w) return std::max<int64_t>(0, written_ - capacity_);
  return count_upto_[TickSlot(t, w)];
}

namespace {
// Dense map (pre, post) → synapse index; false if the projection has multapses or too many pairs.
bool BuildPairMap(const CsrTopology& topo, int n_pre, int n_post, std::vector<int32_t>* pair) {
  const int64_t pairs = static_cast<int64_t>(n_pre) * n_post;
  if (pairs > (int64_t{1} << 26)) return false;
  pair->assign(static_cast<size_t>(pairs), -1);
  for (int32_t i = 0; i < n_pre; ++i) {
    const size_t row = static_cast<size_t>(i) * static_cast<size_t>(n_post);
    for (int32_t j = topo.row_begin[static_cast<size_t>(i)];
         j < topo.row_begin[static_cast<size_t>(i) + 1]; ++j) {
      int32_t& slot = (*pair)[row + static_cast<size_t>(topo.post[static_cast<size_t>(j)])];
      if (slot >= 0) {  // a multapse: the pair map cannot hold it
        pair->clear();
        pair->shrink_to_fit();
        return false;
      }
      slot = j;
    }
  }
  return true;
}
}  // namespace

// ---- parameters
// -----------------------------------------------------------------------------------

void PfPcParams::Validate() const {
  constexpr const char* kType = "PfPcParams";
  if (exponent < 2 || exponent > 20 || exponent % 2 != 0) {
    Bad(kType, "exponent", exponent, "an even integer in [2, 20]");
  }
  CheckPositive(kType, "peak_ms", peak_ms, 1e5);
  CheckRange(kType, "a_plus", a_plus, 0.0, 1e3);
  CheckRange(kType, "a_minus", a_minus, 0.0, 1e3);
  CheckWeightBounds(kType, w_min_nS, w_max_nS);
  CheckPositive(kType, "h_ms", h_ms, 10.0);
  // The tabulated history must stay small: 20/β in ticks.
  const double cutoff_ticks = 20.0 * peak_ms / (std::atan(static_cast<double>(exponent)) * h_ms);
  if (cutoff_ticks > 1e6) {
    Bad(kType, "peak_ms", peak_ms,
        "a peak whose history cut-off 20/beta spans <= 1e6 ticks of h_ms");
  }
}

void MfVnParams::Validate() const {
  constexpr const char* kType = "MfVnParams";
  CheckPositive(kType, "n_s", n_s, 1e3);
  CheckPositive(kType, "tau_s_ms", tau_s_ms, 1e5);
  CheckPositive(kType, "n_v", n_v, 1e3);
  CheckPositive(kType, "tau_v_ms", tau_v_ms, 1e5);
  CheckRange(kType, "a_plus", a_plus, 0.0, 1e3);
  CheckRange(kType, "a_minus", a_minus, 0.0, 1e3);
  CheckWeightBounds(kType, w_min_nS, w_max_nS);
  CheckPositive(kType, "h_ms", h_ms, 10.0);
  if (20.0 * tau_s_ms / (n_s * h_ms) > 1e6) {
    Bad(kType, "tau_s_ms", tau_s_ms,
        "a width whose cut-off 20*tau_s/n_s spans <= 1e6 ticks of h_ms");
  }
  if (20.0 * tau_v_ms / (n_v * h_ms) > 1e6) {
    Bad(kType, "tau_v_ms", tau_v_ms,
        "a width whose cut-off 20*tau_v/n_v spans <= 1e6 ticks of h_ms");
  }
}

// ---- PF→PC
// ------------------------------------------------------------------------------------------

PfPcPlasticity::PfPcPlasticity(const PfPcParams& p, CsrTopology topo, int n_post, double w_init_nS)
    : p_(p),
      topo_(std::move(topo)),
      n_pre_(0),
      n_post_(n_post),
      ring_capacity_(0),
      latest_stamp_(kNoStamp) {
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
    activity_.assign(rows, 0.0);
  }
  const size_t n_pre = static_cast<size_t>(n_pre_);
  x_.assign(n_pre * static_cast<size_t>(tables_.dim), 0.0);
  t_last_.assign(n_pre, 0);
  ltp_pending_.assign(n_pre, 0);
  window_open_.assign(n_pre, 0);
  open_.Reset(n_pre);
  w_nS_.assign(topo_.post.size(), w_init_nS);
  newest_tick_.assign(static_cast<size_t>(n_post), kNoStamp);
  dense_ = BuildPairMap(topo_, n_pre_, n_post, &pair_syn_);
  full_rows_ = true;
  for (int32_t i = 0; i < n_pre_ && full_rows_; ++i) {
    const int32_t b = topo_.row_begin[static_cast<size_t>(i)];
    full_rows_ = topo_.row_begin[static_cast<size_t>(i) + 1] - b == n_post;
    for (int32_t p = 0; p < n_post && full_rows_; ++p)
      full_rows_ = topo_.post[static_cast<size_t>(b + p)] == p;
  }
  ring_capacity_ = RingCapacity(tables_.cutoff_ticks);
  if (dense_) {
    // Every stamp an open window can need lies in the last cut-off+1 ticks (see README).
    log_.Init(tables_.cutoff_ticks, n_post);
  } else {
    const size_t ring = static_cast<size_t>(n_post) * static_cast<size_t>(ring_capacity_);
    ring_tick_.assign(ring, kNoStamp);
    ring_count_.assign(ring, 0);
    n_written_.assign(static_cast<size_t>(n_post), 0);
  }
}

// Dense path: the LTD of all stamps in (lo, hi] for every synapse of `pre`, walking the stamp log
// once in chronological order (per synapse this is the literal order). a(τ) depends only on the
// presynaptic trace and τ, so it is computed once per distinct tick and shared by all PCs stamped
// at that tick.
void PfPcPlasticity::ApplyLogLtd(int32_t pre, int64_t lo_tick, int64_t hi_tick) {
  const size_t g = static_cast<size_t>(pre);
  const int dim = tables_.dim;
  const double* x = &x_[g * static_cast<size_t>(dim)];
  const int32_t* pair = &pair_syn_[g * static_cast<size_t>(n_post_)];
  int64_t i = log_.FirstAfter(lo_tick);
  if (i >= log_.written()) return;
  size_t slot = log_.Slot(i);
  const int64_t first_lag = log_.tick[slot] - lo_tick;
  const int64_t last_lag = std::min(hi_tick, log_.latest_tick()) - lo_tick;
  if (first_lag > last_lag) return;
  // a(lo + L) for every lag of the window at once: Σ_c x_c·T_c[L] over contiguous lags (vectorises;
  // the per-lag summation order is fixed, so the result does not depend on the vector width).
  KernelActivities(x, first_lag, last_lag);
  // The walk reads the log through local pointers: the compiler cannot see that the weight stores
  // leave the vectors' members unchanged, and reloading them per entry doubled the walk's cost.
  const double* const a = activity_.data();  // a[tau - lo_tick]
  const int64_t* const log_tick = log_.tick.data();
  const int32_t* const log_post = log_.post.data();
  const int32_t* const log_count = log_.count.data();
  double* const w_nS = w_nS_.data();
  const double a_minus = p_.a_minus, w_min = p_.w_min_nS, w_max = p_.w_max_nS;
  const int64_t capacity = log_.capacity();
  // All-to-all rows (synapse of PC p = row start + p) skip the pair map: one dependent load less.
  const bool full_row = full_rows_;
  const int32_t row0 = topo_.row_begin[g];
  int64_t remaining = log_.written() - i;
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
      const double d = a_minus * a[tau - lo_tick];
      double w = Clip(w_nS[j] - d, w_min, w_max);
      for (int32_t c = 1, n = log_count[s]; c < n; ++c) w = Clip(w - d, w_min, w_max);
      w_nS[j] = w;
    }
    remaining -= run;
    s = 0;
  }
}

// Blocks of 16 lags are accumulated in registers over all coefficients (one pass over the output
// instead of dim); per lag the sum is still x_0 T_0 + x_1 T_1 + ... in this order, with separate
// multiply and add (fp-contract=off: no FMA in any clone, so every clone gives the same bits). The
// block is a pair of GCC vectors of 8 doubles.
namespace {
typedef double V8 __attribute__((vector_size(64)));
}  // namespace

__attribute__((target_clones("arch=x86-64-v4", "avx2", "default"),
               optimize("fp-contract=off"))) void
PfPcPlasticity::KernelActivities(const double* x, int64_t first_lag, int64_t last_lag) {
  const size_t rows = static_cast<size_t>(tables_.cutoff_ticks) + 1;
  double* out = activity_.data();
  const double* col0 = readout_by_coeff_.data();
  const int dim = tables_.dim;
  int64_t L = first_lag;
  for (; L + 16 <= last_lag + 1; L += 16) {
    V8 a0, a1, t0, t1;
    std::memcpy(&t0, col0 + L, sizeof(t0));
    std::memcpy(&t1, col0 + L + 8, sizeof(t1));
    a0 = x[0] * t0;
    a1 = x[0] * t1;
    for (int c = 1; c < dim; ++c) {
      const double* col = col0 + static_cast<size_t>(c) * rows + L;
      const double xc = x[c];
      std::memcpy(&t0, col, sizeof(t0));
      std::memcpy(&t1, col + 8, sizeof(t1));
      a0 += xc * t0;
      a1 += xc * t1;
    }
    std::memcpy(out + L, &a0, sizeof(a0));
    std::memcpy(out + L + 8, &a1, sizeof(a1));
  }
  for (; L <= last_lag; ++L) {
    double acc = x[0] * col0[L];
    for (int c = 1; c < dim; ++c) acc += x[c] * col0[static_cast<size_t>(c) * rows + L];
    out[L] = acc;
  }
}

// The LTD of the stamps in (lo, hi] on all synapses of `pre` (after their pending LTP).
void PfPcPlasticity::LtdOfWindow(int32_t pre, int64_t lo_tick, int64_t hi_tick) {
  const size_t g = static_cast<size_t>(pre);
  if (dense_) {
    ApplyLogLtd(pre, lo_tick, hi_tick);
    return;
  }
  const double* x = &x_[g * static_cast<size_t>(tables_.dim)];
  for (int32_t j = topo_.row_begin[g]; j < topo_.row_begin[g + 1]; ++j) {
    const int32_t post = topo_.post[static_cast<size_t>(j)];
    if (newest_tick_[static_cast<size_t>(post)] > lo_tick) {
      w_nS_[static_cast<size_t>(j)] =
          ApplyWindowLtd(post, lo_tick, hi_tick, x, w_nS_[static_cast<size_t>(j)]);
    }
  }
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

// Applies, in chronological order, the LTD of every stamp τ of `post` with lo < τ ≤ hi (hi ≤ lo +
// cut-off):
//   w ← clip(w − A_minus·a(τ)),  a(τ) = readout(τ − lo) · x,  x = the presynaptic trace at lo.
double PfPcPlasticity::ApplyWindowLtd(int32_t post, int64_t lo_tick, int64_t hi_tick,
                                      const double* x, double w) const {
  const int64_t n = n_written_[static_cast<size_t>(post)];
  const int64_t oldest = std::max<int64_t>(0, n - ring_capacity_);
  const size_t base = static_cast<size_t>(post) * static_cast<size_t>(ring_capacity_);
  const int64_t mask = ring_capacity_ - 1;
  int64_t i = n - 1;
  while (i >= oldest && ring_tick_[base + static_cast<size_t>(i & mask)] > lo_tick) --i;
  const int dim = tables_.dim;
  for (++i; i < n; ++i) {
    const size_t slot = base + static_cast<size_t>(i & mask);
    const int64_t tau = ring_tick_[slot];
    if (tau > hi_tick) break;
    const double a = Dot(
        &tables_.readout[static_cast<size_t>(tau - lo_tick) * static_cast<size_t>(dim)], x, dim);
    for (int32_t c = 0; c < ring_count_[slot]; ++c)
      w = Clip(w - p_.a_minus * a, p_.w_min_nS, p_.w_max_nS);
  }
  return w;
}

// Applies the pending LTP and all window LTDs of every presynaptic neuron whose window (t_last,
// t_last + cut-off] ends before `tick`. Exact: the literal rule applies exactly these changes, in
// this order, at that neuron's next spike, and later stamps fall beyond the cut-off (their trace is
// 0); the weight is not read in between.
void PfPcPlasticity::CloseWindowsBefore(int64_t tick) {
  while (open_.head >= 0 &&
         t_last_[static_cast<size_t>(open_.head)] + tables_.cutoff_ticks < tick) {
    const int32_t pre = open_.head;
    const size_t g = static_cast<size_t>(pre);
    const int64_t lo = t_last_[g];
    if (ltp_pending_[g]) {
      AddClipped(topo_.row_begin[g + 1] - topo_.row_begin[g], p_.a_plus, p_.w_min_nS, p_.w_max_nS,
                 w_nS_.data() + topo_.row_begin[g]);
    }
    LtdOfWindow(pre, lo, lo + tables_.cutoff_ticks);
    ltp_pending_[g] = 0;
    window_open_[g] = 0;
    open_.Unlink(pre);
  }
}

void PfPcPlasticity::RecordComplexSpike(int32_t post, int64_t stamp_tick) {
  if (post < 0 || post >= n_post_ || stamp_tick < latest_stamp_) {
    ++rejected_calls_;
    return;
  }
  latest_stamp_ = stamp_tick;
  // Spikes still to come have ticks ≥ stamp − 1, so windows ending before that can be closed now.
  // This keeps every stamp an open window needs within the last cutoff+1 ticks, i.e. inside the
  // ring.
  CloseWindowsBefore(stamp_tick - 1);
  const size_t p = static_cast<size_t>(post);
  if (dense_) {
    log_.Append(post, stamp_tick);
    newest_tick_[p] = stamp_tick;
    return;
  }
  const size_t base = p * static_cast<size_t>(ring_capacity_);
  const int64_t mask = ring_capacity_ - 1;
  if (newest_tick_[p] == stamp_tick) {
    ++ring_count_[base + static_cast<size_t>((n_written_[p] - 1) & mask)];
    return;
  }
  const size_t slot = base + static_cast<size_t>(n_written_[p] & mask);
  ring_tick_[slot] = stamp_tick;
  ring_count_[slot] = 1;
  ++n_written_[p];
  newest_tick_[p] = stamp_tick;
}

std::span<const double> PfPcPlasticity::OnPreSpike(int32_t pre, int64_t t_tick, int multiplicity) {
  if (pre < 0 || pre >= n_pre_) {
    ++rejected_calls_;
    return {};
  }
  const size_t g = static_cast<size_t>(pre);
  const int32_t b = topo_.row_begin[g];
  const int32_t e = topo_.row_begin[g + 1];
  const std::span<const double> row(w_nS_.data() + b, static_cast<size_t>(e - b));
  const int spikes = p_.counts_multiplicity ? multiplicity : 1;
  if (t_tick < 1 || t_tick < t_last_[g] || t_tick < latest_stamp_ - 1 || spikes < 1 ||
      t_tick < latest_spike_) {
    ++rejected_calls_;
    return row;
  }
  latest_spike_ = t_tick;
  const int64_t lo = t_last_[g];
  const int64_t hi = std::min(t_tick, lo + tables_.cutoff_ticks);
  const int dim = tables_.dim;
  double* x = &x_[g * static_cast<size_t>(dim)];
  const double a_plus = ltp_pending_[g] ? p_.a_plus : 0.0;
  const double lo_w = p_.w_min_nS, hi_w = p_.w_max_nS;
  // 1. pending LTP of the previous spike (one vectorisable pass), 2. the LTD of the new complex
  // spikes of the target PCs in chronological order. Per synapse this is the literal order LTP,
  // LTD, LTD, …
  if (a_plus != 0.0) AddClipped(e - b, a_plus, lo_w, hi_w, w_nS_.data() + b);
  if (window_open_[g]) LtdOfWindow(pre, lo, hi);
  // Extra spikes of a multiplicity event: each is a spike at the same tick, i.e. one more LTP
  // quantum.
  for (int r = 1; r < spikes; ++r) AddClipped(e - b, p_.a_plus, lo_w, hi_w, w_nS_.data() + b);
  // 3. advance the trace to t and add the spike(s).
  const int64_t lag = t_tick - lo;
  const int m = p_.exponent / 2;
  if (lo == 0 || lag > tables_.cutoff_ticks) {
    std::fill(x, x + dim, 0.0);
  } else {
    const double* a = &tables_.advance[static_cast<size_t>(lag) * static_cast<size_t>(dim)];
    x[0] *= a[0];
    for (int k = 1; k <= m; ++k) {
      const double c = x[k], s = x[m + k];
      x[k] = a[k] * c - a[m + k] * s;
      x[m + k] = a[k] * s + a[m + k] * c;
    }
  }
  for (int k = 0; k <= m; ++k) x[k] += static_cast<double>(spikes);
  t_last_[g] = t_tick;
  ltp_pending_[g] = 1;
  if (window_open_[g]) open_.Unlink(pre);
  window_open_[g] = 1;
  open_.AppendToTail(pre);
  return row;
}

// ---- MF→VN
// ------------------------------------------------------------------------------------------

MfVnPlasticity::MfVnPlasticity(const MfVnParams& p, CsrTopology topo, int n_post, double w_init_nS)
    : p_(p),
      topo_(std::move(topo)),
      n_pre_(0),
      n_post_(n_post),
      ring_capacity_(0),
      latest_stamp_(kNoStamp) {
  p_.Validate();
  ValidateTopology("MfVnPlasticity", topo_, n_post);
  ValidateInitialWeight("MfVnPlasticity", w_init_nS, p_.w_min_nS, p_.w_max_nS);
  n_pre_ = static_cast<int>(topo_.row_begin.size()) - 1;
  pre_ = BuildCosTables(p_.n_s, p_.tau_s_ms, p_.h_ms, p_.emulate_luts);
  post_ = BuildCosTables(p_.n_v, p_.tau_v_ms, p_.h_ms, p_.emulate_luts);
  const size_t n_pre = static_cast<size_t>(n_pre_);
  x_.assign(n_pre * 3, 0.0);
  t_last_.assign(n_pre, 0);
  window_open_.assign(n_pre, 0);
  open_.Reset(n_pre);
  w_nS_.assign(topo_.post.size(), w_init_nS);
  dw_pending_nS_.assign(topo_.post.size(), 0.0);
  k_post_tick_.assign(static_cast<size_t>(n_post), -1);
  k_post_.assign(static_cast<size_t>(n_post), 0.0);
  dense_ = p_.mfvn_pre_side_ltd && BuildPairMap(topo_, n_pre_, n_post, &pair_syn_);
  if (dense_) log_.Init(pre_.cutoff_ticks, n_post);
  ltd_by_lag_.assign(static_cast<size_t>(pre_.cutoff_ticks) + 1, 0.0);
  ring_capacity_ = RingCapacity(pre_.cutoff_ticks);
  const size_t ring = static_cast<size_t>(n_post) * static_cast<size_t>(ring_capacity_);
  ring_tick_.assign(ring, kNoStamp);
  ring_count_.assign(ring, 0);
  ring_pqr_.assign(ring * 3, 0.0);
  n_written_.assign(static_cast<size_t>(n_post), 0);
  newest_tick_.assign(static_cast<size_t>(n_post), kNoStamp);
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
  const int64_t n = n_written_[p];
  const int64_t oldest = std::max<int64_t>(0, n - ring_capacity_);
  const size_t base = p * static_cast<size_t>(ring_capacity_);
  const int64_t mask = ring_capacity_ - 1;
  // The latest snapshot strictly earlier than t (spec 5.2: K_post excludes zero-lag pairs).
  for (int64_t i = n - 1; i >= oldest; --i) {
    const size_t slot = base + static_cast<size_t>(i & mask);
    const int64_t tau = ring_tick_[slot];
    if (tau >= t_tick) continue;
    const int64_t lag = t_tick - tau;
    if (lag > post_.cutoff_ticks) return 0.0;
    return Dot3(&post_.readout[static_cast<size_t>(lag) * 3], &ring_pqr_[slot * 3]);
  }
  return 0.0;
}

// LTD of every teaching stamp τ of `post` with lo < τ ≤ hi: w ← clip(w − A_minus·P_s(τ)), P_s(τ) =
// the MF trace at lo advanced to τ. A stamp at τ = t_s is a zero-lag pair: the new spike is not yet
// in x, as in the module.
inline double MfVnPlasticity::ApplyWindowLtd(int32_t post, int64_t lo_tick, int64_t hi_tick,
                                             const double* x, double w) const {
  const int64_t n = n_written_[static_cast<size_t>(post)];
  const int64_t oldest = std::max<int64_t>(0, n - ring_capacity_);
  const size_t base = static_cast<size_t>(post) * static_cast<size_t>(ring_capacity_);
  const int64_t mask = ring_capacity_ - 1;
  int64_t i = n - 1;
  while (i >= oldest && ring_tick_[base + static_cast<size_t>(i & mask)] > lo_tick) --i;
  for (++i; i < n; ++i) {
    const size_t slot = base + static_cast<size_t>(i & mask);
    const int64_t tau = ring_tick_[slot];
    if (tau > hi_tick) break;
    const double p_s = Dot3(&pre_.readout[static_cast<size_t>(tau - lo_tick) * 3], x);
    for (int32_t c = 0; c < ring_count_[slot]; ++c)
      w = Clip(w - p_.a_minus * p_s, p_.w_min_nS, p_.w_max_nS);
  }
  return w;
}

// The pre-side LTD of the stamps in (lo, hi] on all synapses of `pre` (after their deferred
// change). Dense path: one chronological walk over the log of all VNs' stamps (per synapse the
// literal order).
void MfVnPlasticity::LtdOfWindow(int32_t pre, int64_t lo_tick, int64_t hi_tick) {
  const size_t g = static_cast<size_t>(pre);
  const double* x = &x_[g * 3];
  if (!dense_) {
    for (int32_t j = topo_.row_begin[g]; j < topo_.row_begin[g + 1]; ++j) {
      const size_t sj = static_cast<size_t>(j);
      const int32_t post = topo_.post[sj];
      if (newest_tick_[static_cast<size_t>(post)] > lo_tick) {
        w_nS_[sj] = ApplyWindowLtd(post, lo_tick, hi_tick, x, w_nS_[sj]);
      }
    }
    return;
  }
  const int32_t* pair = &pair_syn_[g * static_cast<size_t>(n_post_)];
  // Local pointers, as in PfPcPlasticity::ApplyLogLtd.
  const int64_t* const log_tick = log_.tick.data();
  const int32_t* const log_post = log_.post.data();
  const int32_t* const log_count = log_.count.data();
  const double* const readout = pre_.readout.data();
  double* const w_nS = w_nS_.data();
  const double a_minus = p_.a_minus, w_min = p_.w_min_nS, w_max = p_.w_max_nS;
  const size_t capacity = static_cast<size_t>(log_.capacity());
  const int64_t written = log_.written();
  int64_t i = log_.FirstAfter(lo_tick);
  if (i >= written) return;
  size_t slot = log_.Slot(i);
  // The LTD step A_minus·P_s(τ) depends only on the lag τ − lo: computed once per lag of the
  // window (there are many more stamps than lags), with the same operations as per stamp.
  const int64_t first_lag = log_tick[slot] - lo_tick;
  const int64_t last_lag = std::min(hi_tick, log_.latest_tick()) - lo_tick;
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
  while (open_.head >= 0 && t_last_[static_cast<size_t>(open_.head)] + pre_.cutoff_ticks < tick) {
    const int32_t pre = open_.head;
    const size_t g = static_cast<size_t>(pre);
    const int64_t lo = t_last_[g];
    for (int32_t j = topo_.row_begin[g]; j < topo_.row_begin[g + 1]; ++j) {
      const size_t sj = static_cast<size_t>(j);
      w_nS_[sj] = Clip(w_nS_[sj] + dw_pending_nS_[sj], p_.w_min_nS, p_.w_max_nS);
      dw_pending_nS_[sj] = 0.0;
    }
    LtdOfWindow(pre, lo, lo + pre_.cutoff_ticks);
    window_open_[g] = 0;
    open_.Unlink(pre);
  }
}

void MfVnPlasticity::RecordTeaching(int32_t post, int64_t stamp_tick) {
  if (post < 0 || post >= n_post_ || stamp_tick < latest_stamp_) {
    ++rejected_calls_;
    return;
  }
  latest_stamp_ = stamp_tick;
  if (p_.mfvn_pre_side_ltd) CloseWindowsBefore(stamp_tick - 1);
  const size_t p = static_cast<size_t>(post);
  k_post_tick_[p] = -1;
  if (dense_) log_.Append(post, stamp_tick);
  const size_t base = p * static_cast<size_t>(ring_capacity_);
  const int64_t mask = ring_capacity_ - 1;
  const int64_t n = n_written_[p];
  double pqr[3] = {0.0, 0.0, 0.0};
  if (n > 0) {
    const size_t last = base + static_cast<size_t>((n - 1) & mask);
    std::copy_n(&ring_pqr_[last * 3], 3, pqr);
    AdvanceCos(post_, stamp_tick - newest_tick_[p], pqr);
  }
  pqr[0] += 1.0;
  size_t slot;
  if (n > 0 && newest_tick_[p] == stamp_tick) {  // a second teaching event at the same tick
    slot = base + static_cast<size_t>((n - 1) & mask);
    ++ring_count_[slot];
  } else {
    slot = base + static_cast<size_t>(n & mask);
    ring_tick_[slot] = stamp_tick;
    ring_count_[slot] = 1;
    ++n_written_[p];
    newest_tick_[p] = stamp_tick;
  }
  std::copy_n(pqr, 3, &ring_pqr_[slot * 3]);
}

std::span<const double> MfVnPlasticity::OnPreSpike(int32_t pre, int64_t t_tick, int multiplicity) {
  if (pre < 0 || pre >= n_pre_) {
    ++rejected_calls_;
    return {};
  }
  const size_t g = static_cast<size_t>(pre);
  const int32_t b = topo_.row_begin[g];
  const int32_t e = topo_.row_begin[g + 1];
  const std::span<const double> row(w_nS_.data() + b, static_cast<size_t>(e - b));
  const int spikes = p_.counts_multiplicity ? multiplicity : 1;
  if (t_tick < 1 || t_tick < t_last_[g] || t_tick < latest_stamp_ - 1 || spikes < 1 ||
      t_tick < latest_spike_) {
    ++rejected_calls_;
    return row;
  }
  latest_spike_ = t_tick;
  const int64_t lo = t_last_[g];
  const int64_t hi = std::min(t_tick, lo + pre_.cutoff_ticks);
  double* x = &x_[g * 3];
  const bool scan = p_.mfvn_pre_side_ltd && window_open_[g] != 0;
  const double lo_w = p_.w_min_nS, hi_w = p_.w_max_nS;
  // 1. deferred change of the previous spike, 2. LTD of the new teaching stamps vs earlier MF
  // spikes.
  for (int32_t j = b; j < e; ++j) {
    const size_t sj = static_cast<size_t>(j);
    w_nS_[sj] = Clip(w_nS_[sj] + dw_pending_nS_[sj], lo_w, hi_w);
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
    if (k_post_tick_[post] != t_tick) {
      k_post_[post] = TeachingTrace(static_cast<int32_t>(post), t_tick);
      k_post_tick_[post] = t_tick;
    }
    const double dw = p_.a_plus - p_.a_minus * k_post_[post];
    dw_pending_nS_[sj] = dw;
    for (int r = 1; r < spikes; ++r) w_nS_[sj] = Clip(w_nS_[sj] + dw, lo_w, hi_w);
  }
  // 5.
  t_last_[g] = t_tick;
  if (p_.mfvn_pre_side_ltd) {
    if (window_open_[g]) open_.Unlink(pre);
    window_open_[g] = 1;
    open_.AppendToTail(pre);
  }
  return row;
}

}  // namespace vorloop::brain
