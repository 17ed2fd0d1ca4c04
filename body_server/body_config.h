// Typed body configuration (configs/body/*.yaml), read with common/config.h (file:line:key errors).
//
// The URDF says what the body is; this config says how it is run: physics step and window,
// integrator, which joints are locked, the per-joint PID servos of docs/model.md §7.5, the virtual
// eye joints of docs/model.md §7.4 and the sensor options. Joint names are checked against the URDF
// when the plant is built (BodyPlant::Build); `where` strings keep the config location for those
// messages.
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "common/config.h"

namespace vorloop::body {

enum class IntegratorKind {
  /// reference (docs/model.md §7.6): fixed physics step, u += h·u̇(q,u); q += h·u
  kSemiImplicitEuler,
  /// The same scheme with M(q) and the bias forces c(q,u) − τ_g(q) evaluated once per window
  /// (exact when they are constant, as for parallel yaw axes; see docs/body.md for the error).
  kSemiImplicitEulerWindow,
  kRungeKuttaMerson,  ///< Simbody error-controlled RK-Merson between the 1 ms servo updates
};

/// Gains of one PID mode (docs/model.md §7.5): τ = −(K_p·e + K_i·∫e + K_d·ė), e = measured −
/// target.
struct PidGains {
  double kp{0.0};  ///< N·m/rad (position) or N·m·s/rad (velocity)
  double ki{0.0};
  double kd{0.0};
};

/// One joint's servo (docs/model.md §7.5). A joint without a servo is passive (damping, limits
/// only).
struct ServoConfig {
  std::string joint;
  std::string where;  ///< config location, for errors found at build time
  PidGains position;
  PidGains velocity;
  double i_min_N_m{-10.0};  ///< clamp of the integral term K_i·I_acc
  double i_max_N_m{10.0};
  double torque_limit_N_m{1000.0};  ///< |τ| clip of the servo output (and of effort commands)
};

/// Virtual joints eye_version = (θ_L + θ_R)/2 and eye_vergence = θ_L − θ_R (docs/model.md §7.4).
struct EyeVersionConfig {
  bool enabled{false};
  std::string left_joint, right_joint;
  std::string where;
  /// false (default, docs/model.md §9 Q13): a version velocity ω sets both pan targets to ω.
  /// true: θ̇*_L = ω + (θ̇_L − θ̇_R)/2, θ̇*_R = ω − (θ̇_L − θ̇_R)/2 (keeps the vergence velocity).
  bool preserve_vergence{false};
};

struct BodyConfig {
  std::filesystem::path urdf;          ///< resolved against the config file's directory
  int64_t physics_step_ns{1'000'000};  ///< servo and physics step (docs/model.md §7.6: 1 ms)
  int window_steps{10};                ///< physics steps per co-simulation window (10 ms)
  IntegratorKind integrator{IntegratorKind::kSemiImplicitEuler};
  double rk_accuracy{1e-6};  ///< relative accuracy of the RK-Merson option
  std::array<double, 3> gravity_m_s2{0.0, 0.0, -9.8};  ///< in the root-link (world) frame
  /// Joint state sampled after (window_steps − lag) steps (docs/model.md §7.5: default lag 1 → T_n
  /// + 9 ms).
  int joint_state_lag_steps{1};
  std::string gyro_link;                   ///< link carrying the gyro frame ("" = no gyro)
  std::string gyro_where;                  ///< config location of gyro_link, for build errors
  std::vector<std::string> locked_joints;  ///< welded at q = 0 (docs/model.md §7.6 simplification)
  std::string locked_where;
  std::vector<ServoConfig> servos;
  EyeVersionConfig eye_version;
};

/// Reads a body config mapping. Throws ConfigError (file:line: key ...) on any bad value.
BodyConfig ReadBodyConfig(const ConfigNode& root);
/// Loads and reads a file; a relative `urdf:` is taken relative to the file's directory.
BodyConfig LoadBodyConfigFile(const std::filesystem::path& file);

}  // namespace vorloop::body
