// The body engine: a URDF tree as a Simbody multibody system, driven by per-joint PID servos.
//
// Phase 2 of loading (phase 1 is ParseUrdfFile): BodyPlant::Build turns the plain URDF structs and
// the body config into a Simbody system. Revolute/continuous joints become Pin mobilizers,
// prismatic ones Slider mobilizers; fixed and *locked* joints are welds, and welded links are
// merged into their moving ancestor's rigid body (a locked joint stays in the joint list at q = 0;
// it is locked by configuration, never deleted from the URDF). Forces: gravity, the URDF viscous
// damping −b·q̇ and the servo/effort torques, held constant over each physics step. Joint limits
// are hard stops.
//
// Time is integer: one physics step h = config.physics_step_ns (1 ms), one window = window_steps
// steps (10 ms). Per physics step k (docs/model.md §7.5), with the state at the start of the step:
//   1. each servo computes τ from (q, q̇) (position or velocity PID, clipped to ±torque limit);
//   2. q̈ = M(q)⁻¹ (τ + τ_gravity − b·q̇ − c(q, q̇));
//   3. q̇ ← q̇ + h·q̈,  q ← q + h·q̇   (semi-implicit Euler, docs/model.md §7.6), or (option) Simbody's
//      error-controlled RK-Merson over [t_k, t_k + h] with τ held;
//   4. hard stops: q outside [lower, upper] is put back on the limit, and an outward q̇ is zeroed.
// Step 2 is Simbody's forward dynamics at every step (integrator semi_implicit_euler, the
// reference) or M and the bias forces evaluated once per window (semi_implicit_euler_window: exact
// when they are constant, as for the VOR head's parallel yaw axes; allocation-free, ~10x faster).
//
// Ownership and threads: the plant is immutable after Build and may be shared by threads; all
// mutable data is in a BodyState (Simbody State + servo memory), which is a plain value: copying
// it is a checkpoint, assigning it back restores the run bit for bit. Nothing uses wall-clock time.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#if __cplusplus >= 202002L
#include <span>
#endif
#include <string>
#include <string_view>
#include <vector>

#include "body_server/body_config.h"
#include "body_server/urdf_model.h"

namespace vorloop::body {

/// What a command sets. Position/velocity go through the joint's PID servo (docs/model.md §7.5);
/// the first velocity command switches a joint to velocity mode, a position command back to
/// position mode; every command is held until the next one. Effort applies the torque (N·m)
/// directly, bypassing the servo, and is also held.
enum class CommandMode : uint8_t { kPosition, kVelocity, kEffort };

/// One joint command. `joint` is an index from BodyPlant::joint_index() (virtual joints included).
struct JointCommand {
  int joint{-1};
  CommandMode mode{CommandMode::kVelocity};
  double value{0.0};  ///< rad, rad/s or N·m (m, m/s, N for prismatic joints)
};

/// One sensor sample (docs/model.md §7.5). Indexed like BodyPlant::joint_names(): the movable URDF
/// joints in file order (locked ones included, at 0), then eye_version and eye_vergence if
/// configured.
struct JointState {
  int64_t window{-1};            ///< index of the window this sample ends
  int64_t sample_step{0};        ///< physics steps since t = 0 at which (q, q̇) were sampled
  std::vector<double> position;  ///< rad (m)
  std::vector<double> velocity;  ///< rad/s (m/s)
  std::vector<double> effort;  ///< N·m (N): servo/effort torque of the step starting at the sample
  /// Angular velocity of the gyro link relative to the world, expressed in the gyro link frame
  /// (rad/s); zero if no gyro_link is configured. The vestibular signal option.
  std::array<double, 3> w_WG_G_rad_s{0.0, 0.0, 0.0};
};

/// All mutable state of one body run (the State half of the Model/State split; BodyPlant is the
/// Model): the Simbody State (q, q̇, time, the held servo torques) plus the servo memory (modes,
/// targets, PID integrators). A value type: copy = checkpoint, assignment = restore (both
/// allocate; not for the loop). Opaque so that this header compiles without Simbody (Simbody
/// 3.7's headers do not compile as C++20, see docs/body.md); BodyStateImage is its plain-data form.
class BodyState {
 public:
  BodyState();
  ~BodyState();
  BodyState(const BodyState& other);
  BodyState& operator=(const BodyState& other);
  BodyState(BodyState&& other) noexcept;
  BodyState& operator=(BodyState&& other) noexcept;

  /// Physics steps taken since t = 0, and windows completed.
  int64_t step() const;
  int64_t window() const;

  struct Impl;  // defined in body_plant.cpp

 private:
  friend class BodyPlant;
  std::unique_ptr<Impl> impl_;
};

/// A BodyState as plain data, for checkpoint files (body_server/body_state_io.h). Sized for one
/// plant by BodyPlant::MakeStateImage. "Movable joints" are the URDF joints that are not fixed
/// (locked ones included), in file order: the first num_movable_joints() of joint_names().
/// Everything else in a BodyState is per-window scratch (the frozen mass matrix and bias forces of
/// the fast path, the RK integrator, which is re-initialised every physics step) or is derived from
/// these fields (the Simbody cache; the held torques of Force::DiscreteForces, = tau_N_m).
struct BodyStateImage {
  int64_t step{0};        ///< physics steps since t = 0 (= window · window_steps between windows)
  int64_t window{0};      ///< windows completed = the next window to simulate
  double time_s{0.0};     ///< Simbody time, s (= step · h, checked)
  std::vector<double> q;  ///< Simbody generalized coordinates, rad (m), in Simbody's q order
  std::vector<double> u;  ///< Simbody generalized speeds, rad/s (m/s), in Simbody's u order
  std::vector<double> z;  ///< Simbody auxiliary states (none for the current force elements)
  // Per movable joint:
  std::vector<uint8_t> mode;            ///< held CommandMode: 0 position, 1 velocity, 2 effort
  std::vector<double> target;           ///< held set point: rad, rad/s or N·m (m, m/s, N) by mode
  std::vector<double> position_i_acc;   ///< position PID ∫e dt, rad·s
  std::vector<double> position_e_prev;  ///< position PID error of the last step, rad
  std::vector<double> velocity_i_acc;   ///< velocity PID ∫e dt, rad
  std::vector<double> velocity_e_prev;  ///< velocity PID error of the last step, rad/s
  std::vector<double> tau_N_m;          ///< servo/effort torque of the last physics step, N·m (N)
};

/// Why a BodyStateImage does not fit a plant: the field, what the plant expects, what was found.
struct StateImageProblem {
  std::string field;
  std::string expected;
  std::string found;
};

class BodyPlant {
 public:
  /// Builds the Simbody system. Throws ConfigError for config entries naming unknown joints or
  /// links (the message lists the known ones) or inconsistent ones (a locked servo, ...).
  static std::unique_ptr<BodyPlant> Build(const UrdfModel& urdf, const BodyConfig& config);

  ~BodyPlant();
  BodyPlant(const BodyPlant&) = delete;
  BodyPlant& operator=(const BodyPlant&) = delete;

  /// Index of a joint (URDF movable joint or virtual joint). Throws std::invalid_argument
  /// "no joint 'x'; known: ..." for unknown names.
  int joint_index(std::string_view name) const;
  const std::vector<std::string>& joint_names() const;
  int num_joints() const { return static_cast<int>(joint_names().size()); }
  bool is_locked(int joint) const;
  const BodyConfig& config() const;
  int64_t physics_step_ns() const { return config().physics_step_ns; }
  int window_steps() const { return config().window_steps; }

  /// The state at t = 0: all joints at q = 0, q̇ = 0, servoed joints in position mode, target 0.
  BodyState MakeInitialState() const;
  /// A JointState with its vectors sized for this plant (allocates; call once).
  JointState MakeJointState() const;

  /// Applies the commands of the coming window (held until replaced). Returns false if any
  /// command was rejected (index out of range, locked joint, non-finite value, effort on a
  /// virtual joint, position/velocity on a joint without servo); the valid ones are still
  /// applied. Loop-safe: no allocation, no throw.
  [[nodiscard]] bool ApplyCommands(const JointCommand* commands, size_t count,
                                   BodyState* state) const;
#if __cplusplus >= 202002L
  [[nodiscard]] bool ApplyCommands(std::span<const JointCommand> commands, BodyState* state) const {
    return ApplyCommands(commands.data(), commands.size(), state);
  }
#endif

  /// Advances one window (window_steps physics steps) and fills `sample` (sized by
  /// MakeJointState) with the state after window_steps − joint_state_lag_steps steps.
  /// No lock, no throw, no wall clock. semi_implicit_euler_window allocates nothing; the
  /// per-step reference and the RK option allocate small blocks inside Simbody.
  void AdvanceWindow(BodyState* state, JointState* sample) const;

  /// The per-window call of the body server: ApplyCommands(window k) + AdvanceWindow.
  bool StepWindow(const JointCommand* commands, size_t count, BodyState* state,
                  JointState* sample) const {
    const bool ok = ApplyCommands(commands, count, state);
    AdvanceWindow(state, sample);
    return ok;
  }
#if __cplusplus >= 202002L
  bool StepWindow(std::span<const JointCommand> commands, BodyState* state,
                  JointState* sample) const {
    return StepWindow(commands.data(), commands.size(), state, sample);
  }
#endif

  /// Number of movable URDF joints (locked ones included): the per-joint size of BodyStateImage.
  int num_movable_joints() const;
  /// Number of Simbody generalized coordinates, speeds and auxiliary states of the system.
  int num_q() const;
  int num_u() const;
  int num_z() const;

  /// A BodyStateImage with its vectors sized for this plant (allocates; call once).
  BodyStateImage MakeStateImage() const;
  /// Copies `state` into `image` (no allocation if `image` comes from MakeStateImage).
  void ExportState(const BodyState& state, BodyStateImage* image) const;
  /// Checks that `image` is a state of this plant between two windows: vector sizes, step =
  /// window · window_steps, time = step · h, and modes that the joint can hold (position/velocity
  /// only on a servoed joint, effort on locked ones). Returns the first problem, or nothing.
  std::optional<StateImageProblem> CheckStateImage(const BodyStateImage& image) const;
  /// A new state equal to `image`: the run continues bit for bit as from the exported state.
  /// Throws std::invalid_argument (with the CheckStateImage problem) for an image it rejects.
  BodyState ImportState(const BodyStateImage& image) const;

  /// Test/setup helpers (not for the loop): set one movable joint's coordinate or speed.
  void SetPosition(int joint, double q, BodyState* state) const;
  void SetVelocity(int joint, double u, BodyState* state) const;
  /// Kinetic plus gravitational potential energy, J (allocates a State copy).
  double CalcMechanicalEnergy(const BodyState& state) const;

 private:
  struct Impl;  // the Simbody system and the joint tables, defined in body_plant.cpp
  explicit BodyPlant(std::unique_ptr<const Impl> impl);
  std::unique_ptr<const Impl> impl_;
};

}  // namespace vorloop::body
