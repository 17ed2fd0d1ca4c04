#include "transfer_functions/vor_tfs.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <sstream>
#include <string>

namespace vorloop::tf {

namespace {

// Cross-field checks report through the node the values came from (file:line:key), or, for
// structs built in code, through the struct and field name.
[[noreturn]] void FailParam(const ConfigNode* where, std::string_view struct_name,
                            std::string_view key, double value, std::string_view expected) {
  std::ostringstream msg;
  msg << "value " << value << " is invalid: expected " << expected;
  if (where != nullptr && where->Has(key)) where->Fail(key, msg.str());
  // A default that conflicts with a configured value: report at the mapping, naming the field.
  if (where != nullptr) where->Fail({}, "field '" + std::string(key) + "' (default) " + msg.str());
  throw ConfigError(std::string(struct_name) + "." + std::string(key) + ": " + msg.str());
}

void RequirePositive(const ConfigNode* where, std::string_view struct_name, std::string_view key,
                     double value) {
  if (!(value > 0.0) || !std::isfinite(value))
    FailParam(where, struct_name, key, value, "a finite number > 0");
}

void RequireFinite(const ConfigNode* where, std::string_view struct_name, std::string_view key,
                   double value) {
  if (!std::isfinite(value)) FailParam(where, struct_name, key, value, "a finite number");
}

// Reported at whichever of the two keys the config sets (rate_max_hz preferred).
void RequireRateRange(const ConfigNode* where, std::string_view struct_name, double rate_min_hz,
                      double rate_max_hz) {
  if (rate_max_hz >= rate_min_hz) return;
  std::ostringstream msg;
  msg << "rate_max_hz (" << rate_max_hz << ") must be >= rate_min_hz (" << rate_min_hz << ")";
  if (where != nullptr) {
    if (where->Has("rate_max_hz") || !where->Has("rate_min_hz"))
      where->Fail("rate_max_hz", msg.str());
    where->Fail("rate_min_hz", msg.str());
  }
  throw ConfigError(std::string(struct_name) + ": " + msg.str());
}

// Read ranges: wide enough for sensitivity studies, narrow enough to catch unit mistakes
// (e.g. degrees for radians) and sign errors.
constexpr double kMaxAngle_rad = 2.0 * std::numbers::pi;
constexpr double kPiLo = 3.0;  // truncated pi parameters must still be "pi"
constexpr double kPiHi = 3.2;
constexpr double kMaxRate_hz = 10000.0;

}  // namespace

// ---------------------------------------------------------------------------------------------
// 6.1 Head twist

void HeadTwistParams::Validate(const ConfigNode* where) const {
  constexpr std::string_view kName = "HeadTwistParams";
  RequireFinite(where, kName, "amplitude_rad", amplitude_rad);
  RequireFinite(where, kName, "frequency_hz", frequency_hz);
  RequirePositive(where, kName, "pi_amplitude", pi_amplitude);
  RequireFinite(where, kName, "correction_gain", correction_gain);
}

double DesiredHeadVelocity(double t_s, const HeadTwistParams& p) {
  return -std::cos(2.0 * std::numbers::pi * p.frequency_hz * t_s) * p.amplitude_rad * 2.0 *
         p.pi_amplitude * p.frequency_hz;
}

double DesiredHeadPosition(double t_s, const HeadTwistParams& p) {
  return -std::sin(2.0 * std::numbers::pi * p.frequency_hz * t_s) * p.amplitude_rad;
}

double HeadTwistCommand(double t_s, double p_h_rad, const HeadTwistParams& p) {
  const double v_d = DesiredHeadVelocity(t_s, p);
  const double p_d = DesiredHeadPosition(t_s, p);
  // The code's two branches (v_d = 0 takes the second); together: v_d + g |v_d| (p_d - p_h).
  if (v_d > 0.0) return v_d * (1.0 + p.correction_gain * (p_d - p_h_rad));
  return v_d * (1.0 - p.correction_gain * (p_d - p_h_rad));
}

// ---------------------------------------------------------------------------------------------
// 6.2 Sensory activity

void MfParams::Validate(const ConfigNode* where) const {
  constexpr std::string_view kName = "MfParams";
  RequirePositive(where, kName, "position_range_rad", position_range_rad);
  RequirePositive(where, kName, "velocity_amplitude_rad", velocity_amplitude_rad);
  RequirePositive(where, kName, "pi_velocity", pi_velocity);
  RequireFinite(where, kName, "centre_spacing", centre_spacing);
  RequireFinite(where, kName, "centre_offset", centre_offset);
  RequirePositive(where, kName, "sigma", sigma);
  RequireFinite(where, kName, "rate_min_hz", rate_min_hz);
  RequireFinite(where, kName, "rate_max_hz", rate_max_hz);
  RequireRateRange(where, kName, rate_min_hz, rate_max_hz);
}

double MfPositionInput(double p_h_rad, const MfParams& p) {
  return std::clamp((p_h_rad + p.position_range_rad) / (2.0 * p.position_range_rad), 0.0, 1.0);
}

double MfVelocityInput(double v_h_rad_s, const MfParams& p) {
  // (v_h + 0.8*2*3.14) / (1.6*2*3.14): the code normalises by the stimulus amplitude with pi
  // = 3.14.
  const double half_range_rad_s = p.velocity_amplitude_rad * 2.0 * p.pi_velocity;
  return std::clamp((v_h_rad_s + half_range_rad_s) / (2.0 * half_range_rad_s), 0.0, 1.0);
}

void MfRates(double p_h_rad, double v_h_rad_s, const MfParams& p,
             std::span<double, kNumMf> rates_hz) {
  const double x_p = MfPositionInput(p_h_rad, p);
  const double x_v = MfVelocityInput(v_h_rad_s, p);
  const double two_sigma_sq = 2.0 * p.sigma * p.sigma;
  const double span_hz = p.rate_max_hz - p.rate_min_hz;
  for (int i = 0; i < kNumMfPerModality; ++i) {
    const double mu_i = i * p.centre_spacing + p.centre_offset;
    const double d_p = x_p - mu_i;
    const double d_v = x_v - mu_i;
    rates_hz[i] = p.rate_min_hz + span_hz * std::exp(-(d_p * d_p) / two_sigma_sq);
    rates_hz[kNumMfPerModality + i] =
        p.rate_min_hz + span_hz * std::exp(-(d_v * d_v) / two_sigma_sq);
  }
}

// ---------------------------------------------------------------------------------------------
// 6.3 Error activity

void CfParams::Validate(const ConfigNode* where) const {
  constexpr std::string_view kName = "CfParams";
  RequireFinite(where, kName, "k_p", k_p);
  RequireFinite(where, kName, "k_d", k_d);
  RequireFinite(where, kName, "position_weight", position_weight);
  RequireFinite(where, kName, "velocity_weight", velocity_weight);
  RequirePositive(where, kName, "pi_velocity", pi_velocity);
  RequirePositive(where, kName, "normaliser", normaliser);
  RequireFinite(where, kName, "rate_min_hz", rate_min_hz);
  RequireFinite(where, kName, "rate_max_hz", rate_max_hz);
  RequireRateRange(where, kName, rate_min_hz, rate_max_hz);
}

double GazeError(double p_h_rad, double p_e_rad, double v_h_rad_s, double v_e_rad_s,
                 const CfParams& p) {
  const double gaze_rad = p_h_rad + p_e_rad;
  const double gaze_rad_s = v_h_rad_s + v_e_rad_s;
  return (p.position_weight * p.k_p * gaze_rad +
          p.velocity_weight * p.k_d * gaze_rad_s / (2.0 * p.pi_velocity)) /
         p.normaliser;
}

double CfActiveGroupRate(int i, double e, const CfParams& p) {
  constexpr double kN = kNumCfPerGroup;
  const double upper = kN * std::abs(e);  // L: first cell at r_min
  const double lower = upper - kN;        // U: cells below it saturate at r_max
  if (i < lower) return p.rate_max_hz;
  if (i < upper)
    return p.rate_max_hz - (p.rate_max_hz - p.rate_min_hz) * (i - lower) / (upper - lower);
  return p.rate_min_hz;
}

void CfRatesFromError(double e, const CfParams& p, std::span<double, kNumCf> rates_hz) {
  // e >= 0 (gaze rotated positive, eye must move negative) drives the antagonist micro-complex.
  const int active_first = e >= 0.0 ? kNumCfPerGroup : 0;
  const int quiet_first = e >= 0.0 ? 0 : kNumCfPerGroup;
  for (int i = 0; i < kNumCfPerGroup; ++i) {
    rates_hz[active_first + i] = CfActiveGroupRate(i, e, p);
    rates_hz[quiet_first + i] = p.rate_min_hz;
  }
}

void CfRates(double p_h_rad, double p_e_rad, double v_h_rad_s, double v_e_rad_s, const CfParams& p,
             std::span<double, kNumCf> rates_hz) {
  CfRatesFromError(GazeError(p_h_rad, p_e_rad, v_h_rad_s, v_e_rad_s, p), p, rates_hz);
}

// ---------------------------------------------------------------------------------------------
// 6.4 Eye twist

void EyeParams::Validate(const ConfigNode* where) const {
  constexpr std::string_view kName = "EyeParams";
  RequirePositive(where, kName, "normaliser_cells", normaliser_cells);
  RequirePositive(where, kName, "normaliser_rate_hz", normaliser_rate_hz);
  RequireFinite(where, kName, "amplitude_rad", amplitude_rad);
  RequirePositive(where, kName, "pi_gain", pi_gain);
  RequireFinite(where, kName, "gain_factor", gain_factor);
  RequirePositive(where, kName, "clip_threshold_factor", clip_threshold_factor);
  RequirePositive(where, kName, "clip_value_factor", clip_value_factor);
  RequirePositive(where, kName, "clip_margin", clip_margin);
}

double EyeParams::Gain() const {
  return 1.0 / (normaliser_cells * normaliser_rate_hz) * amplitude_rad * 2.0 * pi_gain *
         gain_factor;
}

double EyeParams::ClipThreshold_rad_s() const {
  return amplitude_rad * 2.0 * pi_gain * clip_threshold_factor * clip_margin;
}

double EyeParams::ClipValue_rad_s() const {
  return amplitude_rad * 2.0 * pi_gain * clip_value_factor * clip_margin;
}

double EyeCommand(double r_ag, double r_an, const EyeParams& p) {
  // Evaluated in the code's order: (r_ag - r_an) / (100*85) * 0.8 * 2 * 3.141592 * 1.55.
  const double w_rad_s = (r_ag - r_an) / (p.normaliser_cells * p.normaliser_rate_hz) *
                         p.amplitude_rad * 2.0 * p.pi_gain * p.gain_factor;
  if (std::abs(w_rad_s) > p.ClipThreshold_rad_s())
    return std::copysign(p.ClipValue_rad_s(), w_rad_s);
  return w_rad_s;
}

// ---------------------------------------------------------------------------------------------
// Configuration

HeadTwistParams ReadHeadTwistParams(const ConfigNode& node) {
  HeadTwistParams p;
  node.Read("amplitude_rad", &p.amplitude_rad, 0.0, kMaxAngle_rad);
  node.Read("frequency_hz", &p.frequency_hz, 0.0, 100.0);
  node.Read("pi_amplitude", &p.pi_amplitude, kPiLo, kPiHi);
  node.Read("correction_gain", &p.correction_gain, 0.0, 1000.0);
  node.RequireAllKeysUsed();
  p.Validate(&node);
  return p;
}

MfParams ReadMfParams(const ConfigNode& node) {
  MfParams p;
  node.Read("position_range_rad", &p.position_range_rad, 1e-6, kMaxAngle_rad);
  node.Read("velocity_amplitude_rad", &p.velocity_amplitude_rad, 1e-6, kMaxAngle_rad);
  node.Read("pi_velocity", &p.pi_velocity, kPiLo, kPiHi);
  node.Read("centre_spacing", &p.centre_spacing, 0.0, 1.0);
  node.Read("centre_offset", &p.centre_offset, -1.0, 1.0);
  node.Read("sigma", &p.sigma, 1e-9, 10.0);
  node.Read("rate_min_hz", &p.rate_min_hz, 0.0, kMaxRate_hz);
  node.Read("rate_max_hz", &p.rate_max_hz, 0.0, kMaxRate_hz);
  node.RequireAllKeysUsed();
  p.Validate(&node);
  return p;
}

CfParams ReadCfParams(const ConfigNode& node) {
  CfParams p;
  node.Read("k_p", &p.k_p, 0.0, 1e6);
  node.Read("k_d", &p.k_d, 0.0, 1e6);
  node.Read("position_weight", &p.position_weight, 0.0, 1e6);
  node.Read("velocity_weight", &p.velocity_weight, 0.0, 1e6);
  node.Read("pi_velocity", &p.pi_velocity, kPiLo, kPiHi);
  node.Read("normaliser", &p.normaliser, 1e-9, 1e6);
  node.Read("rate_min_hz", &p.rate_min_hz, 0.0, kMaxRate_hz);
  node.Read("rate_max_hz", &p.rate_max_hz, 0.0, kMaxRate_hz);
  node.RequireAllKeysUsed();
  p.Validate(&node);
  return p;
}

EyeParams ReadEyeParams(const ConfigNode& node) {
  EyeParams p;
  node.Read("normaliser_cells", &p.normaliser_cells, 1e-9, 1e9);
  node.Read("normaliser_rate_hz", &p.normaliser_rate_hz, 1e-9, kMaxRate_hz);
  node.Read("amplitude_rad", &p.amplitude_rad, 0.0, kMaxAngle_rad);
  node.Read("pi_gain", &p.pi_gain, kPiLo, kPiHi);
  node.Read("gain_factor", &p.gain_factor, -100.0, 100.0);
  node.Read("clip_threshold_factor", &p.clip_threshold_factor, 1e-9, 100.0);
  node.Read("clip_value_factor", &p.clip_value_factor, 1e-9, 100.0);
  node.Read("clip_margin", &p.clip_margin, 1e-9, 100.0);
  node.RequireAllKeysUsed();
  p.Validate(&node);
  return p;
}

VorTfParams ReadVorTfParams(const ConfigNode& node) {
  VorTfParams p;
  if (node.Has("head_twist")) p.head_twist = ReadHeadTwistParams(node.Child("head_twist"));
  if (node.Has("sensory")) p.sensory = ReadMfParams(node.Child("sensory"));
  if (node.Has("error")) p.error = ReadCfParams(node.Child("error"));
  if (node.Has("eye")) p.eye = ReadEyeParams(node.Child("eye"));
  node.RequireAllKeysUsed({"head_twist", "sensory", "error", "eye"});
  return p;
}

}  // namespace vorloop::tf
