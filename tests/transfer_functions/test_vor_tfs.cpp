// Transfer-function math against the formulas of docs/model.md §6 and the protocol of Appendix B.3.
#include <array>
#include <cmath>
#include <numbers>
#include <numeric>
#include <string>

#include <gtest/gtest.h>

#include "transfer_functions/vor_tfs.h"

namespace {

using vorloop::ConfigError;
using vorloop::ConfigNode;
using namespace vorloop::tf;

// ---------------------------------------------------------------- 6.1 head twist

TEST(HeadTwist, StartsAtMaximumNegativeVelocityWithTruncatedPi) {
  const HeadTwistParams p;
  EXPECT_NEAR(HeadTwistCommand(0.0, 0.0, p), -5.0265472, 1e-12);
  // The amplitude uses 3.141592, not pi: 0.8 * 2 * pi would be -5.02654825.
  EXPECT_GT(std::abs(HeadTwistCommand(0.0, 0.0, p) + 0.8 * 2.0 * std::numbers::pi), 1e-6);
  EXPECT_NEAR(DesiredHeadPosition(0.0, p), 0.0, 1e-15);
}

TEST(HeadTwist, DesiredTrajectoryIsOneHertzSinusoid) {
  const HeadTwistParams p;
  EXPECT_NEAR(DesiredHeadPosition(0.25, p), -0.8, 1e-12);
  EXPECT_NEAR(DesiredHeadPosition(0.75, p), 0.8, 1e-12);
  EXPECT_NEAR(DesiredHeadVelocity(0.5, p), 5.0265472, 1e-12);
  EXPECT_NEAR(DesiredHeadVelocity(1.0, p), -5.0265472, 1e-12);
}

TEST(HeadTwist, PositionCorrectionSpeedsUpALaggingHead) {
  const HeadTwistParams p;
  // t = 0: moving negative, desired position 0. A head at +0.1 rad lags: command 1.2 * v_d.
  EXPECT_NEAR(HeadTwistCommand(0.0, 0.1, p), -5.0265472 * 1.2, 1e-9);
  // A head at -0.1 rad leads: slowed to 0.8 * v_d.
  EXPECT_NEAR(HeadTwistCommand(0.0, -0.1, p), -5.0265472 * 0.8, 1e-9);
  // t = 0.5 s: moving positive (first branch). A head at -0.1 rad lags: 1.2 * v_d.
  EXPECT_NEAR(HeadTwistCommand(0.5, -0.1, p), 5.0265472 * 1.2, 1e-9);
  EXPECT_NEAR(HeadTwistCommand(0.5, 0.1, p), 5.0265472 * 0.8, 1e-9);
}

TEST(HeadTwist, BothBranchesEqualTheAbsoluteValueForm) {
  const HeadTwistParams p;
  for (int k = 0; k < 100; ++k) {
    const double t_s = 0.01 * k;
    for (double p_h : {-0.5, -0.05, 0.0, 0.2, 0.7}) {
      const double v_d = DesiredHeadVelocity(t_s, p);
      const double expected = v_d + 2.0 * std::abs(v_d) * (DesiredHeadPosition(t_s, p) - p_h);
      EXPECT_NEAR(HeadTwistCommand(t_s, p_h, p), expected, 1e-12) << "t=" << t_s << " p_h=" << p_h;
    }
  }
}

TEST(HeadTwist, ZeroDesiredVelocityGivesZeroCommand) {
  HeadTwistParams p;
  p.frequency_hz = 0.0;  // v_d = 0 exactly: the second branch, whose result is 0
  EXPECT_EQ(HeadTwistCommand(0.3, 0.4, p), 0.0);
}

// ---------------------------------------------------------------- 6.2 mossy fibres

TEST(MfRates, RestingHeadActivatesTheMiddleFieldsAt529Hz) {  // Appendix B.3
  std::array<double, kNumMf> r{};
  MfRates(0.0, 0.0, MfParams{}, r);
  const double expected = 600.0 * std::exp(-0.125);  // (0.5 - 0.49)^2 / (2 * 0.02^2) = 0.125
  for (int i : {24, 25, 74, 75}) {
    EXPECT_NEAR(r[i], expected, 1e-9) << "MF " << i;
    EXPECT_NEAR(r[i], 529.5, 0.01) << "MF " << i;
  }
  EXPECT_NEAR(r[23], 600.0 * std::exp(-1.125), 1e-9);
  EXPECT_NEAR(r[26], 600.0 * std::exp(-1.125), 1e-9);
  EXPECT_LT(r[0], 1e-100);
  EXPECT_LT(r[99], 1e-100);
}

// docs/model.md §6.2 [DER]: 1504 interior, 1052 at 0.01, 752 at 0
TEST(MfRates, PopulationSumsMatchSpec) {
  std::array<double, kNumMf> r{};
  const auto sum_pos = [&] { return std::accumulate(r.begin(), r.begin() + 50, 0.0); };
  const auto sum_vel = [&] { return std::accumulate(r.begin() + 50, r.end(), 0.0); };
  MfRates(0.0, 0.0, MfParams{}, r);
  EXPECT_NEAR(sum_pos(), 1504.0, 1.0);
  EXPECT_NEAR(sum_vel(), 1504.0, 1.0);
  MfRates(-0.8 + 0.016, -5.024, MfParams{}, r);  // x_p = 0.01, x_v = 0
  EXPECT_NEAR(sum_pos(), 1052.0, 1.0);
  EXPECT_NEAR(sum_vel(), 752.0, 1.0);
}

TEST(MfRates, NormalisationUsesTruncatedPiAndClips) {
  const MfParams p;
  EXPECT_DOUBLE_EQ(MfVelocityInput(0.8 * 2 * 3.14, p), 1.0);
  EXPECT_LT(MfVelocityInput(0.8 * 2 * 3.14 - 1e-3, p), 1.0);
  EXPECT_DOUBLE_EQ(MfVelocityInput(-0.8 * 2 * 3.14, p), 0.0);
  EXPECT_DOUBLE_EQ(MfVelocityInput(-50.0, p), 0.0);
  EXPECT_DOUBLE_EQ(MfPositionInput(0.8, p), 1.0);
  EXPECT_DOUBLE_EQ(MfPositionInput(3.0, p), 1.0);
  EXPECT_DOUBLE_EQ(MfPositionInput(-3.0, p), 0.0);
  EXPECT_NEAR(MfPositionInput(0.4, p), 0.75, 1e-15);
  // Each field is centred on its own head state: position centres every 0.032 rad.
  std::array<double, kNumMf> r{};
  MfRates(-0.8 + 1.6 * (10 / 50.0 + 0.01), 0.0, p, r);
  EXPECT_NEAR(r[10], 600.0, 1e-9);
  // Velocity centres every 0.20096 rad/s.
  MfRates(0.0, -5.024 + 10.048 * (40 / 50.0 + 0.01), p, r);
  EXPECT_NEAR(r[50 + 40], 600.0, 1e-9);
}

TEST(MfRates, RateRangeIsConfigurable) {
  MfParams p;
  p.rate_min_hz = 5.0;
  p.rate_max_hz = 105.0;
  std::array<double, kNumMf> r{};
  MfRates(0.0, 0.0, p, r);
  EXPECT_NEAR(r[24], 5.0 + 100.0 * std::exp(-0.125), 1e-9);
  EXPECT_NEAR(r[0], 5.0, 1e-9);
}

// ---------------------------------------------------------------- 6.3 climbing fibres

TEST(CfRates, ErrorCoefficientsMatchSpec) {
  const CfParams p;
  EXPECT_NEAR(GazeError(1.0, 0.0, 0.0, 0.0, p), 1.875, 1e-12);
  EXPECT_NEAR(GazeError(0.0, 0.0, 1.0, 0.0, p), 2.685740, 1e-6);
  EXPECT_NEAR(GazeError(0.0, 0.0, 0.0, 1.0, p), 0.9 * 15.0 / (2.0 * 3.141592) / 0.8, 1e-15);
  // Perfect VOR: the eye cancels the head, no error.
  EXPECT_DOUBLE_EQ(GazeError(0.3, -0.3, -2.0, 2.0, p), 0.0);
}

TEST(CfRates, RestingStateGivesOneHertzEverywhere) {  // Appendix B.3
  std::array<double, kNumCf> r{};
  CfRates(0.0, 0.0, 0.0, 0.0, CfParams{}, r);
  for (int i = 0; i < kNumCf; ++i) EXPECT_DOUBLE_EQ(r[i], 1.0) << "CF " << i;
}

TEST(CfRates, HalfErrorRampsTheAntagonistGroup) {  // Appendix B.3: e = 0.5
  std::array<double, kNumCf> r{};
  CfRatesFromError(0.5, CfParams{}, r);
  for (int i = 0; i < kNumCfPerGroup; ++i) EXPECT_DOUBLE_EQ(r[i], 1.0) << "agonist " << i;
  EXPECT_NEAR(r[100 + 0], 13.0, 1e-12);
  EXPECT_NEAR(r[100 + 1], 12.76, 1e-12);
  EXPECT_NEAR(r[100 + 49], 1.24, 1e-12);
  for (int i = 0; i < 50; ++i) EXPECT_NEAR(r[100 + i], 13.0 - 0.24 * i, 1e-12) << "i=" << i;
  for (int i = 50; i < 100; ++i) EXPECT_DOUBLE_EQ(r[100 + i], 1.0) << "i=" << i;
}

TEST(CfRates, NegativeErrorDrivesTheAgonistGroup) {
  std::array<double, kNumCf> r{};
  CfRatesFromError(-0.5, CfParams{}, r);
  for (int i = 0; i < 50; ++i) EXPECT_NEAR(r[i], 13.0 - 0.24 * i, 1e-12) << "i=" << i;
  for (int i = 50; i < kNumCf; ++i) EXPECT_DOUBLE_EQ(r[i], 1.0) << "CF " << i;
  // Gaze rotated negative (head turned negative, eye still) -> e < 0 -> agonist fires.
  CfRates(-0.1, 0.0, 0.0, 0.0, CfParams{}, r);
  EXPECT_GT(r[0], 1.0);
  EXPECT_DOUBLE_EQ(r[100], 1.0);
}

TEST(CfRates, PiecewiseProfileEqualsClosedForm) {
  const CfParams p;
  for (double e : {0.0, 0.013, 0.25, 0.999, 1.0, 1.37, 1.5, 1.99, 2.0, 3.0, 13.6}) {
    for (int i = 0; i < kNumCfPerGroup; ++i) {
      const double closed = std::clamp(1.0 + 0.24 * (100.0 * e - i), 1.0, 25.0);
      EXPECT_NEAR(CfActiveGroupRate(i, e, p), closed, 1e-9) << "e=" << e << " i=" << i;
      EXPECT_NEAR(CfActiveGroupRate(i, -e, p), closed, 1e-9) << "e=" << -e << " i=" << i;
    }
  }
}

TEST(CfRates, LargeErrorSaturatesTheWholeGroup) {
  std::array<double, kNumCf> r{};
  CfRatesFromError(2.0, CfParams{}, r);
  for (int i = 0; i < kNumCfPerGroup; ++i) EXPECT_DOUBLE_EQ(r[100 + i], 25.0) << i;
  CfRatesFromError(1.5, CfParams{}, r);
  EXPECT_DOUBLE_EQ(r[100 + 49], 25.0);
  EXPECT_NEAR(r[100 + 50], 25.0, 1e-12);
  EXPECT_NEAR(r[100 + 51], 24.76, 1e-12);
  EXPECT_NEAR(r[100 + 99], 13.24, 1e-12);
}

// ---------------------------------------------------------------- 6.4 eye twist

TEST(EyeCommand, GainAndClipConstantsMatchSpec) {
  const EyeParams p;
  EXPECT_NEAR(p.Gain(), 9.166057e-4, 1e-10);
  EXPECT_NEAR(p.ClipThreshold_rad_s(), 9.349378, 1e-6);
  EXPECT_NEAR(p.ClipValue_rad_s(), 9.047785, 1e-6);
  EXPECT_NEAR(EyeCommand(1000.0, 0.0, p), 0.9166057, 1e-7);
  EXPECT_NEAR(EyeCommand(0.0, 1000.0, p), -0.9166057, 1e-7);
  EXPECT_DOUBLE_EQ(EyeCommand(42.0, 42.0, p), 0.0);
}

TEST(EyeCommand, ClipsAboveThresholdToTheSmallerValue) {
  const EyeParams p;
  // 10000 units -> 9.166 rad/s: above the clip value but below the threshold, so not clipped.
  EXPECT_NEAR(EyeCommand(10000.0, 0.0, p), 9.166057, 1e-5);
  // 10300 units -> 9.441 rad/s > 9.349378: replaced by 9.047785 (the 1.55 / 1.5 inconsistency).
  EXPECT_NEAR(EyeCommand(10300.0, 0.0, p), 9.047785, 1e-6);
  EXPECT_NEAR(EyeCommand(0.0, 10300.0, p), -9.047785, 1e-6);
  EXPECT_NEAR(EyeCommand(1e9, 0.0, p), 9.047785, 1e-6);
}

// ---------------------------------------------------------------- configuration

TEST(TfConfig, EmptyMappingGivesSpecDefaults) {
  const VorTfParams p = ReadVorTfParams(ConfigNode::LoadString("{}", "tfs.yaml"));
  EXPECT_EQ(p.head_twist.pi_amplitude, 3.141592);
  EXPECT_EQ(p.sensory.pi_velocity, 3.14);
  EXPECT_EQ(p.sensory.rate_max_hz, 600.0);
  EXPECT_EQ(p.error.rate_max_hz, 25.0);
  EXPECT_EQ(p.eye.clip_value_factor, 1.5);
  EXPECT_EQ(p.eye.clip_threshold_factor, 1.55);
}

TEST(TfConfig, ReadsOverrides) {
  const VorTfParams p = ReadVorTfParams(
      ConfigNode::LoadString("head_twist:\n  amplitude_rad: 0.5\n  correction_gain: 0\n"
                             "sensory:\n  rate_max_hz: 300\n"
                             "error:\n  rate_max_hz: 10\n"
                             "eye:\n  clip_value_factor: 1.55\n",
                             "tfs.yaml"));
  EXPECT_EQ(p.head_twist.amplitude_rad, 0.5);
  EXPECT_EQ(p.head_twist.correction_gain, 0.0);
  EXPECT_EQ(p.sensory.rate_max_hz, 300.0);
  EXPECT_EQ(p.error.rate_max_hz, 10.0);  // the paper's 1-10 Hz CF range (docs/model.md §9 Q5)
  EXPECT_EQ(p.eye.clip_value_factor, 1.55);
}

std::string ErrorOf(const std::string& yaml) {
  try {
    ReadVorTfParams(ConfigNode::LoadString(yaml, "exp.yaml"));
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "<no error>";
}

TEST(TfConfig, UnknownKeyNamesFileLineAndKey) {
  const std::string msg = ErrorOf("sensory:\n  rate_max_hz: 300\n  sigmaa: 0.1\n");
  EXPECT_NE(msg.find("exp.yaml:3"), std::string::npos) << msg;
  EXPECT_NE(msg.find("sensory.sigmaa"), std::string::npos) << msg;
}

TEST(TfConfig, OutOfRangeNamesValueAndRange) {
  const std::string msg = ErrorOf("head_twist:\n  pi_amplitude: 31.41592\n");
  EXPECT_NE(msg.find("exp.yaml:2"), std::string::npos) << msg;
  EXPECT_NE(msg.find("head_twist.pi_amplitude"), std::string::npos) << msg;
  EXPECT_NE(msg.find("31.41592"), std::string::npos) << msg;
  EXPECT_NE(msg.find("[3, 3.2]"), std::string::npos) << msg;
}

TEST(TfConfig, CrossFieldCheckNamesKey) {
  const std::string msg = ErrorOf("error:\n  rate_min_hz: 30\n");
  EXPECT_NE(msg.find("exp.yaml:2: key 'error.rate_min_hz'"), std::string::npos) << msg;
  EXPECT_NE(msg.find("rate_max_hz (25) must be >= rate_min_hz (30)"), std::string::npos) << msg;
}

TEST(TfConfig, UnknownSectionIsRejected) {
  const std::string msg = ErrorOf("eyes:\n  gain_factor: 1\n");
  EXPECT_NE(msg.find("eyes"), std::string::npos) << msg;
}

TEST(TfConfig, ValidateInCodeNamesStructAndField) {
  MfParams p;
  p.sigma = 0.0;
  try {
    p.Validate();
    FAIL() << "sigma = 0 accepted";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("MfParams.sigma"), std::string::npos) << e.what();
  }
}

}  // namespace
