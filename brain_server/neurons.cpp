#include "brain_server/neurons.h"

#include "brain_server/fast_exp.h"
#include "common/state/state_io.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <sstream>
#include <stdexcept>

// The membrane kernels' helpers pass GCC vectors (VD below) by value. They are internal and always
// inlined into the target_clones kernels, so no call with a vector argument crosses an ABI
// boundary and g++'s note on the AVX calling convention (-Wpsabi, given at the end of the file
// for the clones) does not apply.
#pragma GCC diagnostic ignored "-Wpsabi"

namespace vorloop::brain {

bool ParseNeuronModel(const std::string& name, NeuronModel* model) {
  if (name == "parrot") {
    *model = NeuronModel::kParrot;
  } else if (name == "iaf_cond_alpha") {
    *model = NeuronModel::kIafCondAlpha;
  } else if (name == "iaf_cond_exp_cs") {
    *model = NeuronModel::kIafCondExpCs;
  } else if (name == "iaf_cond_exp_cos") {
    *model = NeuronModel::kIafCondExpCos;
  } else {
    return false;
  }
  return true;
}

const char* NeuronModelName(NeuronModel model) {
  switch (model) {
    case NeuronModel::kParrot:
      return "parrot";
    case NeuronModel::kIafCondAlpha:
      return "iaf_cond_alpha";
    case NeuronModel::kIafCondExpCs:
      return "iaf_cond_exp_cs";
    case NeuronModel::kIafCondExpCos:
      return "iaf_cond_exp_cos";
  }
  return "?";
}

LifParams DefaultLifParams(NeuronModel model) {
  LifParams p;  // iaf_cond_alpha: GrC/GoC values, V(0) = -65 mV
  if (model == NeuronModel::kIafCondExpCs) {
    p.C_m_pF = 0.314;
    p.g_L_nS = 0.012;
    p.E_L_mV = -70.0;
    p.V_th_mV = -52.0;
    p.V_reset_mV = -70.0;
    p.E_in_mV = -75.0;
    p.E_3_mV = 0.0;
    p.tau_ex_ms = 0.85;
    p.tau_in_ms = 5.45;
    p.tau_3_ms = 0.85;
    p.V_init_mV = -70.0;
  } else if (model == NeuronModel::kIafCondExpCos) {
    p.C_m_pF = 0.002;
    p.g_L_nS = 0.0002;
    p.E_L_mV = -70.0;
    p.V_th_mV = -40.0;
    p.V_reset_mV = -70.5;
    p.E_in_mV = -80.0;
    p.E_3_mV = 0.0;
    p.tau_ex_ms = 0.5;
    p.tau_in_ms = 7.0;
    p.tau_3_ms = 0.85;
    p.V_init_mV = -70.0;
  }
  return p;
}

std::string LifParams::Validate() const {
  std::ostringstream m;
  auto positive = [&m](const char* name, double v) {
    if (!(v > 0.0) || !std::isfinite(v)) m << name << " = " << v << " must be > 0; ";
  };
  positive("C_m_pF", C_m_pF);
  positive("g_L_nS", g_L_nS);
  positive("tau_ex_ms", tau_ex_ms);
  positive("tau_in_ms", tau_in_ms);
  positive("tau_3_ms", tau_3_ms);
  if (!(t_ref_ms >= 0.0)) m << "t_ref_ms = " << t_ref_ms << " must be >= 0; ";
  if (!(V_reset_mV < V_th_mV)) {
    m << "V_reset_mV (" << V_reset_mV << ") must be < V_th_mV (" << V_th_mV << "); ";
  }
  return m.str();
}

void InputRing::Init(int n_slots, int n_neurons, int n_channels) {
  slots = static_cast<int>(std::bit_ceil(static_cast<unsigned>(std::max(n_slots, 2))));
  size = n_neurons;
  channels = n_channels;
  value.assign(static_cast<size_t>(channels) * slots * size, 0.0);
}

Population::Population(std::string name, NeuronModel model, int size, const LifParams& params,
                       double h_ms, int substeps, int ring_slots)
    : name_(std::move(name)),
      model_(model),
      size_(size),
      params_(params),
      h_ms_(h_ms),
      substeps_(substeps) {
  const std::string err = IsLif(model) ? params.Validate() : std::string();
  if (!err.empty()) throw std::invalid_argument("population '" + name_ + "': " + err);
  dt_sub_ms_ = h_ms_ / substeps_;
  n_ref_steps_ = static_cast<int>(std::floor(params_.t_ref_ms / h_ms_ + 0.5));
  const double tau[kNumChannels] = {params_.tau_ex_ms, params_.tau_in_ms, params_.tau_3_ms};
  for (int c = 0; c < kNumChannels; ++c) alpha_jump_[c] = std::exp(1.0) / tau[c];
  if (IsLif(model)) BuildUscTables();
  leak_decay_step_ = std::exp(-h_ms_ * params_.g_L_nS / params_.C_m_pF);
  // A neuron is "quiet" when its remaining synaptic drive cannot move V by more than 1e-12 mV in
  // one step: drive * h * 200 mV / C_m < 1e-12 mV, drive = sum(g) + sum(gamma tau) (200 mV bounds
  // |V - E_x|). Its conductances are then set to exactly 0 and V follows the leak propagator: this
  // saves the sub-step loop for silent cells and keeps decayed conductances out of the denormal
  // range. The discarded remainder integrates to at most drive * tau_max, i.e. an error below
  // 1e-12 mV * tau_max / h (< 1e-10 mV for the time constants here).
  quiet_bound_ = 1e-12 * params_.C_m_pF / (h_ms_ * 200.0);
  const int channels = IsLif(model) ? (IsAlpha(model) ? 2 : 3) : 1;
  input_.Init(ring_slots, size_, channels);
  Reset();
}

// Shapes of the membrane scheme (docs/model.md §3.6, "In vorloop"): over a sub-step s in [0, delta]
// every conductance is a coefficient (its value at s = 0) times one of: 1 (leak), e^{-s/tau}
// (exponential channel, and the g part of an alpha channel) or s e^{-s/tau} (the gamma part).
namespace {

struct Shape {
  double tau;   // 0: the constant leak shape
  bool linear;  // s e^{-s/tau}
  double Value(double s) const {
    if (tau == 0.0) return 1.0;
    return (linear ? s : 1.0) * std::exp(-s / tau);
  }
  double Slope(double s) const {
    if (tau == 0.0) return 0.0;
    return linear ? (1.0 - s / tau) * std::exp(-s / tau) : -std::exp(-s / tau) / tau;
  }
  // int_0^s of the shape.
  double Integral(double s) const {
    if (tau == 0.0) return s;
    if (!linear) return tau * (1.0 - std::exp(-s / tau));
    return tau * tau * (1.0 - std::exp(-s / tau) * (1.0 + s / tau));
  }
};

// int_0^delta (int_s^delta q) p(s) ds by composite Simpson's rule (4096 intervals: the shapes vary
// on >= 0.5 ms and delta <= 0.5 ms, so the rule's error is far below double rounding of the sum).
double MomentIntegral(const Shape& q, const Shape& p, double delta) {
  constexpr int kIntervals = 4096;
  const double dx = delta / kIntervals;
  const double q_total = q.Integral(delta);
  double sum = 0.0;
  for (int i = 0; i <= kIntervals; ++i) {
    const double s = i * dx;
    const double f = (q_total - q.Integral(s)) * p.Value(s);
    sum += f * (i == 0 || i == kIntervals ? 1.0 : (i % 2 == 1 ? 4.0 : 2.0));
  }
  return sum * dx / 3.0;
}

}  // namespace

void Population::BuildUscTables() {
  const LifParams& p = params_;
  UscTables& t = usc_;
  t = UscTables{};
  t.substeps = substeps_;
  t.dt_ms = dt_sub_ms_;
  const double tau[kNumChannels] = {p.tau_ex_ms, p.tau_in_ms, p.tau_3_ms};
  const double e_rev[kNumChannels] = {p.E_ex_mV, p.E_in_mV, p.E_3_mV};
  for (int c = 0; c < kNumChannels; ++c) t.decay[c] = std::exp(-dt_sub_ms_ / tau[c]);
  // Shape p, its coefficient scale k (coefficient = x k: x = 1 for the leak, else x = g or gamma
  // in nS or nS/ms) and its reversal potential (the leak's includes I_e).
  Shape shape[UscTables::kMaxShapes];
  double k[UscTables::kMaxShapes];
  double e[UscTables::kMaxShapes];
  shape[0] = Shape{0.0, false};
  k[0] = p.g_L_nS / p.C_m_pF;
  e[0] = p.E_L_mV + p.I_e_pA / p.g_L_nS;
  int n = 1;
  for (int c = 0; c < (IsAlpha(model_) ? 2 : 3); ++c) {
    shape[n] = Shape{tau[c], false};
    k[n] = 1.0 / p.C_m_pF;
    e[n] = e_rev[c];
    ++n;
    if (IsAlpha(model_)) {
      shape[n] = Shape{tau[c], true};
      k[n] = 1.0 / p.C_m_pF;
      e[n] = e_rev[c];
      ++n;
    }
  }
  const double d = dt_sub_ms_;
  for (int i = 0; i < n; ++i) {
    t.integral[i] = k[i] * shape[i].Integral(d);
    t.integral_e[i] = t.integral[i] * e[i];
    t.end[i] = k[i] * shape[i].Value(d);
    t.end_e[i] = t.end[i] * e[i];
    t.slope[i] = k[i] * shape[i].Slope(d);
    t.slope_e[i] = t.slope[i] * e[i];
    for (int j = 0; j < n; ++j)
      t.moment[i][j] = k[i] * k[j] * e[j] * MomentIntegral(shape[i], shape[j], d);
  }
  double factorial = 1.0;
  for (int m = 0; m < UscTables::kSeriesTerms; ++m) {
    if (m > 0) factorial *= m;
    t.series2[m] = 1.0 / (factorial * (m + 3));
    t.series3[m] = 1.0 / (factorial * (m + 4));
  }
}

void Population::Reset() {
  const auto n = static_cast<size_t>(size_);
  v_mV_.assign(IsLif(model_) ? n : 0, params_.V_init_mV);
  for (auto& g : g_nS_) g.assign(IsLif(model_) ? n : 0, 0.0);
  for (auto& g : gamma_nS_per_ms_) g.assign(IsAlpha(model_) ? n : 0, 0.0);
  ref_steps_left_.assign(IsLif(model_) ? n : 0, 0);
  active_flag_.assign(IsLif(model_) ? n : 0, 0);
  fired_flag_.assign(IsLif(model_) ? n : 0, 0);
  std::fill(input_.value.begin(), input_.value.end(), 0.0);
  UpdateActiveFlags();
}

namespace {
const char* const kChannelName[kNumChannels] = {"ex", "in", "3"};
}  // namespace

void Population::SaveState(state::StateWriter& w) const {
  const std::string f = "pop." + name_ + ".";
  w.PutVec(f + "v_mV", v_mV_);
  for (int c = 0; c < kNumChannels; ++c) w.PutVec(f + "g_" + kChannelName[c] + "_nS", g_nS_[c]);
  for (int c = 0; c < 2; ++c)
    w.PutVec(f + "gamma_" + kChannelName[c] + "_nS_per_ms", gamma_nS_per_ms_[c]);
  w.PutVec(f + "ref_steps_left", ref_steps_left_);
  w.PutVec(f + "input", input_.value);
}

Population::State Population::ReadState(state::StateReader& r) const {
  const std::string f = "pop." + name_ + ".";
  State s;
  // Every size is the model's: GetVec refuses another count.
  auto read = [&r](const std::string& field, const auto& model, auto* out) {
    out->resize(model.size());
    r.GetVec(field, out);
  };
  read(f + "v_mV", v_mV_, &s.v_mV);
  for (int c = 0; c < kNumChannels; ++c)
    read(f + "g_" + kChannelName[c] + "_nS", g_nS_[c], &s.g_nS[c]);
  for (int c = 0; c < 2; ++c)
    read(f + "gamma_" + kChannelName[c] + "_nS_per_ms", gamma_nS_per_ms_[c], &s.gamma_nS_per_ms[c]);
  read(f + "ref_steps_left", ref_steps_left_, &s.ref_steps_left);
  // A counter is set to n_ref on a spike and only counts down.
  for (size_t i = 0; i < s.ref_steps_left.size(); ++i) {
    const int32_t v = s.ref_steps_left[i];
    if (v < 0 || v > n_ref_steps_) {
      r.Fail(f + "ref_steps_left", "values in [0, " + std::to_string(n_ref_steps_) + "]",
             std::to_string(v) + " at neuron " + std::to_string(i));
    }
  }
  read(f + "input", input_.value, &s.input);
  return s;
}

void Population::CommitState(State&& s) noexcept {
  v_mV_.swap(s.v_mV);
  for (int c = 0; c < kNumChannels; ++c) g_nS_[c].swap(s.g_nS[c]);
  for (int c = 0; c < 2; ++c) gamma_nS_per_ms_[c].swap(s.gamma_nS_per_ms[c]);
  ref_steps_left_.swap(s.ref_steps_left);
  input_.value.swap(s.input);
  UpdateActiveFlags();
}

void Population::Evolve(int64_t step, StepSpikes& out) {
  out.count = 0;
  if (model_ == NeuronModel::kParrot) {
    EvolveParrot(step, out);
  } else {
    EvolveLif(step, out);
  }
}

void Population::EvolveParrot(int64_t step, StepSpikes& out) {
  double* count = input_.Slot(0, step);
  for (int i = 0; i < size_; ++i) {
    if (count[i] > 0.0) {
      // Multiplicity is stored in 16 bits; 65535 events in one 0.5 ms step is far beyond any rate
      // this model produces (it would be a 131 MHz source).
      out.Push(i, static_cast<uint16_t>(std::min(count[i], 65535.0)));
      count[i] = 0.0;
    }
  }
}

namespace {

// Membrane integration of the active neurons of one step (docs/model.md §3.6, "In vorloop"), in
// place, in blocks of eight neurons (one GCC vector of eight doubles per field: an AVX-512
// register, two AVX2 or four SSE2 registers; blocks of four were about 20 % slower in the 60 s
// drive: the independent halves of a block overlap the scheme's long dependency chains). A block
// is skipped when none of its neurons is active; in a block with quiet neurons those lanes are
// computed too and then given back their old values, so every neuron is integrated or left alone
// exactly as the quiet-cell rule says. GrC activity is clustered (neighbouring GrC share their
// mossy fibres): in the 60 s drive 518 of 2000 GrC are active per step on average and their
// blocks hold 547 lanes, so the waste is small and the gather into scratch arrays (and the
// scatter back) that this replaced is gone. Each lane runs the same IEEE operations whatever its
// position or the instruction set: no branches inside a block, and the fused multiply-adds are
// written out (Fma, fast_exp.h) while the compiler contracts nothing (-ffp-contract=off).
//
// The scheme, per (sub-)step of length delta with the conductances known in closed form: with
// a(s) = total conductance / C_m and b(s) = (sum of conductance * reversal) / C_m, the exact
// solution is V(delta) = e^{-A} V(0) + int_0^A e^{-u} V_inf(u) du, where u is the membrane time
// still to go (u(s) = int_s^delta a, A = u(0)) and V_inf = b / a. V_inf(u) is replaced by the
// cubic that has V_inf's value and slope at the end of the step (u = 0) and V_inf's two exact
// moments int V_inf du = int b ds and int u V_inf du = int u b ds; the integral of e^{-u} times a
// cubic is closed-form. Every moment is a sum over the conductance shapes of a coefficient (the
// neuron's g or gamma at the start of the step) times a per-population constant (UscTables).
constexpr int kLanes = 8;  // one uint64_t of active flags per block, see IntegrateBlocks
typedef double VD __attribute__((vector_size(8 * kLanes)));
typedef uint64_t VU __attribute__((vector_size(8 * kLanes)));

[[gnu::always_inline]] inline VD Splat(double c) { return VD{} + c; }

// The sums over the shapes and the series are fused multiply-adds (Fma, fast_exp.h): one rounding
// per term, about 10 % of the brain's time less than separate multiplies and adds.
template <int NB>
[[gnu::always_inline]] inline VD UscStep(const UscTables& t, const VD (&x)[NB], VD v) {
  VD A{}, S{}, a_h{}, b_h{}, da_h{}, db_h{}, M{};
#pragma GCC unroll 8
  for (int p = 0; p < NB; ++p) {
    A = Fma(x[p], Splat(t.integral[p]), A);
    S = Fma(x[p], Splat(t.integral_e[p]), S);
    a_h = Fma(x[p], Splat(t.end[p]), a_h);
    b_h = Fma(x[p], Splat(t.end_e[p]), b_h);
    da_h = Fma(x[p], Splat(t.slope[p]), da_h);
    db_h = Fma(x[p], Splat(t.slope_e[p]), db_h);
  }
#pragma GCC unroll 8
  for (int q = 0; q < NB; ++q) {
    VD row{};
#pragma GCC unroll 8
    for (int p = 0; p < NB; ++p) row = Fma(x[p], Splat(t.moment[q][p]), row);
    M = Fma(x[q], row, M);
  }
  const VD inv_a = 1.0 / a_h;
  const VD v_end = b_h * inv_a;                            // V_inf at the end of the step
  const VD slope = (v_end * da_h - db_h) * inv_a * inv_a;  // dV_inf/du there
  const VD inv_A = 1.0 / A;
  const VD A2 = A * A, A3 = A2 * A;
  const VD r0 = S - A * v_end - 0.5 * slope * A2;
  const VD r1 = M - 0.5 * v_end * A2 - slope * A3 * (1.0 / 3.0);
  const VD e = ExpNonPositiveT<VD, VU>(-A);
  const VD i0 = 1.0 - e;
  const VD i1 = 1.0 - e * (1.0 + A);
  // j2 = int_0^A u^2 e^{-u} du / A^3, j3 = int_0^A u^3 e^{-u} du / A^4: closed form, or for small A
  // (where the closed form cancels) the series sum_n (-A)^n / (n! (n + 3)) and (n + 4).
  const VD inv_A3 = inv_A * inv_A * inv_A;
  const VD j2_closed = (2.0 - e * (2.0 + 2.0 * A + A2)) * inv_A3;
  const VD j3_closed = (6.0 - e * (6.0 + 6.0 * A + 3.0 * A2 + A3)) * inv_A3 * inv_A;
  VD j2_series{}, j3_series{}, term = Splat(1.0);
#pragma GCC unroll 10
  for (int n = 0; n < 10; ++n) {
    j2_series = Fma(term, Splat(t.series2[n]), j2_series);
    j3_series = Fma(term, Splat(t.series3[n]), j3_series);
    term *= -A;
  }
  const auto small = A < 0.05;
  const VD j2 = small ? j2_series : j2_closed;
  const VD j3 = small ? j3_series : j3_closed;
  return e * v + v_end * i0 + slope * i1 + (48.0 * j2 - 60.0 * j3) * r0 +
         (80.0 * j3 - 60.0 * j2) * r1 * inv_A;
}

// Fields of a block of kLanes neurons: loaded from the population's arrays, or for the last,
// partial block from a padded copy.
template <int NF>
struct Block {
  VD f[NF];
};

template <int NF>
[[gnu::always_inline]] inline Block<NF> LoadBlock(double* const (&field)[NF], int i) {
  Block<NF> b;
  for (int k = 0; k < NF; ++k) std::memcpy(&b.f[k], field[k] + i, sizeof(VD));
  return b;
}

template <int NF>
[[gnu::always_inline]] inline void StoreBlock(const Block<NF>& b, double* const (&field)[NF],
                                              int i) {
  for (int k = 0; k < NF; ++k) std::memcpy(field[k] + i, &b.f[k], sizeof(VD));
}

// Alpha model, fields v, g_ex, gamma_ex, g_in, gamma_in: shapes leak, e^{-s/tau_ex},
// s e^{-s/tau_ex}, e^{-s/tau_in}, s e^{-s/tau_in}.
[[gnu::always_inline]] inline Block<5> StepAlpha(const UscTables& t, Block<5> b) {
  VD& v = b.f[0];
  VD& g0 = b.f[1];
  VD& gam0 = b.f[2];
  VD& g1 = b.f[3];
  VD& gam1 = b.f[4];
  const VD x[5] = {Splat(1.0), g0, gam0, g1, gam1};
  v = UscStep<5>(t, x, v);
  // g(t + delta) = (g + gamma delta) e^{-delta/tau}, gamma(t + delta) = gamma e^{-delta/tau}.
  g0 = (g0 + gam0 * t.dt_ms) * t.decay[0];
  g1 = (g1 + gam1 * t.dt_ms) * t.decay[1];
  gam0 *= t.decay[0];
  gam1 *= t.decay[1];
  return b;
}

// Exponential models, fields v, g_ex, g_in, g_3 (NF = 4) or v, g_ex, g_in with g_3 = 0 (NF = 3:
// the same operations for the other terms, since adding 0 * table and 0 to each sum is exact, so
// both give identical results when g_3 is 0): shapes leak, e^{-s/tau_ex}, e^{-s/tau_in},
// e^{-s/tau_3}.
template <int NF>
[[gnu::always_inline]] inline Block<NF> StepExp(const UscTables& t, Block<NF> b) {
  VD x[NF];
  x[0] = Splat(1.0);
  for (int k = 1; k < NF; ++k) x[k] = b.f[k];
  b.f[0] = UscStep<NF>(t, x, b.f[0]);
  for (int k = 1; k < NF; ++k) b.f[k] *= t.decay[k - 1];
  return b;
}

// Values of the per-neuron active flag. Bit 0: active, integrated by the scheme above. The alpha
// model also tells a quiet neuron whose conductances and gamma terms are all exactly 0
// (kQuietZero) from one that still holds the small values that made it quiet (kQuiet, zeroed in
// its next step): a block of quiet-zero neurons without input or refractory neuron only needs the
// leak step (see FinishAlpha).
constexpr uint8_t kQuietZero = 0, kActive = 1, kQuiet = 2;

// The neurons i..i+kLanes-1 of `field` with their flags act[0..kLanes), one or more of them active.
template <int NF, class Step>
[[gnu::always_inline]] inline void IntegrateBlock(const UscTables& t, double* const (&field)[NF],
                                                  int i, const uint8_t* act, Step step) {
  const Block<NF> old = LoadBlock(field, i);
  Block<NF> b = step(t, old);
  VU lane;
  for (int j = 0; j < kLanes; ++j) lane[j] = act[j] & kActive;
  for (int k = 0; k < NF; ++k) b.f[k] = lane != 0 ? b.f[k] : old.f[k];
  StoreBlock(b, field, i);
}

// Integrates the active neurons of `field` (n neurons, active[i] & kActive) in place over one
// sub-step with `step`.
template <int NF, class Step>
[[gnu::always_inline]] inline void IntegrateBlocks(const UscTables& t, int n,
                                                   double* const (&field)[NF],
                                                   const uint8_t* __restrict active, Step step) {
  static_assert(kLanes == sizeof(uint64_t), "one word of flags per block");
  int i = 0;
  for (; i + kLanes <= n; i += kLanes) {
    uint64_t word;
    std::memcpy(&word, active + i, sizeof(word));
    if ((word & 0x0101010101010101u) != 0) IntegrateBlock<NF>(t, field, i, active + i, step);
  }
  if (i == n) return;
  // The last n - i < kLanes neurons through a padded block (pad lanes: V = 0, no conductance,
  // quiet).
  double pad[NF][kLanes] = {};
  double* padded[NF];
  uint8_t pad_active[kLanes] = {};
  for (int k = 0; k < NF; ++k) {
    padded[k] = pad[k];
    for (int j = i; j < n; ++j) pad[k][j - i] = field[k][j];
  }
  for (int j = i; j < n; ++j) pad_active[j - i] = active[j];
  IntegrateBlock<NF>(t, padded, 0, pad_active, step);
  for (int k = 0; k < NF; ++k) {
    for (int j = i; j < n; ++j) field[k][j] = pad[k][j - i];
  }
}

__attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default"))) void IntegrateAlpha(
    const UscTables t, int n, double* const (&field)[5], const uint8_t* __restrict active) {
  // The sub-step loop outside, so that the tables' broadcasts are hoisted out of the block loop.
  for (int s = 0; s < t.substeps; ++s) IntegrateBlocks<5>(t, n, field, active, StepAlpha);
}

__attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default"))) void IntegrateExp(
    const UscTables t, int n, double* const (&field)[4], const uint8_t* __restrict active) {
  // The sub-step loop outside, so that the tables' broadcasts are hoisted out of the block loop.
  for (int s = 0; s < t.substeps; ++s) IntegrateBlocks<4>(t, n, field, active, StepExp<4>);
}

__attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default"))) void IntegrateExp2(
    const UscTables t, int n, double* const (&field)[3], const uint8_t* __restrict active) {
  // The sub-step loop outside, so that the tables' broadcasts are hoisted out of the block loop.
  for (int s = 0; s < t.substeps; ++s) IntegrateBlocks<3>(t, n, field, active, StepExp<3>);
}

// The quiet-cell rule of quiet_bound_ (docs/model.md §3.5 step 1): active[i] = kActive unless the
// synaptic drive of neuron i is below `bound`. The per-step passes below evaluate it for the next
// step at their end; this pass only after Reset and CommitState. Identical in every clone.
__attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default"),
               optimize("fp-contract=off"))) void
ActiveAlpha(int n, double bound, double tau0, double tau1, const double* __restrict g0,
            const double* __restrict g1, const double* __restrict gam0,
            const double* __restrict gam1, uint8_t* __restrict active) {
  for (int i = 0; i < n; ++i) {
    const bool quiet = g0[i] + g1[i] + gam0[i] * tau0 + gam1[i] * tau1 < bound;
    const bool zero = g0[i] + g1[i] + gam0[i] + gam1[i] == 0.0;
    active[i] = quiet ? (zero ? kQuietZero : kQuiet) : kActive;
  }
}

__attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default"),
               optimize("fp-contract=off"))) void
ActiveExp(int n, double bound, const double* __restrict g0, const double* __restrict g1,
          const double* __restrict g2, uint8_t* __restrict active) {
  for (int i = 0; i < n; ++i) active[i] = g0[i] + g1[i] + g2[i] < bound ? 0 : 1;
}

// Appends the indices i with flag[i] != 0 to `out` in increasing order and returns their number.
// Eight flags are tested at once, so long runs of zeros cost one load per eight neurons.
int Compact(int n, const uint8_t* flag, int32_t* out) {
  int count = 0;
  int i = 0;
  for (; i + 8 <= n; i += 8) {
    uint64_t word;
    std::memcpy(&word, flag + i, sizeof(word));
    if (word == 0) continue;
    for (int j = 0; j < 8; ++j) {
      out[count] = i + j;
      count += flag[i + j];
    }
  }
  for (; i < n; ++i) {
    out[count] = i;
    count += flag[i];
  }
  return count;
}

// The rest of a step in one element-wise pass per neuron, after the active neurons were
// integrated: the quiet neurons take the exact leak propagator with their conductances set to 0
// (docs/model.md §3.5 step 1, the quiet-cell rule), then steps 2-4 (input jumps of the exponential
// models, the refractory clamp or the threshold test with fired[i] = 1 for a spike, the alpha
// jumps, the clearing of the input slots), then the quiet test of the next step into active[i].
// Per neuron these are the operations of the spec in its order (the quiet neurons' leak step
// commutes with the integration of the others). One pass instead of two over the state: the
// separate classify pass took 10 % of the run, mostly waiting for memory.
//
// Every store writes a value computed from the load, never the loaded value itself: g++ 12 drops
// a store `x[i] = c ? y : x[i]` in the c = false case and vectorises what remains as masked
// stores (vmaskmovpd), which are microcoded on AMD Zen (these passes took 17 % of the run). The
// forms used are exact: g·1 = g, g·0 = +0 for g >= 0 (conductances are never negative), y + 0 =
// y and 0 + v = v (v is never -0).
struct FinishConsts {
  double v_th, v_reset, jump0, jump1;
  int32_t n_ref;
  double bound, tau0, tau1, v_inf_leak, leak;
};

// True if any lane of the mask is set (a tree of ORs over halves).
typedef int64_t VM __attribute__((vector_size(8 * kLanes)));  // lane masks of VD comparisons
[[gnu::always_inline]] inline bool AnyLane(const VM& m) {
  static_assert(kLanes == 8);
  typedef int64_t M4 __attribute__((vector_size(32)));
  typedef int64_t M2 __attribute__((vector_size(16)));
  const M4 m4 =
      __builtin_shufflevector(m, m, 0, 1, 2, 3) | __builtin_shufflevector(m, m, 4, 5, 6, 7);
  const M2 m2 = __builtin_shufflevector(m4, m4, 0, 1) | __builtin_shufflevector(m4, m4, 2, 3);
  return (m2[0] | m2[1]) != 0;
}

// Alpha model: FinishExp's pass (below) with the alpha jumps (gamma += e / tau * input) instead of
// conductance jumps, over the neurons [begin, end).
[[gnu::always_inline]] inline void FinishAlphaRange(
    const FinishConsts& c, int begin, int end, double* __restrict v, int32_t* __restrict ref,
    double* __restrict g0, double* __restrict g1, double* __restrict gam0, double* __restrict gam1,
    double* __restrict in0, double* __restrict in1, uint8_t* __restrict active,
    uint8_t* __restrict fired) {
  for (int i = begin; i < end; ++i) {
    const bool quiet = (active[i] & kActive) == 0;
    const double keep = quiet ? 0.0 : 1.0;
    const double v1 =
        (quiet ? c.v_inf_leak + (v[i] - c.v_inf_leak) * c.leak : 0.0) + (quiet ? 0.0 : v[i]);
    const double a0 = g0[i] * keep, a1 = g1[i] * keep;
    const int32_t r = ref[i];
    const bool fire = r <= 0 && v1 >= c.v_th;
    const bool clamp = r > 0 || fire;
    v[i] = (clamp ? c.v_reset : 0.0) + (clamp ? 0.0 : v1);
    // r >= 0 always (set to n_ref, counted down to 0), so a spike (r == 0) gives n_ref.
    ref[i] = r - (r > 0 ? 1 : 0) + (fire ? c.n_ref : 0);
    fired[i] = fire ? 1 : 0;
    const double b0 = gam0[i] * keep + in0[i] * c.jump0;
    const double b1 = gam1[i] * keep + in1[i] * c.jump1;
    g0[i] = a0;
    g1[i] = a1;
    gam0[i] = b0;
    gam1[i] = b1;
    in0[i] = 0.0;
    in1[i] = 0.0;
    const bool still_quiet = a0 + a1 + b0 * c.tau0 + b1 * c.tau1 < c.bound;
    const bool all_zero = a0 + a1 + b0 + b1 == 0.0;  // all four are >= 0
    active[i] = still_quiet ? (all_zero ? kQuietZero : kQuiet) : kActive;
  }
}

// The alpha model's finishing pass. A block of kLanes quiet-zero neurons with no input, no
// refractory neuron and no spike (in the 60 s drive 73 % of the GrC and GoC blocks per step)
// only takes the leak step: every other value of such a neuron is 0 and stays 0, so the full pass
// would store what it loaded. The leak step is the full pass's, so the shortcut changes no bit.
__attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default"),
               optimize("fp-contract=off"))) void
FinishAlpha(const FinishConsts c, int n, double* __restrict v, int32_t* __restrict ref,
            double* __restrict g0, double* __restrict g1, double* __restrict gam0,
            double* __restrict gam1, double* __restrict in0, double* __restrict in1,
            uint8_t* __restrict active, uint8_t* __restrict fired) {
  int begin = 0;  // first neuron of the blocks that still need the full pass
  for (int i = 0; i + kLanes <= n; i += kLanes) {
    // Raw bits: any flag, refractory counter or input of the block not 0.
    uint64_t bits;
    std::memcpy(&bits, active + i, sizeof bits);
    for (int l = 0; l < kLanes; ++l) {
      uint64_t x0, x1;
      std::memcpy(&x0, in0 + i + l, sizeof x0);
      std::memcpy(&x1, in1 + i + l, sizeof x1);
      bits |= x0 | x1;
    }
    for (int l = 0; l < kLanes; l += 2) {
      uint64_t r2;
      std::memcpy(&r2, ref + i + l, sizeof r2);
      bits |= r2;
    }
    if (bits != 0) continue;
    VD v1;
    std::memcpy(&v1, v + i, sizeof v1);
    v1 = c.v_inf_leak + (v1 - c.v_inf_leak) * c.leak;
    if (AnyLane(v1 >= c.v_th)) continue;
    FinishAlphaRange(c, begin, i, v, ref, g0, g1, gam0, gam1, in0, in1, active, fired);
    std::memcpy(v + i, &v1, sizeof v1);
    std::memset(fired + i, 0, kLanes);
    begin = i + kLanes;
  }
  FinishAlphaRange(c, begin, n, v, ref, g0, g1, gam0, gam1, in0, in1, active, fired);
}

__attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default"),
               optimize("fp-contract=off"))) void
FinishExp(const FinishConsts c, int n, double* __restrict v, int32_t* __restrict ref,
          double* __restrict g0, double* __restrict g1, double* __restrict g2,
          double* __restrict in0, double* __restrict in1, double* __restrict in2,
          uint8_t* __restrict active, uint8_t* __restrict fired) {
  for (int i = 0; i < n; ++i) {
    const bool quiet = active[i] == 0;
    const double keep = quiet ? 0.0 : 1.0;
    const double v1 =
        (quiet ? c.v_inf_leak + (v[i] - c.v_inf_leak) * c.leak : 0.0) + (quiet ? 0.0 : v[i]);
    const double a0 = g0[i] * keep + in0[i];
    const double a1 = g1[i] * keep + in1[i];
    const double a2 = g2[i] * keep + in2[i];
    g0[i] = a0;
    g1[i] = a1;
    g2[i] = a2;
    in0[i] = 0.0;
    in1[i] = 0.0;
    in2[i] = 0.0;
    const int32_t r = ref[i];
    const bool fire = r <= 0 && v1 >= c.v_th;
    const bool clamp = r > 0 || fire;
    v[i] = (clamp ? c.v_reset : 0.0) + (clamp ? 0.0 : v1);
    ref[i] = r - (r > 0 ? 1 : 0) + (fire ? c.n_ref : 0);
    fired[i] = fire ? 1 : 0;
    active[i] = a0 + a1 + a2 < c.bound ? 0 : 1;
  }
}

// False if every x[j] is +0.0 (an OR of the raw bits, which vectorises; a -0.0 counts as non-zero,
// which only selects the general kernel).
__attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default"))) bool AnyNonZero(
    int n, const double* __restrict x) {
  uint64_t bits = 0;
  for (int j = 0; j < n; ++j) {
    uint64_t b;
    std::memcpy(&b, x + j, sizeof b);
    bits |= b;
  }
  return bits != 0;
}

}  // namespace

void Population::EvolveLif(int64_t step, StepSpikes& out) {
  const LifParams& p = params_;
  const bool alpha = IsAlpha(model_);
  const int n = size_;
  double* const v = v_mV_.data();
  double* const g0 = g_nS_[0].data();
  double* const g1 = g_nS_[1].data();
  double* const g2 = alpha ? nullptr : g_nS_[2].data();
  double* const gam0 = alpha ? gamma_nS_per_ms_[0].data() : nullptr;
  double* const gam1 = alpha ? gamma_nS_per_ms_[1].data() : nullptr;
  double* const in0 = input_.Slot(0, step);
  double* const in1 = input_.Slot(1, step);
  double* const in2 = alpha ? nullptr : input_.Slot(2, step);
  uint8_t* const active = active_flag_.data();
  uint8_t* const fired = fired_flag_.data();

  // 1. Integrate (k h, (k+1) h] with no input inside the step (docs/model.md §3.5, 3.6). The
  // active neurons (flags from the end of the previous step, see FinishAlpha) are integrated in
  // place with the scheme above; the quiet ones (see quiet_bound_) take the exact leak propagator
  // in the finishing pass.
  const double v_inf_leak = p.E_L_mV + p.I_e_pA / p.g_L_nS;
  const FinishConsts fc{p.V_th_mV,    p.V_reset_mV,    alpha_jump_[0], alpha_jump_[1],
                        n_ref_steps_, quiet_bound_,    p.tau_ex_ms,    p.tau_in_ms,
                        v_inf_leak,   leak_decay_step_};
  int32_t* const ref = ref_steps_left_.data();
  if (alpha) {
    double* const field[5] = {v, g0, gam0, g1, gam1};
    IntegrateAlpha(usc_, n, field, active);
  } else if (AnyNonZero(n, g2)) {
    double* const field[4] = {v, g0, g1, g2};
    IntegrateExp(usc_, n, field, active);
  } else {
    // The third channel carries no conductance in the default network (IO->PC and PC->VN
    // teaching weights are 0): IntegrateExp2 is IntegrateExp with g_3 = 0 (bit-identical).
    double* const field[3] = {v, g0, g1};
    IntegrateExp2(usc_, n, field, active);
  }

  // Quiet neurons' leak step; 2.-4. jumps, refractory clamp / threshold test, alpha jumps; the
  // input slots are cleared; the quiet test of the next step.
  if (alpha) {
    FinishAlpha(fc, n, v, ref, g0, g1, gam0, gam1, in0, in1, active, fired);
  } else {
    FinishExp(fc, n, v, ref, g0, g1, g2, in0, in1, in2, active, fired);
  }
  out.count = Compact(n, fired, out.index.data());
  std::fill_n(out.multiplicity.data(), out.count, uint16_t{1});
}

void Population::UpdateActiveFlags() {
  if (!IsLif(model_)) return;
  if (IsAlpha(model_)) {
    ActiveAlpha(size_, quiet_bound_, params_.tau_ex_ms, params_.tau_in_ms, g_nS_[0].data(),
                g_nS_[1].data(), gamma_nS_per_ms_[0].data(), gamma_nS_per_ms_[1].data(),
                active_flag_.data());
  } else {
    ActiveExp(size_, quiet_bound_, g_nS_[0].data(), g_nS_[1].data(), g_nS_[2].data(),
              active_flag_.data());
  }
}

}  // namespace vorloop::brain
