#include "brain_server/neurons.h"

#include "brain_server/fast_exp.h"
#include "common/state/state_io.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <sstream>
#include <stdexcept>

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
  for (int c = 0; c < kNumChannels; ++c) {
    decay_sub_[c] = std::exp(-dt_sub_ms_ / tau[c]);
    decay_half_[c] = std::exp(-0.5 * dt_sub_ms_ / tau[c]);
    decay_step_[c] = std::exp(-h_ms_ / tau[c]);
    alpha_jump_[c] = std::exp(1.0) / tau[c];
  }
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

void Population::Reset() {
  const auto n = static_cast<size_t>(size_);
  v_mV_.assign(IsLif(model_) ? n : 0, params_.V_init_mV);
  for (auto& g : g_nS_) g.assign(IsLif(model_) ? n : 0, 0.0);
  for (auto& g : gamma_nS_per_ms_) g.assign(IsAlpha(model_) ? n : 0, 0.0);
  ref_steps_left_.assign(IsLif(model_) ? n : 0, 0);
  active_.assign(IsLif(model_) ? n : 0, 0);
  flag_.assign(IsLif(model_) ? n : 0, 0);
  for (auto& sc : scratch_) sc.assign(IsLif(model_) ? n : 0, 0.0);
  std::fill(input_.value.begin(), input_.value.end(), 0.0);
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

// Membrane integration of the active neurons of one step, SoA over neurons with the sub-step loop
// outside so that the neuron loop vectorises (ExpNonPositive has no branches). target_clones lets
// the same source run with AVX-512 / AVX2 where available. Caveat (measured, see docs/brain.md):
// g++ 12 contracts a*b+c into FMA in the x86-64-v4 clone even with -std=c++20, so on AVX-512
// machines V can differ in the last bits from the avx2/default clones (which have no FMA); the
// results are deterministic on one machine for any thread count. The helper kernels below are
// built with fp-contract=off and match the scalar code bit for bit.
struct SubstepConsts {
  int substeps;
  double dt_ms, half_dt_ms, dt_over_c, g_l, gl_el_ie;
  double e_rev[kNumChannels];
  double decay_sub[kNumChannels];
  double decay_half[kNumChannels];
};

__attribute__((target_clones("arch=x86-64-v4", "avx2", "default"))) void IntegrateAlpha(
    const SubstepConsts c, int n, double* __restrict v, double* __restrict g0,
    double* __restrict g1, double* __restrict gam0, double* __restrict gam1) {
  for (int s = 0; s < c.substeps; ++s) {
    for (int j = 0; j < n; ++j) {
      // g(t + u) = (g + gamma u) e^{-u/tau}, gamma(t + u) = gamma e^{-u/tau}; midpoint u = delta/2.
      const double g_ex_mid = (g0[j] + gam0[j] * c.half_dt_ms) * c.decay_half[0];
      const double g_in_mid = (g1[j] + gam1[j] * c.half_dt_ms) * c.decay_half[1];
      g0[j] = (g0[j] + gam0[j] * c.dt_ms) * c.decay_sub[0];
      g1[j] = (g1[j] + gam1[j] * c.dt_ms) * c.decay_sub[1];
      gam0[j] *= c.decay_sub[0];
      gam1[j] *= c.decay_sub[1];
      const double g_tot = c.g_l + g_ex_mid + g_in_mid;
      const double v_inf = (c.gl_el_ie + g_ex_mid * c.e_rev[0] + g_in_mid * c.e_rev[1]) / g_tot;
      v[j] = v_inf + (v[j] - v_inf) * ExpNonPositive(-c.dt_over_c * g_tot);
    }
  }
}

__attribute__((target_clones("arch=x86-64-v4", "avx2", "default"))) void IntegrateExp(
    const SubstepConsts c, int n, double* __restrict v, double* __restrict g0,
    double* __restrict g1, double* __restrict g2) {
  for (int s = 0; s < c.substeps; ++s) {
    for (int j = 0; j < n; ++j) {
      const double g_ex_mid = g0[j] * c.decay_half[0];
      const double g_in_mid = g1[j] * c.decay_half[1];
      const double g_3_mid = g2[j] * c.decay_half[2];
      g0[j] *= c.decay_sub[0];
      g1[j] *= c.decay_sub[1];
      g2[j] *= c.decay_sub[2];
      const double g_tot = c.g_l + g_ex_mid + g_in_mid + g_3_mid;
      const double v_inf =
          (c.gl_el_ie + g_ex_mid * c.e_rev[0] + g_in_mid * c.e_rev[1] + g_3_mid * c.e_rev[2]) /
          g_tot;
      v[j] = v_inf + (v[j] - v_inf) * ExpNonPositive(-c.dt_over_c * g_tot);
    }
  }
}

/// IntegrateExp with g_3 = 0 (same operations for the other terms: adding 0 * E_3 and 0 to
/// g_tot is exact, so both kernels give identical results when g_3 is 0).
__attribute__((target_clones("arch=x86-64-v4", "avx2", "default"))) void IntegrateExp2(
    const SubstepConsts c, int n, double* __restrict v, double* __restrict g0,
    double* __restrict g1) {
  for (int s = 0; s < c.substeps; ++s) {
    for (int j = 0; j < n; ++j) {
      const double g_ex_mid = g0[j] * c.decay_half[0];
      const double g_in_mid = g1[j] * c.decay_half[1];
      g0[j] *= c.decay_sub[0];
      g1[j] *= c.decay_sub[1];
      const double g_tot = c.g_l + g_ex_mid + g_in_mid;
      const double v_inf = (c.gl_el_ie + g_ex_mid * c.e_rev[0] + g_in_mid * c.e_rev[1]) / g_tot;
      v[j] = v_inf + (v[j] - v_inf) * ExpNonPositive(-c.dt_over_c * g_tot);
    }
  }
}

// Classification of one step (docs/model.md §3.5 step 1, quiet-cell rule of quiet_bound_): marks
// the active neurons in `active` (1/0) and gives the quiet ones the exact leak propagator with
// conductances set to 0. Element-wise and branch-free, so it vectorises; identical results in every
// clone.
__attribute__((target_clones("arch=x86-64-v4", "avx2", "default"),
               optimize("fp-contract=off"))) void
ClassifyAlpha(int n, double bound, double tau0, double tau1, double v_inf_leak, double leak,
              double* __restrict v, double* __restrict g0, double* __restrict g1,
              double* __restrict gam0, double* __restrict gam1, uint8_t* __restrict active) {
  for (int i = 0; i < n; ++i) {
    const bool quiet = g0[i] + g1[i] + gam0[i] * tau0 + gam1[i] * tau1 < bound;
    active[i] = quiet ? 0 : 1;
    v[i] = quiet ? v_inf_leak + (v[i] - v_inf_leak) * leak : v[i];
    g0[i] = quiet ? 0.0 : g0[i];
    g1[i] = quiet ? 0.0 : g1[i];
    gam0[i] = quiet ? 0.0 : gam0[i];
    gam1[i] = quiet ? 0.0 : gam1[i];
  }
}

__attribute__((target_clones("arch=x86-64-v4", "avx2", "default"),
               optimize("fp-contract=off"))) void
ClassifyExp(int n, double bound, double v_inf_leak, double leak, double* __restrict v,
            double* __restrict g0, double* __restrict g1, double* __restrict g2,
            uint8_t* __restrict active) {
  for (int i = 0; i < n; ++i) {
    const bool quiet = g0[i] + g1[i] + g2[i] < bound;
    active[i] = quiet ? 0 : 1;
    v[i] = quiet ? v_inf_leak + (v[i] - v_inf_leak) * leak : v[i];
    g0[i] = quiet ? 0.0 : g0[i];
    g1[i] = quiet ? 0.0 : g1[i];
    g2[i] = quiet ? 0.0 : g2[i];
  }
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

// Steps 2-4 of docs/model.md §3.5 in one element-wise pass: input jumps of the exponential models,
// the refractory clamp or the threshold test (fired[i] = 1 for a spike), the alpha jumps, and the
// clearing of the input slots. Per neuron the operations and their order are those of the spec.
struct ThresholdConsts {
  double v_th, v_reset, jump0, jump1;
  int32_t n_ref;
};

__attribute__((target_clones("arch=x86-64-v4", "avx2", "default"),
               optimize("fp-contract=off"))) void
ThresholdAlpha(const ThresholdConsts c, int n, double* __restrict v, int32_t* __restrict ref,
               double* __restrict gam0, double* __restrict gam1, double* __restrict in0,
               double* __restrict in1, uint8_t* __restrict fired) {
  for (int i = 0; i < n; ++i) {
    const int32_t r = ref[i];
    const bool fire = r <= 0 && v[i] >= c.v_th;
    v[i] = (r > 0 || fire) ? c.v_reset : v[i];
    ref[i] = r > 0 ? r - 1 : (fire ? c.n_ref : r);
    fired[i] = fire ? 1 : 0;
    gam0[i] += in0[i] * c.jump0;
    gam1[i] += in1[i] * c.jump1;
    in0[i] = 0.0;
    in1[i] = 0.0;
  }
}

__attribute__((target_clones("arch=x86-64-v4", "avx2", "default"),
               optimize("fp-contract=off"))) void
ThresholdExp(const ThresholdConsts c, int n, double* __restrict v, int32_t* __restrict ref,
             double* __restrict g0, double* __restrict g1, double* __restrict g2,
             double* __restrict in0, double* __restrict in1, double* __restrict in2,
             uint8_t* __restrict fired) {
  for (int i = 0; i < n; ++i) {
    g0[i] += in0[i];
    g1[i] += in1[i];
    g2[i] += in2[i];
    in0[i] = 0.0;
    in1[i] = 0.0;
    in2[i] = 0.0;
    const int32_t r = ref[i];
    const bool fire = r <= 0 && v[i] >= c.v_th;
    v[i] = (r > 0 || fire) ? c.v_reset : v[i];
    ref[i] = r > 0 ? r - 1 : (fire ? c.n_ref : r);
    fired[i] = fire ? 1 : 0;
  }
}

__attribute__((target_clones("arch=x86-64-v4", "avx2", "default"),
               optimize("fp-contract=off"))) void
Gather(int n, const int32_t* __restrict index, const double* __restrict from,
       double* __restrict to) {
  for (int j = 0; j < n; ++j) to[j] = from[index[j]];
}

__attribute__((target_clones("arch=x86-64-v4", "avx2", "default"),
               optimize("fp-contract=off"))) void
Scatter(int n, const int32_t* __restrict index, const double* __restrict from,
        double* __restrict to) {
  for (int j = 0; j < n; ++j) to[index[j]] = from[j];
}

__attribute__((target_clones("arch=x86-64-v4", "avx2", "default"),
               optimize("fp-contract=off"))) bool
AnyNonZero(int n, const double* __restrict x) {
  bool any = false;
  for (int j = 0; j < n; ++j) any |= x[j] != 0.0;
  return any;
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
  uint8_t* const flag = flag_.data();

  // 1. Integrate (k h, (k+1) h] with no input inside the step (docs/model.md §3.5, 3.6). Quiet
  // neurons (see quiet_bound_) take the exact leak propagator; the others are integrated with the
  // sub-step exponential scheme, in place if all are active, else gathered into scratch arrays.
  const double v_inf_leak = p.E_L_mV + p.I_e_pA / p.g_L_nS;
  if (alpha) {
    ClassifyAlpha(n, quiet_bound_, p.tau_ex_ms, p.tau_in_ms, v_inf_leak, leak_decay_step_, v, g0,
                  g1, gam0, gam1, flag);
  } else {
    ClassifyExp(n, quiet_bound_, v_inf_leak, leak_decay_step_, v, g0, g1, g2, flag);
  }
  const int n_active = Compact(n, flag, active_.data());
  const SubstepConsts c{substeps_,
                        dt_sub_ms_,
                        0.5 * dt_sub_ms_,
                        dt_sub_ms_ / p.C_m_pF,
                        p.g_L_nS,
                        p.g_L_nS * p.E_L_mV + p.I_e_pA,
                        {p.E_ex_mV, p.E_in_mV, p.E_3_mV},
                        {decay_sub_[0], decay_sub_[1], decay_sub_[2]},
                        {decay_half_[0], decay_half_[1], decay_half_[2]}};
  double* const field[5] = {v, g0, g1, alpha ? gam0 : g2, alpha ? gam1 : nullptr};
  const int n_fields = alpha ? 5 : 4;
  // Integrates `count` neurons whose fields start at f[0..n_fields).
  auto integrate = [&](double* const* f, int count) {
    if (alpha) {
      IntegrateAlpha(c, count, f[0], f[1], f[2], f[3], f[4]);
    } else if (AnyNonZero(count, f[3])) {
      IntegrateExp(c, count, f[0], f[1], f[2], f[3]);
    } else {
      // The third channel carries no conductance in the default network (IO->PC and PC->VN
      // teaching weights are 0): IntegrateExp2 is IntegrateExp with g_3 = 0 (bit-identical).
      IntegrateExp2(c, count, f[0], f[1], f[2]);
    }
  };
  if (n_active == n) {
    integrate(field, n);
  } else if (n_active > 0) {
    // Gathered into contiguous scratch arrays. (Integrating clusters of active neurons in place
    // was tried: the kernel's results depend in the last bits on a neuron's position in the
    // array, vector body versus remainder, so it changed V although not the raster.)
    double* work[5] = {nullptr, nullptr, nullptr, nullptr, nullptr};
    for (int f = 0; f < n_fields; ++f) {
      work[f] = scratch_[f].data();
      Gather(n_active, active_.data(), field[f], work[f]);
    }
    integrate(work, n_active);
    for (int f = 0; f < n_fields; ++f) Scatter(n_active, active_.data(), work[f], field[f]);
  }

  // 2.-4. Jumps, refractory clamp / threshold test, alpha jumps; the input slots are cleared.
  const ThresholdConsts tc{p.V_th_mV, p.V_reset_mV, alpha_jump_[0], alpha_jump_[1], n_ref_steps_};
  int32_t* const ref = ref_steps_left_.data();
  if (alpha) {
    ThresholdAlpha(tc, n, v, ref, gam0, gam1, in0, in1, flag);
  } else {
    ThresholdExp(tc, n, v, ref, g0, g1, g2, in0, in1, in2, flag);
  }
  out.count = Compact(n, flag, out.index.data());
  std::fill_n(out.multiplicity.data(), out.count, uint16_t{1});
}

}  // namespace vorloop::brain
