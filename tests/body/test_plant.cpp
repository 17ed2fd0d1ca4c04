// The plant against closed forms: a damped rotor under constant torque and under the velocity
// PID of docs/model.md §7.5, energy with the servo off, integrator consistency, hard stops, locked
// and virtual joints, sampling lag, checkpoints and the allocation-free window step.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <new>
#include <thread>

#include "tests/body/body_test_util.h"
#include "tests/common/alloc_counter.h"

namespace vorloop::body {
namespace {

constexpr double kH = 1e-3;  // physics step, s

std::unique_ptr<BodyPlant> MakeRotor(double izz, double damping, const std::string& yaml,
                                     const std::string& integrator = "semi_implicit_euler") {
  BodyConfig c = test::ConfigFromYaml(yaml);
  c.integrator = integrator == "rk_merson" ? IntegratorKind::kRungeKuttaMerson
                 : integrator == "semi_implicit_euler_window"
                     ? IntegratorKind::kSemiImplicitEulerWindow
                     : IntegratorKind::kSemiImplicitEuler;
  return BodyPlant::Build(ParseUrdfString(test::RotorUrdf(izz, damping), "rotor.urdf"), c);
}

class RotorIntegrators : public ::testing::TestWithParam<std::string> {};

// I·u̇ = τ − b·u. Semi-implicit Euler: u_k = (τ/b)(1 − (1 − h·b/I)^k) exactly; the continuous
// solution (τ/b)(1 − e^{−b·t/I}) differs by O(h·b/I) of the transient: with I = 0.1, b = 1,
// h·b/I = 0.01, the gap stays below 0.2 % of τ/b (max of |e^{−x} − (1−0.01)^{100x}| ≈ 1.8e-3).
TEST_P(RotorIntegrators, ConstantTorqueMatchesClosedForm) {
  const double izz = 0.1, b = 1.0, tau = 0.5;
  const auto plant = MakeRotor(izz, b, "sensors: {joint_state_lag_steps: 0}", GetParam());
  BodyState s = plant->MakeInitialState();
  JointState js = plant->MakeJointState();
  const JointCommand torque{0, CommandMode::kEffort, tau};
  ASSERT_TRUE(plant->ApplyCommands(&torque, 1, &s));
  double q_discrete = 0.0, u_discrete = 0.0;
  for (int w = 1; w <= 50; ++w) {
    plant->AdvanceWindow(&s, &js);
    for (int k = 0; k < 10; ++k) {
      u_discrete += kH * (tau - b * u_discrete) / izz;
      q_discrete += kH * u_discrete;
    }
    const double t = w * 10 * kH;
    const double u_exact = tau / b * (1 - std::exp(-b * t / izz));
    EXPECT_NEAR(js.velocity[0], u_exact, 2e-3 * tau / b) << "t = " << t;
    if (GetParam() == "rk_merson") {
      EXPECT_NEAR(js.velocity[0], u_exact, 1e-6) << "t = " << t;  // accuracy 1e-6 per step
    } else {
      EXPECT_NEAR(js.velocity[0], u_discrete, 1e-12) << "t = " << t;
      EXPECT_NEAR(js.position[0], q_discrete, 1e-12) << "t = " << t;
    }
    EXPECT_DOUBLE_EQ(js.effort[0], tau);
  }
}

// The velocity PID of docs/model.md §7.5 on the rotor, against an independent scalar implementation
// of the same discrete loop (PID at the start of each 1 ms step, semi-implicit Euler), and against
// the continuous P + damping closed form u → K_p·ω/(K_p + b)·(1 − e^{−(K_p + b)t/I}) with K_i = K_d
// = 0.
class RotorSemiImplicit : public ::testing::TestWithParam<std::string> {};

TEST_P(RotorSemiImplicit, VelocityPidMatchesRecurrenceAndClosedForm) {
  const double izz = 0.01, b = 1.0, target = 1.0;
  const auto plant = MakeRotor(izz, b, R"(
sensors: {joint_state_lag_steps: 0}
servos:
  rotor: {velocity: {kp: 2, ki: 0.1, kd: 0.003}, i_min_N_m: -10, i_max_N_m: 10}
)",
                               GetParam());
  BodyState s = plant->MakeInitialState();
  JointState js = plant->MakeJointState();
  const JointCommand cmd{0, CommandMode::kVelocity, target};
  ASSERT_TRUE(plant->ApplyCommands(&cmd, 1, &s));
  double u = 0.0, i_acc = 0.0, e_prev = 0.0, tau = 0.0;
  for (int w = 0; w < 100; ++w) {
    plant->AdvanceWindow(&s, &js);
    for (int k = 0; k < 10; ++k) {
      const double e = u - target;
      i_acc += kH * e;
      const double d = 0.003 * (e - e_prev) / kH;
      e_prev = e;
      tau = -(2 * e + 0.1 * i_acc + d);
      u += kH * (tau - b * u) / izz;
    }
    ASSERT_NEAR(js.velocity[0], u, 1e-12) << "window " << w;
    ASSERT_NEAR(js.effort[0], tau, 1e-12) << "window " << w;
  }
  // After 1 s the integral has moved the loop only slightly above 2/3.
  EXPECT_NEAR(u, 2.0 / 3.0, 0.04);

  const auto p_only = MakeRotor(izz, b, R"(
sensors: {joint_state_lag_steps: 0}
servos: {rotor: {velocity: {kp: 2}}}
)",
                                GetParam());
  BodyState s2 = p_only->MakeInitialState();
  ASSERT_TRUE(p_only->ApplyCommands(&cmd, 1, &s2));
  // (K_p + b)·h/I = 0.3: first-order error up to ≈ 0.3/2·e^{−1} of the step ≈ 6 %; at t ≥ 30 ms
  // both are within 1 % of the steady state 2/3.
  for (int w = 1; w <= 10; ++w) {
    p_only->AdvanceWindow(&s2, &js);
    const double t = w * 10 * kH;
    const double exact = 2.0 / 3.0 * (1 - std::exp(-3 * t / izz));
    EXPECT_NEAR(js.velocity[0], exact, w == 1 ? 0.06 : 0.01) << "t = " << t;
  }
}

INSTANTIATE_TEST_SUITE_P(Both, RotorSemiImplicit,
                         ::testing::Values("semi_implicit_euler", "semi_implicit_euler_window"));
INSTANTIATE_TEST_SUITE_P(All, RotorIntegrators,
                         ::testing::Values("semi_implicit_euler", "semi_implicit_euler_window",
                                           "rk_merson"));

// Servo off, no damping: the double pendulum conserves energy. Semi-implicit Euler is symplectic:
// the energy error oscillates with O(h) amplitude and does not drift; RK-Merson is accurate to
// its tolerance. With damping the energy must never increase.
TEST(PlantEnergy, ConservedWithoutDampingAndDecreasingWithIt) {
  for (const std::string integrator : {"semi_implicit_euler", "rk_merson"}) {
    BodyConfig c = test::ConfigFromYaml("sensors: {joint_state_lag_steps: 0}");
    c.integrator = integrator == "rk_merson" ? IntegratorKind::kRungeKuttaMerson
                                             : IntegratorKind::kSemiImplicitEuler;
    const auto plant = BodyPlant::Build(ParseUrdfString(test::DoublePendulumUrdf(), "p.urdf"), c);
    BodyState s = plant->MakeInitialState();
    JointState js = plant->MakeJointState();
    plant->SetPosition(0, 0.5, &s);
    plant->SetPosition(1, -0.3, &s);
    const double e0 = plant->CalcMechanicalEnergy(s);
    double worst_first = 0.0, worst_last = 0.0;
    const int windows = integrator == "rk_merson" ? 100 : 1000;  // 1 s / 10 s
    for (int w = 0; w < windows; ++w) {
      plant->AdvanceWindow(&s, &js);
      const double err = std::abs(plant->CalcMechanicalEnergy(s) - e0);
      (w < windows / 2 ? worst_first : worst_last) =
          std::max(w < windows / 2 ? worst_first : worst_last, err);
    }
    const double swing_J = 2 * 9.8 * 1.0;  // energy scale m·g·L of the motion
    if (integrator == "rk_merson") {
      EXPECT_LT(worst_last, 1e-4 * swing_J) << integrator;
    } else {
      EXPECT_LT(worst_last, 2e-2 * swing_J) << integrator;            // O(h) oscillation
      EXPECT_LT(worst_last, 1.5 * worst_first + 1e-3) << integrator;  // and no drift
    }
  }
  BodyConfig c = test::ConfigFromYaml("sensors: {joint_state_lag_steps: 0}");
  const auto damped = BodyPlant::Build(ParseUrdfString(test::DoublePendulumUrdf(0.2), "p.urdf"), c);
  BodyState s = damped->MakeInitialState();
  JointState js = damped->MakeJointState();
  damped->SetPosition(0, 0.5, &s);
  const double e_start = damped->CalcMechanicalEnergy(s);
  double e_prev = e_start;
  for (int w = 0; w < 300; ++w) {
    damped->AdvanceWindow(&s, &js);
    const double e = damped->CalcMechanicalEnergy(s);
    EXPECT_LT(e, e_prev + 1e-3) << "window " << w;  // O(h) wiggle of the symplectic energy
    e_prev = e;
  }
  EXPECT_LT(e_prev, e_start - 0.1);  // and it really dissipated (the swing energy is ≈ 2.4 J)
}

// The three integrators on a configuration-dependent system (double pendulum, servo off): the
// 1 ms semi-implicit reference against RK-Merson (first-order scheme: O(h) phase error) and
// against the window-frozen fast path (M and gravity held for 10 ms: O(10 ms) error). Measured
// bounds over 1 s, reported for docs/body.md.
TEST(PlantConsistency, IntegratorsAgreeOnADoublePendulum) {
  auto run = [](IntegratorKind kind) {
    BodyConfig c = test::ConfigFromYaml("sensors: {joint_state_lag_steps: 0}");
    c.integrator = kind;
    const auto plant = BodyPlant::Build(ParseUrdfString(test::DoublePendulumUrdf(), "p.urdf"), c);
    BodyState s = plant->MakeInitialState();
    JointState js = plant->MakeJointState();
    plant->SetPosition(0, 0.3, &s);
    std::vector<double> q;
    for (int w = 0; w < 100; ++w) {
      plant->AdvanceWindow(&s, &js);
      q.push_back(js.position[0]);
      q.push_back(js.position[1]);
    }
    return q;
  };
  const auto ref = run(IntegratorKind::kSemiImplicitEuler);
  const auto rk = run(IntegratorKind::kRungeKuttaMerson);
  const auto fast = run(IntegratorKind::kSemiImplicitEulerWindow);
  double d_rk = 0.0, d_fast = 0.0;
  for (size_t i = 0; i < ref.size(); ++i) {
    d_rk = std::max(d_rk, std::abs(ref[i] - rk[i]));
    d_fast = std::max(d_fast, std::abs(ref[i] - fast[i]));
  }
  std::printf("double pendulum, 1 s, max |q_ref - q|: rk_merson %.3g rad, window %.3g rad\n", d_rk,
              d_fast);
  EXPECT_LT(d_rk, 0.05);
  EXPECT_LT(d_fast, 0.3);
  EXPECT_GT(d_fast, 1e-6);  // the window path is an approximation here, and the test can see it
}

TEST(PlantLimits, HardStopsHoldAndStopTheJoint) {
  const auto plant = test::MakeVorPlant();
  BodyState s = plant->MakeInitialState();
  JointState js = plant->MakeJointState();
  const int version = plant->joint_index("eye_version");
  const int head = plant->joint_index("neck_yaw");
  const JointCommand cmds[] = {{version, CommandMode::kVelocity, 3.0},
                               {head, CommandMode::kVelocity, -3.0}};
  ASSERT_TRUE(plant->ApplyCommands(cmds, 2, &s));
  bool reached = false;
  for (int w = 0; w < 100; ++w) {
    plant->AdvanceWindow(&s, &js);
    for (const char* name : {"left_eye_pan", "right_eye_pan"}) {
      const int j = plant->joint_index(name);
      EXPECT_LE(js.position[j], 0.942477796);
      if (js.position[j] == 0.942477796) {
        reached = true;
        // On its stop a joint never moves outward. (It may move inward: when the head hits its own
        // stop, the stop's impulse reaches the eyes through the mass matrix and they swing off.)
        EXPECT_LE(js.velocity[j], 0.0);
      }
    }
    EXPECT_GE(js.position[head], -0.959931);
  }
  EXPECT_TRUE(reached);
  // Both servos keep pushing into the stops. Each eye impact on its stop passes the eye's momentum
  // to the head (inelastic collision), which leaves its own stop for a moment and is driven back:
  // head and eyes stay within 1 mrad of their stops.
  for (const char* name : {"left_eye_pan", "right_eye_pan"})
    EXPECT_NEAR(js.position[plant->joint_index(name)], 0.942477796, 1e-3) << name;
  EXPECT_NEAR(js.position[head], -0.959931, 1e-3);
}

// issue 11, defect 7: the neck driven into its hard stop (velocity 5 rad/s, the servo pushes with
// K_p·e + i_max ≈ 70 N·m) must not move the eyes, which hold position 0. The stop's reaction torque
// has to reach the eyes through M⁻¹ like the servo torque does; zeroing only the neck's speed left
// the eyes with the reaction of the neck torque every step (they were dragged to ≈ -0.28 rad).
class NeckAtItsStop : public ::testing::TestWithParam<std::string> {};

TEST_P(NeckAtItsStop, EyesHoldTheirPosition) {
  const auto plant = test::MakeVorPlant(GetParam(), 0);
  BodyState s = plant->MakeInitialState();
  JointState js = plant->MakeJointState();
  const int head = plant->joint_index("neck_yaw");
  const int left = plant->joint_index("left_eye_pan");
  const int right = plant->joint_index("right_eye_pan");
  const JointCommand c{head, CommandMode::kVelocity, 5.0};
  ASSERT_TRUE(plant->ApplyCommands(&c, 1, &s));
  const int windows = GetParam() == "rk_merson" ? 40 : 100;
  double worst_after_stop = 0.0;
  for (int w = 0; w < windows; ++w) {
    plant->AdvanceWindow(&s, &js);
    EXPECT_LE(js.position[head], 0.959931);
    if (w >= 30) {  // the head reaches its stop after about 0.2 s
      // On the stop (RK-Merson ends its steps within the 10 µrad contact band of body_plant.cpp).
      ASSERT_NEAR(js.position[head], 0.959931, 1e-5) << "window " << w;
      EXPECT_NEAR(js.velocity[head], 0.0, 1e-2) << "window " << w;
      worst_after_stop =
          std::max({worst_after_stop, std::abs(js.position[left]), std::abs(js.position[right])});
    }
  }
  // While the head moved the eyes (inertia) lagged a little and the stop's impulse let them run on;
  // their servo brings them back to 0 and nothing pulls them once the head is still.
  EXPECT_LT(worst_after_stop, 0.02);
  EXPECT_LT(std::abs(js.position[left]), 1e-3);
  EXPECT_LT(std::abs(js.position[right]), 1e-3);
  EXPECT_LT(std::abs(js.velocity[left]), 1e-2);
}

INSTANTIATE_TEST_SUITE_P(AllIntegrators, NeckAtItsStop,
                         ::testing::Values("semi_implicit_euler", "semi_implicit_euler_window",
                                           "rk_merson"));

TEST(PlantJoints, LockedJointsStayAtZeroAndRejectCommands) {
  const auto plant = test::MakeVorPlant("semi_implicit_euler");
  BodyState s = plant->MakeInitialState();
  JointState js = plant->MakeJointState();
  const int head = plant->joint_index("neck_yaw");
  for (int w = 0; w < 200; ++w) {
    const JointCommand c{head, CommandMode::kVelocity,
                         test::HeadTwist(w * 0.01, js.position[head])};
    ASSERT_TRUE(plant->ApplyCommands(&c, 1, &s));
    plant->AdvanceWindow(&s, &js);
    for (const char* name : {"neck_pitch", "neck_roll", "eye_tilt"}) {
      const int j = plant->joint_index(name);
      ASSERT_TRUE(plant->is_locked(j));
      ASSERT_EQ(js.position[j], 0.0);
      ASSERT_EQ(js.velocity[j], 0.0);
    }
  }
  const JointCommand bad[] = {{plant->joint_index("neck_pitch"), CommandMode::kPosition, 0.1},
                              {99, CommandMode::kVelocity, 1.0},
                              {head, CommandMode::kVelocity, std::nan("")},
                              {plant->joint_index("eye_version"), CommandMode::kEffort, 1.0}};
  for (const JointCommand& c : bad) EXPECT_FALSE(plant->ApplyCommands(&c, 1, &s));
}

TEST(PlantJoints, VirtualJointsAreMeanAndDifferenceOfThePans) {
  const auto plant = test::MakeVorPlant();
  BodyState s = plant->MakeInitialState();
  JointState js = plant->MakeJointState();
  const int version = plant->joint_index("eye_version");
  const int vergence = plant->joint_index("eye_vergence");
  const int left = plant->joint_index("left_eye_pan");
  const int right = plant->joint_index("right_eye_pan");
  const JointCommand cmds[] = {{version, CommandMode::kVelocity, 0.3},
                               {vergence, CommandMode::kVelocity, 0.2}};
  ASSERT_TRUE(plant->ApplyCommands(cmds, 2, &s));  // vergence after version: L 0.4, R 0.2
  for (int w = 0; w < 100; ++w) {
    plant->AdvanceWindow(&s, &js);
    for (const auto* x : {&js.position, &js.velocity, &js.effort}) {
      EXPECT_DOUBLE_EQ((*x)[version], ((*x)[left] + (*x)[right]) / 2);
      EXPECT_DOUBLE_EQ((*x)[vergence], (*x)[left] - (*x)[right]);
    }
  }
  EXPECT_GT(js.position[vergence], 0.05);                     // the eyes really diverged
  EXPECT_NEAR(js.velocity[vergence], 0.2 * 2.0 / 3.0, 0.02);  // P + damping loop gain 2/3
}

TEST(PlantSensors, SampleLagSelectsTheStepAndTheGyroSeesTheHead) {
  for (int lag : {0, 1, 3}) {
    const auto plant = test::MakeVorPlant("semi_implicit_euler_window", lag);
    BodyState s = plant->MakeInitialState();
    JointState js = plant->MakeJointState();
    for (int w = 0; w < 3; ++w) {
      plant->AdvanceWindow(&s, &js);
      EXPECT_EQ(js.window, w);
      EXPECT_EQ(js.sample_step, 10 * w + 10 - lag);
      EXPECT_EQ(s.step(), 10 * (w + 1));
    }
  }
}

TEST(PlantState, CheckpointRestoreIsBitExact) {
  for (const std::string integrator : {"semi_implicit_euler", "semi_implicit_euler_window"}) {
    const auto plant = test::MakeVorPlant(integrator);
    BodyState s = plant->MakeInitialState();
    JointState js = plant->MakeJointState();
    const int head = plant->joint_index("neck_yaw");
    const int version = plant->joint_index("eye_version");
    auto window = [&](int w) {
      const JointCommand c[] = {
          {head, CommandMode::kVelocity, test::HeadTwist(w * 0.01, js.position[head])},
          {version, CommandMode::kVelocity, std::sin(w * 0.05)}};
      EXPECT_TRUE(plant->StepWindow(c, 2, &s, &js));
      return js;
    };
    for (int w = 0; w < 50; ++w) window(w);
    const BodyState checkpoint = s;
    const JointState sample_at_checkpoint = js;
    std::vector<JointState> first;
    for (int w = 50; w < 100; ++w) first.push_back(window(w));
    s = checkpoint;
    js = sample_at_checkpoint;
    for (int w = 50; w < 100; ++w) {
      const JointState again = window(w);
      ASSERT_EQ(again.position, first[w - 50].position) << integrator << " window " << w;
      ASSERT_EQ(again.velocity, first[w - 50].velocity);
      ASSERT_EQ(again.effort, first[w - 50].effort);
    }
  }
}

// The fast path (the VOR config's integrator) must not allocate. The per-step reference path is
// not checked: Simbody's realize(Acceleration) allocates 2 small blocks per call (docs/body.md).
TEST(PlantState, SteadyStateWindowDoesNotAllocate) {
  for (const std::string integrator : {"semi_implicit_euler_window"}) {
    const auto plant = test::MakeVorPlant(integrator);
    BodyState s = plant->MakeInitialState();
    JointState js = plant->MakeJointState();
    const JointCommand c[] = {{plant->joint_index("neck_yaw"), CommandMode::kVelocity, 1.0},
                              {plant->joint_index("eye_version"), CommandMode::kVelocity, -1.0}};
    for (int w = 0; w < 3; ++w) ASSERT_TRUE(plant->StepWindow(c, 2, &s, &js));  // warm-up
    vorloop::test::CountAllocations(true);
    for (int w = 0; w < 20; ++w) (void)plant->StepWindow(c, 2, &s, &js);
    vorloop::test::CountAllocations(false);
    EXPECT_EQ(vorloop::test::AllocationCount(), 0) << integrator;
  }
}

// Positive control of the counter: every form of operator new, in this thread and in others. The
// pointers go through a volatile so that the compiler cannot elide the new/delete pairs.
TEST(AllocCounter, CountsEveryFormOfNewInEveryThread) {
  struct alignas(64) Wide {
    double x[8];
  };
  static void* volatile sink = nullptr;
  vorloop::test::CountAllocations(true);
  sink = new int(1);
  delete static_cast<int*>(sink);
  sink = new int[3];
  delete[] static_cast<int*>(sink);
  sink = new (std::nothrow) int(2);
  delete static_cast<int*>(sink);
  sink = new Wide;
  const bool aligned = reinterpret_cast<uintptr_t>(sink) % alignof(Wide) == 0;
  delete static_cast<Wide*>(sink);
  sink = new (std::nothrow) Wide[2];
  delete[] static_cast<Wide*>(sink);
  vorloop::test::CountAllocations(false);
  EXPECT_EQ(vorloop::test::AllocationCount(), 5);
  EXPECT_TRUE(aligned);

  vorloop::test::CountAllocations(true);
  std::thread other([] {
    for (int i = 0; i < 100; ++i) {
      sink = new int(i);
      delete static_cast<int*>(sink);
    }
  });
  other.join();
  vorloop::test::CountAllocations(false);
  EXPECT_GE(vorloop::test::AllocationCount(), 100);
}

}  // namespace
}  // namespace vorloop::body
