// Neuron models of the cerebellum (docs/model.md §3): parrots and three conductance-based LIF
// models.
//
// Time is integer steps of h (ms). Step k is the interval (k h, (k+1) h]; a spike emitted in step k
// has tick k+1 (time (k+1) h). State is SoA per population; every member is a plain vector or
// scalar so that the full state can be serialised (Population::SaveState / ReadState /
// CommitState).
//
// Threads: a population is used by one thread at a time. Evolve() is the hot path: it allocates,
// locks and throws nothing.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

namespace vorloop::state {
class StateWriter;
class StateReader;
}  // namespace vorloop::state

namespace vorloop::brain {

/// Which NEST model a population reproduces.
enum class NeuronModel {
  kParrot,         ///< parrot_neuron: re-emits its input count as one event with multiplicity
  kIafCondAlpha,   ///< iaf_cond_alpha (GrC, GoC): alpha conductances, channels ex / in
  kIafCondExpCs,   ///< iaf_cond_exp_cs (PC): exponential conductances ex / in / cs
  kIafCondExpCos,  ///< iaf_cond_exp_cos (VN): exponential conductances ex / in / ts
};

/// Parses "parrot", "iaf_cond_alpha", "iaf_cond_exp_cs", "iaf_cond_exp_cos".
bool ParseNeuronModel(const std::string& name, NeuronModel* model);
const char* NeuronModelName(NeuronModel model);
inline bool IsLif(NeuronModel m) { return m != NeuronModel::kParrot; }
inline bool IsAlpha(NeuronModel m) { return m == NeuronModel::kIafCondAlpha; }

/// Receptor channel of a synaptic event. kThird is the complex-spike port of iaf_cond_exp_cs and
/// the teaching port of iaf_cond_exp_cos (port 3); the alpha model has no third channel.
enum class Channel : int { kEx = 0, kIn = 1, kThird = 2 };
inline constexpr int kNumChannels = 3;

/// Parameters of the three LIF models in NEST units (docs/model.md §3.2-3.4, Appendix A).
/// | name        | unit | meaning                                        |
/// | C_m_pF      | pF   | membrane capacitance                           |
/// | g_L_nS      | nS   | leak conductance                               |
/// | E_L_mV      | mV   | leak reversal potential                        |
/// | V_th_mV     | mV   | threshold (tested at grid points only)         |
/// | V_reset_mV  | mV   | reset and refractory clamp value               |
/// | t_ref_ms    | ms   | refractory time, n_ref = round(t_ref / h) steps |
/// | I_e_pA      | pA   | constant input current                         |
/// | E_x_mV      | mV   | reversal potential of channel x (ex, in, 3)    |
/// | tau_x_ms    | ms   | synaptic time constant of channel x            |
/// | V_init_mV   | mV   | initial membrane potential                     |
struct LifParams {
  double C_m_pF{2.0};
  double g_L_nS{0.02};
  double E_L_mV{-70.0};
  double V_th_mV{-40.0};
  double V_reset_mV{-70.0};
  double t_ref_ms{1.0};
  double I_e_pA{0.0};
  double E_ex_mV{0.0};
  double E_in_mV{-75.0};
  double E_3_mV{0.0};
  double tau_ex_ms{0.5};
  double tau_in_ms{2.0};
  double tau_3_ms{0.85};
  double V_init_mV{-65.0};
  /// Returns "" if valid, else a message naming the offending field and value.
  std::string Validate() const;
};

/// Defaults of a model (docs/model.md §3.2–§3.4): GrC/GoC values (V(0) = -65 mV) for
/// iaf_cond_alpha, the PC values for iaf_cond_exp_cs, the VN values for iaf_cond_exp_cos.
LifParams DefaultLifParams(NeuronModel model);

/// Spikes of one population in one step: local indices and multiplicities, preallocated to the
/// population size.
struct StepSpikes {
  std::vector<int32_t> index;
  std::vector<uint16_t> multiplicity;
  int count{0};
  void Reserve(int n) {
    index.assign(static_cast<size_t>(n), 0);
    multiplicity.assign(static_cast<size_t>(n), 0);
    count = 0;
  }
  void Push(int32_t i, uint16_t m) {
    index[static_cast<size_t>(count)] = i;
    multiplicity[static_cast<size_t>(count)] = m;
    ++count;
  }
};

/// Input ring buffer of one population: `slots` (a power of two) x size values per channel.
/// Events for step k are accumulated in slot k mod slots, read in step k and then cleared.
/// Amounts are sum of n*w (nS) for conductance channels and event counts for parrots.
struct InputRing {
  int slots{0};
  int size{0};
  int channels{0};
  std::vector<double> value;  // [channel][slot][neuron]
  void Init(int n_slots, int n_neurons, int n_channels);
  double* Slot(int channel, int64_t step) {
    const int s = static_cast<int>(step & (slots - 1));
    return value.data() + (static_cast<size_t>(channel) * slots + s) * size;
  }
};

/// Per-population constants of the membrane scheme (docs/model.md §3.6, "In vorloop"; built by
/// Population::BuildUscTables). Shape p of a sub-step of length dt_ms, scaled to its coefficient:
/// integral = k int_0^dt shape, end / slope = k shape(dt) / k shape'(dt), the _e variants times the
/// shape's reversal potential, moment[q][p] = k_q k_p E_p int_0^dt (int_s^dt shape_q) shape_p(s)
/// ds.
struct UscTables {
  static constexpr int kMaxShapes = 5;  ///< leak + 2 x 2 (alpha) or leak + 3 (exponential)
  static constexpr int kSeriesTerms = 10;
  int substeps{1};
  double dt_ms{0.5};
  double decay[kNumChannels]{};  ///< exp(-dt / tau_x)
  double integral[kMaxShapes]{}, integral_e[kMaxShapes]{};
  double end[kMaxShapes]{}, end_e[kMaxShapes]{};
  double slope[kMaxShapes]{}, slope_e[kMaxShapes]{};
  double moment[kMaxShapes][kMaxShapes]{};
  double series2[kSeriesTerms]{}, series3[kSeriesTerms]{};  ///< 1 / (n! (n + 3)), 1 / (n! (n + 4))
};

/// One population of any model. For parrots only the input ring (channel 0 = event count) is used.
class Population {
 public:
  /// `h_ms` grid step, `substeps` membrane sub-steps per grid step (docs/model.md §3.6, "In
  /// vorloop": 1 in the default network),
  /// `ring_slots` >= largest incoming delay + 1 (rounded up to a power of two inside).
  Population(std::string name, NeuronModel model, int size, const LifParams& params, double h_ms,
             int substeps, int ring_slots);

  /// Advances step k (docs/model.md §3.5) and appends the spikes of this step to `out` (cleared
  /// first).
  void Evolve(int64_t step, StepSpikes& out);

  /// Resets the state to the initial conditions (docs/model.md §3.2-3.4) and clears the input ring.
  void Reset();

  /// The mutable state between two steps: membrane potentials, conductances (and the alpha
  /// model's gamma terms), refractory counters and the input ring's values. Everything else of a
  /// Population is model (name, parameters, sizes, derived propagators) or per-step scratch.
  struct State {
    std::vector<double> v_mV;
    std::vector<double> g_nS[kNumChannels];
    std::vector<double> gamma_nS_per_ms[2];
    std::vector<int32_t> ref_steps_left;
    std::vector<double> input;  ///< InputRing::value, [channel][slot][neuron]
  };
  /// Writes the state under the fields "pop.<name>.*".
  void SaveState(state::StateWriter& w) const;
  /// Reads and checks a state written by SaveState of a population of the same name, model and
  /// size (throws state::StateError naming the field otherwise); changes nothing.
  State ReadState(state::StateReader& r) const;
  /// Installs a state returned by ReadState of this population (sizes as checked there).
  void CommitState(State&& s) noexcept;

  const std::string& name() const { return name_; }
  NeuronModel model() const { return model_; }
  int size() const { return size_; }
  const LifParams& params() const { return params_; }
  InputRing& input() { return input_; }
  const InputRing& input() const { return input_; }
  std::span<const double> v_mV() const { return v_mV_; }
  std::span<const double> g_nS(Channel c) const { return g_nS_[static_cast<int>(c)]; }

 private:
  void EvolveParrot(int64_t step, StepSpikes& out);
  void EvolveLif(int64_t step, StepSpikes& out);
  /// Sets active_flag_ from the state by the quiet-cell rule (after Reset and CommitState; the
  /// step loop keeps it up to date itself).
  void UpdateActiveFlags();
  void BuildUscTables();

  std::string name_;
  NeuronModel model_;
  int size_;
  LifParams params_;

  // Model: the values above and the derived values below (set only in the constructor).
  double h_ms_;
  int substeps_;
  double dt_sub_ms_;
  int n_ref_steps_;
  UscTables usc_;                    // membrane scheme constants
  double alpha_jump_[kNumChannels];  // e / tau_x (alpha: gamma jump per nS of weight)
  double leak_decay_step_;           // exp(-h g_L / C_m)
  double quiet_bound_;               // see EvolveLif

  // State (SoA; see State): what SaveState writes.
  std::vector<double> v_mV_;
  std::vector<double> g_nS_[kNumChannels];
  std::vector<double> gamma_nS_per_ms_[2];  // alpha model only: d g / dt driving terms
  std::vector<int32_t> ref_steps_left_;
  InputRing input_;  // slots, size, channels: model; value: state
  // Per-step scratch (no state between steps): spike flags.
  std::vector<uint8_t> fired_flag_;
  // Derived from the state (not saved; recomputed by UpdateActiveFlags): per neuron, bit 0 set if
  // it is active in the next step by the quiet-cell rule, written at the end of each step (values
  // in neurons.cpp: kActive, kQuiet, kQuietZero).
  std::vector<uint8_t> active_flag_;
};

}  // namespace vorloop::brain
