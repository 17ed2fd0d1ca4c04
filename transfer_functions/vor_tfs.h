// The four transfer functions of the rotatory VOR experiment (docs/model.md §6), as pure functions.
//
// Every function here is deterministic, allocation-free, lock-free and does not throw: they are
// called once per 10 ms cycle by the TF plugins (and may be called directly by tests and tools).
// Parameter structs hold the constants of docs/model.md §6.x / Appendix A; their defaults are the
// spec defaults, including the truncated constants 3.141592 and 3.14 of the original code
// (docs/model.md §0.3, Q19), which are kept as separate parameters so that they are never replaced
// by an exact pi.
//
// Units: robot side in rad, rad/s and s; rates in Hz. Frames: joint coordinates of `neck_yaw`
// (p_h, v_h) and of the virtual joint `eye_version` (p_e, v_e), positive counter-clockwise seen
// from above (docs/model.md §7.1).
#pragma once

#include <span>

#include "common/config.h"

namespace vorloop::tf {

/// Number of mossy fibres: 50 position fields (local 0..49) then 50 velocity fields (50..99).
inline constexpr int kNumMf = 100;
inline constexpr int kNumMfPerModality = 50;
/// Number of climbing fibres: agonist group (local 0..99) then antagonist group (100..199).
inline constexpr int kNumCf = 200;
inline constexpr int kNumCfPerGroup = 100;

// ---------------------------------------------------------------------------------------------
// 6.1 Head twist

/// Parameters of the sinusoidal neck_yaw velocity command (docs/model.md §6.1).
struct HeadTwistParams {
  double amplitude_rad{0.8};      ///< A = MAX_AMPLITUDE * RELATIVE_AMPLITUDE = 0.8 * 1.0
  double frequency_hz{1.0};       ///< stimulus frequency f
  double pi_amplitude{3.141592};  ///< truncated pi of the velocity amplitude factor (code value)
  double correction_gain{2.0};    ///< gain of the multiplicative position correction
  /// Throws ConfigError naming `where` if a value is out of its domain.
  void Validate(const ConfigNode* where = nullptr) const;
};

/// Desired head velocity v_d(t) = -cos(2 pi f t) * A * 2 * pi_amplitude * f, in rad/s.
/// The cos argument uses the exact pi; the amplitude uses the truncated pi_amplitude (docs/model.md
/// §6.1). For f = 1 Hz this is exactly the spec formula (the original code has no f in the
/// amplitude, it is there so that other frequencies keep the velocity the derivative of the
/// position).
double DesiredHeadVelocity(double t_s, const HeadTwistParams& p);
/// Desired head position p_d(t) = -sin(2 pi f t) * A, in rad.
double DesiredHeadPosition(double t_s, const HeadTwistParams& p);

/// Velocity target of neck_yaw, rad/s (docs/model.md §6.1):
///   v_d > 0: w = v_d (1 + g (p_d - p_h)),  else (including v_d = 0): w = v_d (1 - g (p_d - p_h)).
/// `t_s` is the start of the just-finished cycle (docs/model.md §1.2), `p_h_rad` the sensed
/// neck_yaw angle.
double HeadTwistCommand(double t_s, double p_h_rad, const HeadTwistParams& p);

// ---------------------------------------------------------------------------------------------
// 6.2 Sensory activity (mossy fibres)

/// Parameters of the Gaussian receptive fields of the 100 MF (docs/model.md §6.2).
struct MfParams {
  double position_range_rad{0.8};      ///< x_p = clip((p_h + range) / (2 range), 0, 1)
  double velocity_amplitude_rad{0.8};  ///< velocity range = amplitude * 2 * pi_velocity
  double pi_velocity{3.14};            ///< truncated pi of the velocity normalisation (code value)
  double centre_spacing{0.02};         ///< mu_i = i * spacing + offset (= i/50 + 0.01)
  double centre_offset{0.01};
  double sigma{0.02};  ///< field width in normalised units
  double rate_min_hz{0.0};
  double rate_max_hz{600.0};
  void Validate(const ConfigNode* where = nullptr) const;
};

/// Normalised head position x_p in [0, 1].
double MfPositionInput(double p_h_rad, const MfParams& p);
/// Normalised head velocity x_v in [0, 1].
double MfVelocityInput(double v_h_rad_s, const MfParams& p);

/// Writes the 100 MF Poisson rates (Hz): rates[i] for MF_pos i from x_p, rates[50 + i] for
/// MF_vel i from x_v, rate = r_min + (r_max - r_min) exp(-(x - mu_i)^2 / (2 sigma^2)).
void MfRates(double p_h_rad, double v_h_rad_s, const MfParams& p,
             std::span<double, kNumMf> rates_hz);

// ---------------------------------------------------------------------------------------------
// 6.3 Error activity (climbing fibres)

/// Parameters of the gaze-error encoding by the 200 CF (docs/model.md §6.3).
struct CfParams {
  double k_p{15.0};
  double k_d{15.0};
  double position_weight{0.1};
  double velocity_weight{0.9};
  double pi_velocity{3.141592};  ///< truncated pi dividing the velocity term (code value)
  double normaliser{0.8};        ///< MAX_AMPLITUDE
  double rate_min_hz{1.0};
  double rate_max_hz{25.0};
  void Validate(const ConfigNode* where = nullptr) const;
};

/// Dimensionless gaze error
///   e = [w_p k_p (p_h + p_e) + w_d k_d (v_h + v_e) / (2 pi_velocity)] / normaliser
/// (= 1.875 (p_h + p_e) + 2.685740 (v_h + v_e) with the defaults). Zero for a perfect VOR.
double GazeError(double p_h_rad, double p_e_rad, double v_h_rad_s, double v_e_rad_s,
                 const CfParams& p);

/// Rate of cell i (0..99) of the active group for error e, Hz (the code's piecewise form):
/// L = 100 |e|, U = L - 100; i < U: r_max; U <= i < L: r_max - (r_max - r_min)(i - U)/(L - U);
/// otherwise r_min.
double CfActiveGroupRate(int i, double e, const CfParams& p);

/// Writes the 200 CF Poisson rates (Hz). e >= 0: the antagonist group (100 + i) carries the
/// profile and the agonist group is at r_min; e < 0: the agonist group (i) carries it.
void CfRates(double p_h_rad, double p_e_rad, double v_h_rad_s, double v_e_rad_s, const CfParams& p,
             std::span<double, kNumCf> rates_hz);
/// Same, from a precomputed error e.
void CfRatesFromError(double e, const CfParams& p, std::span<double, kNumCf> rates_hz);

// ---------------------------------------------------------------------------------------------
// 6.4 Eye twist

/// Parameters of the eye_version velocity command (docs/model.md §6.4). The read-out device that
/// turns VN spikes into r_ag, r_an (tau_rise, tau_fall, C, weight, k_rate) belongs to the brain
/// server.
struct EyeParams {
  double normaliser_cells{100.0};   ///< the 100 of 1/(100*85)
  double normaliser_rate_hz{85.0};  ///< the 85 of 1/(100*85)
  double amplitude_rad{0.8};
  double pi_gain{3.141592};  ///< truncated pi of the gain (code value)
  double gain_factor{1.55};
  double clip_threshold_factor{1.55};  ///< the threshold uses 1.55 ...
  /// ... the replacement value 1.5 (reproduced, docs/model.md §9 Q18)
  double clip_value_factor{1.5};
  double clip_margin{1.2};
  void Validate(const ConfigNode* where = nullptr) const;
  /// (1 / (cells * rate)) * A * 2 * pi * gain_factor = 9.166057e-4 rad/s per read-out unit.
  double Gain() const;
  /// A * 2 * pi * clip_threshold_factor * margin = 9.349378 rad/s.
  double ClipThreshold_rad_s() const;
  /// A * 2 * pi * clip_value_factor * margin = 9.047785 rad/s.
  double ClipValue_rad_s() const;
};

/// Velocity target of eye_version, rad/s: w = (r_ag - r_an) / (100*85) * 0.8 * 2 * 3.141592 * 1.55;
/// if |w| > threshold then w = sign(w) * clip value. r_ag, r_an: VN_agonist / VN_antagonist
/// population read-outs (numerically mV, docs/model.md §6.4) sampled at the end of the brain
/// window.
double EyeCommand(double r_ag, double r_an, const EyeParams& p);

// ---------------------------------------------------------------------------------------------
// Configuration

/// Readers for one YAML mapping each. Every key is optional (absent = default), each value is
/// range-checked, unknown keys are rejected, and errors name file:line and the key
/// (vorloop::ConfigError). Keys are the member names above (e.g. `amplitude_rad`, `rate_max_hz`).
HeadTwistParams ReadHeadTwistParams(const ConfigNode& node);
MfParams ReadMfParams(const ConfigNode& node);
CfParams ReadCfParams(const ConfigNode& node);
EyeParams ReadEyeParams(const ConfigNode& node);

/// All four parameter sets, from a mapping with the optional children `head_twist`, `sensory`,
/// `error`, `eye`.
struct VorTfParams {
  HeadTwistParams head_twist;
  MfParams sensory;
  CfParams error;
  EyeParams eye;
};
VorTfParams ReadVorTfParams(const ConfigNode& node);

}  // namespace vorloop::tf
