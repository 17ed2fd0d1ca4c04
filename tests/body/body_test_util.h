// Shared helpers of the body tests: small URDFs, config builders, the docs/model.md §1.2 window
// loop and a 1 Hz sinusoid fit.
#pragma once

#include <cmath>
#include <functional>
#include <memory>
#include <numbers>
#include <stdexcept>
#include <string>
#include <vector>

#include "body_server/body_plant.h"
#include "body_server/urdf_model.h"
#include "common/config.h"
#include "transfer_functions/vor_tfs.h"

namespace vorloop::body::test {

inline std::string RepoPath(const std::string& relative) {
  return std::string(VL_SOURCE_DIR) + "/" + relative;
}

/// The head twist of docs/model.md §6.1 with its default parameters (the TF room's implementation).
inline double HeadTwist(double t_tf_s, double p_h_rad) {
  return tf::HeadTwistCommand(t_tf_s, p_h_rad, tf::HeadTwistParams{});
}

/// One rotor about the vertical z axis: inertia izz about the axis (COM on the axis), damping b.
inline std::string RotorUrdf(double izz_kg_m2, double damping) {
  return R"(<robot name="rotor"><link name="base"/>
  <joint name="rotor" type="continuous"><parent link="base"/><child link="wheel"/>
    <axis xyz="0 0 1"/><dynamics damping=")" +
         std::to_string(damping) + R"("/></joint>
  <link name="wheel"><inertial><mass value="1"/>
    <inertia ixx="0.5" iyy="0.5" izz=")" +
         std::to_string(izz_kg_m2) + R"(" ixy="0" ixz="0" iyz="0"/></inertial></link>
</robot>)";
}

/// A double pendulum swinging about horizontal y axes under gravity (no damping by default).
inline std::string DoublePendulumUrdf(double damping = 0.0) {
  const std::string d = std::to_string(damping);
  return R"(<robot name="pendulum"><link name="base"/>
  <joint name="shoulder" type="continuous"><parent link="base"/><child link="upper"/>
    <axis xyz="0 1 0"/><dynamics damping=")" +
         d + R"("/></joint>
  <link name="upper"><inertial><origin xyz="0 0 -0.5"/><mass value="1"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="elbow" type="continuous"><parent link="upper"/><child link="lower"/>
    <origin xyz="0 0 -1"/><axis xyz="0 1 0"/><dynamics damping=")" +
         d + R"("/></joint>
  <link name="lower"><inertial><origin xyz="0 0 -0.5"/><mass value="1"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
</robot>)";
}

inline BodyConfig ConfigFromYaml(const std::string& yaml) {
  return ReadBodyConfig(ConfigNode::LoadString(yaml, "test.yaml"));
}

/// The VOR head model of configs/body with a chosen integrator and lag.
inline std::unique_ptr<BodyPlant> MakeVorPlant(
    const std::string& integrator = "semi_implicit_euler_window", int lag_steps = 1) {
  BodyConfig c = LoadBodyConfigFile(RepoPath("configs/body/icub_vor_head.yaml"));
  c.integrator = integrator == "rk_merson"             ? IntegratorKind::kRungeKuttaMerson
                 : integrator == "semi_implicit_euler" ? IntegratorKind::kSemiImplicitEuler
                                                       : IntegratorKind::kSemiImplicitEulerWindow;
  c.joint_state_lag_steps = lag_steps;
  return BodyPlant::Build(ParseUrdfFile(c.urdf), c);
}

/// docs/model.md §1.2 loop: the commands of window n are computed by `tf(t_tf_s, last sample)` with
/// the TF time argument t_tf = T_{n−1} (start of the window just simulated); window 0 has none.
/// Returns the samples of all windows; throws if the plant rejects a command.
inline std::vector<JointState> RunClosedLoop(
    const BodyPlant& plant, int64_t windows,
    const std::function<void(double t_tf_s, const JointState& last, std::vector<JointCommand>*)>&
        tf) {
  BodyState state = plant.MakeInitialState();
  JointState sample = plant.MakeJointState();
  std::vector<JointState> out;
  std::vector<JointCommand> commands;
  const double window_s =
      static_cast<double>(plant.physics_step_ns()) * 1e-9 * plant.window_steps();
  for (int64_t n = 0; n < windows; ++n) {
    commands.clear();
    if (n > 0) tf(static_cast<double>(n - 1) * window_s, sample, &commands);
    if (!plant.StepWindow(commands, &state, &sample)) {
      throw std::runtime_error("window " + std::to_string(n) + ": a command was rejected");
    }
    out.push_back(sample);
  }
  return out;
}

/// Least-squares fit x(t) ≈ a·sin(2πft) + b·cos(2πft) + c. Returns amplitude and phase (rad) of
/// x = amp·sin(2πft + phase).
struct SineFit {
  double amplitude{0.0}, phase_rad{0.0}, offset{0.0};
};
inline SineFit FitSine(const std::vector<double>& t_s, const std::vector<double>& x, double f_hz) {
  double A[3][3] = {}, y[3] = {};
  for (size_t i = 0; i < t_s.size(); ++i) {
    const double b[3] = {std::sin(2 * std::numbers::pi * f_hz * t_s[i]),
                         std::cos(2 * std::numbers::pi * f_hz * t_s[i]), 1.0};
    for (int r = 0; r < 3; ++r) {
      y[r] += b[r] * x[i];
      for (int c = 0; c < 3; ++c) A[r][c] += b[r] * b[c];
    }
  }
  for (int c = 0; c < 3; ++c) {  // Gauss-Jordan on the 3x3 normal equations
    for (int r = 0; r < 3; ++r) {
      if (r == c) continue;
      const double k = A[r][c] / A[c][c];
      for (int cc = 0; cc < 3; ++cc) A[r][cc] -= k * A[c][cc];
      y[r] -= k * y[c];
    }
  }
  const double a = y[0] / A[0][0], b = y[1] / A[1][1];
  return {std::hypot(a, b), std::atan2(b, a), y[2] / A[2][2]};
}

/// Phase difference reference − measured, wrapped to (−180°, 180°], in degrees.
inline double LagDeg(double reference_phase_rad, double measured_phase_rad) {
  double d = (reference_phase_rad - measured_phase_rad) * 180.0 / std::numbers::pi;
  while (d > 180.0) d -= 360.0;
  while (d <= -180.0) d += 360.0;
  return d;
}

}  // namespace vorloop::body::test
