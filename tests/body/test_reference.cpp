// docs/model.md §7.7 / Appendix B.4: the reference behaviour of the VOR plant under the
// co-simulation timing of docs/model.md §1.2 (commands computed from the sample of window n−1 with
// the TF time T_{n−1}, held over window n; samples at T_n + 9 ms). Fits use the steady state t ∈ [2
// s, 6 s) and the true sample times; the lag convention is that of docs/model.md §7.7.
#include <gtest/gtest.h>

#include <tuple>

#include "tests/body/body_test_util.h"

namespace vorloop::body {
namespace {

using test::FitSine;
using test::LagDeg;

constexpr double kHeadVelocityAmplitude = 0.8 * 2 * 3.141592;  // 5.0265 rad/s (docs/model.md §6.1)
constexpr int64_t kWindows = 600;                              // 6 s
constexpr int64_t kSteadyFrom = 200;                           // fit from 2 s on

struct Series {
  std::vector<double> t_s, x;
};
Series Column(const std::vector<JointState>& samples, int joint, bool velocity, double h_s) {
  Series s;
  for (size_t n = kSteadyFrom; n < samples.size(); ++n) {
    s.t_s.push_back(static_cast<double>(samples[n].sample_step) * h_s);
    s.x.push_back(velocity ? samples[n].velocity[joint] : samples[n].position[joint]);
  }
  return s;
}

// (integrator, joint_state_lag_steps). Lag 1 is the default of docs/model.md §7.5; lag 0 is the
// allowed simplification, and the one that reproduces the head numbers of 7.7 to three digits.
class VorPlantReference : public ::testing::TestWithParam<std::tuple<std::string, int>> {
 protected:
  std::unique_ptr<BodyPlant> MakePlant() const {
    return test::MakeVorPlant(std::get<0>(GetParam()), std::get<1>(GetParam()));
  }
  std::string Name() const {
    return std::get<0>(GetParam()) + ", lag " + std::to_string(std::get<1>(GetParam()));
  }
};

// B.4 first part: eye_version velocity command 5.0265·sin(2πt) with the head held at 0.
// Expected (docs/model.md §7.7): gain ≈ 0.666 = K_p/(K_p + b) with K_i = 0.1 nearly inactive, lag ≈
// 7° (≈ 15 ms of command latency and hold = 5.4°, plus ≈ 1° of servo lag).
TEST_P(VorPlantReference, EyeVersionVelocityGainAndLag) {
  const auto plant = MakePlant();
  const int version = plant->joint_index("eye_version");
  const auto samples = test::RunClosedLoop(
      *plant, kWindows, [&](double t, const JointState&, std::vector<JointCommand>* c) {
        c->push_back({version, CommandMode::kVelocity,
                      kHeadVelocityAmplitude * std::sin(2 * std::numbers::pi * t)});
      });
  const Series v = Column(samples, version, true, 1e-3);
  const test::SineFit fit = FitSine(v.t_s, v.x, 1.0);
  const double gain = fit.amplitude / kHeadVelocityAmplitude;
  const double lag_deg = LagDeg(0.0, fit.phase_rad);
  RecordProperty("gain", std::to_string(gain));
  RecordProperty("lag_deg", std::to_string(lag_deg));
  std::printf("[%s] eye_version gain %.4f, lag %.2f deg\n", Name().c_str(), gain, lag_deg);
  // ±0.01: the value of docs/model.md §7.7 is a derived estimate (2/3 from the P+damping loop); the
  // residual integral action and the discrete derivative move it by a few 1e-3.
  EXPECT_NEAR(gain, 0.666, 0.01);
  // ±1.5°: "≈ 7°" in docs/model.md §7.7 is 5.4° of latency plus "≈ 1°" of servo lag, rounded.
  EXPECT_NEAR(lag_deg, 7.0, 1.5);
}

// B.4 second part and 7.7: the head-twist loop alone (eyes commanded to velocity 0).
TEST_P(VorPlantReference, HeadTwistAmplitudesAndInducedEyeVelocity) {
  const auto plant = MakePlant();
  const int head = plant->joint_index("neck_yaw");
  const int version = plant->joint_index("eye_version");
  const auto samples = test::RunClosedLoop(
      *plant, kWindows, [&](double t, const JointState& last, std::vector<JointCommand>* c) {
        c->push_back({head, CommandMode::kVelocity, test::HeadTwist(t, last.position[head])});
        c->push_back({version, CommandMode::kVelocity, 0.0});
      });
  const Series hv = Column(samples, head, true, 1e-3);
  const Series hp = Column(samples, head, false, 1e-3);
  const Series ev = Column(samples, version, true, 1e-3);
  const test::SineFit v_fit = FitSine(hv.t_s, hv.x, 1.0);
  const test::SineFit p_fit = FitSine(hp.t_s, hp.x, 1.0);
  const test::SineFit e_fit = FitSine(ev.t_s, ev.x, 1.0);
  // Nominal −0.8·sin(2πt) = 0.8·sin(2πt + π).
  const double head_lag_deg = LagDeg(std::numbers::pi, p_fit.phase_rad);
  const double eye_vs_head_deg = LagDeg(v_fit.phase_rad, e_fit.phase_rad);
  std::printf(
      "[%s] head v %.4f rad/s, p %.4f rad, lag %.2f deg; eye_version v %.4f rad/s at "
      "%.1f deg from head velocity\n",
      Name().c_str(), v_fit.amplitude, p_fit.amplitude, head_lag_deg, e_fit.amplitude,
      eye_vs_head_deg);
  EXPECT_NEAR(v_fit.amplitude, 5.02, 0.03);  // docs/model.md §7.7 "≈ 5.02"; 0.6 % band
  // docs/model.md §7.7 "≈ 0.799"; the position correction keeps it
  EXPECT_NEAR(p_fit.amplitude, 0.799, 0.005);
  // docs/model.md §7.7 "≈ 7°" (same latency budget as the eyes)
  EXPECT_NEAR(head_lag_deg, 7.0, 1.5);
  // docs/model.md §7.7: "≈ 0.10" (I_e·θ̈_h ≈ 0.32 N·m against K_p + b = 3 N·m·s/rad). With the 10 ms
  // command hold the head acceleration comes in pulses at the window starts and the eye servo (time
  // constant ≈ I_e/(K_p + b) ≈ 3 ms) mostly rejects each pulse within the window, so the sampled
  // amplitude depends on the sample instant: at T_n + 9 ms (lag 1, the default) it matches
  // docs/model.md §7.7; at the window end (lag 0) it is far smaller, and only bounded here.
  if (std::get<1>(GetParam()) == 1) {
    EXPECT_NEAR(e_fit.amplitude, 0.10, 0.02);
  } else {
    EXPECT_LT(e_fit.amplitude, 0.12);
  }
  // docs/model.md §7.7 "≈ 90° out of phase"
  EXPECT_NEAR(std::abs(eye_vs_head_deg), 90.0, 20.0);
  // The gyro on the head sees the neck_yaw velocity about the (vertical) head z axis.
  for (const JointState& s : samples) {
    EXPECT_NEAR(s.w_WG_G_rad_s[2], s.velocity[head], 1e-9);
    EXPECT_NEAR(s.w_WG_G_rad_s[0], 0.0, 1e-9);
    EXPECT_NEAR(s.w_WG_G_rad_s[1], 0.0, 1e-9);
  }
}

INSTANTIATE_TEST_SUITE_P(IntegratorsAndLags, VorPlantReference,
                         ::testing::Combine(::testing::Values("semi_implicit_euler",
                                                              "semi_implicit_euler_window"),
                                            ::testing::Values(1, 0)));

// The window-frozen fast path against the per-step reference on the VOR model: M is constant
// and the bias forces vanish for parallel vertical axes, so the two must agree to rounding.
TEST(VorPlantReference, FastPathMatchesReferenceOnVorModel) {
  const auto ref = test::MakeVorPlant("semi_implicit_euler");
  const auto fast = test::MakeVorPlant("semi_implicit_euler_window");
  const int head = ref->joint_index("neck_yaw");
  const auto tf = [&](double t, const JointState& last, std::vector<JointCommand>* c) {
    c->push_back({head, CommandMode::kVelocity, test::HeadTwist(t, last.position[head])});
    c->push_back({ref->joint_index("eye_version"), CommandMode::kVelocity,
                  0.5 * std::cos(2 * std::numbers::pi * t)});
  };
  const auto a = test::RunClosedLoop(*ref, kWindows, tf);
  const auto b = test::RunClosedLoop(*fast, kWindows, tf);
  double max_diff = 0.0;
  for (size_t n = 0; n < a.size(); ++n) {
    for (size_t j = 0; j < a[n].position.size(); ++j) {
      max_diff = std::max({max_diff, std::abs(a[n].position[j] - b[n].position[j]),
                           std::abs(a[n].velocity[j] - b[n].velocity[j])});
    }
  }
  std::printf("max |reference - fast| over 6 s: %.3g\n", max_diff);
  EXPECT_LT(max_diff, 1e-9);
}

}  // namespace
}  // namespace vorloop::body
