// Per-lag tables of the two rules (docs/model.md §5.1, §5.2, §5.4): advance factors and kernel
// read-outs for every lag up to the history cut-off, exact or as the module's look-up tables
// (emulate_luts).
#include <cmath>
#include <cstdint>
#include <numbers>
#include <utility>
#include <vector>

#include "brain_server/plasticity/rule_scaffold.h"

namespace vorloop::brain::detail {
namespace {

// exp / sin / cos as the module's look-up tables (docs/model.md §5.4).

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
// (docs/model.md §5.4: the exp table returns 0 for arguments below −20). The exponent is evaluated
// exactly as the table builders below evaluate it, so the cut-off and the tables agree.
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

// Binomial coefficient C(n, k) for n ≤ 20 (exact in double).
double Binomial(int n, int k) {
  double c = 1.0;
  for (int i = 1; i <= k; ++i) c = c * static_cast<double>(n - k + i) / static_cast<double>(i);
  return c;
}

}  // namespace

// PF–PC tables. State x = (E, C_1..C_m, S_1..S_m). For a lag L (Δ = L·h), ρ = e^{−βΔ}, φ_k = 2kβΔ:
//   advance row = (ρ, ρcos φ_1..ρcos φ_m, ρsin φ_1..ρsin φ_m):
//       E ← ρE,  C_k ← ρ(C_k cos φ_k − S_k sin φ_k),  S_k ← ρ(S_k cos φ_k + C_k sin φ_k);
//   readout row = F·(c_0ρ, c_kρcos φ_k, −c_kρ sin φ_k) so that a(t_last + Δ) = readout · x is the
//   LTD activity F[c_0 E + Σ c_k C_k] of the state advanced by Δ (docs/model.md §5.1), folded into
//   one 11-term dot product.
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
// π/2, docs/model.md §5.2). For a lag L: ε = e^{−nΔ/τ}, c = cos ωΔ, s = sin ωΔ;
//   advance row = (εc², εs², 2εcs, ε(c² − s²), εcs):
//       P ← εc²P + εs²Q − 2εcs R,  Q ← εc²Q + εs²P + 2εcs R,  R ← ε(c² − s²)R + εcs(P − Q);
//   readout row = (εc², εs², −2εcs): the advanced P, i.e. the kernel sum Σ_j K(t − t_j).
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

}  // namespace vorloop::brain::detail
