#include "body_server/body_plant.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <map>
#include <stdexcept>

#include <Simbody.h>

namespace vorloop::body {
namespace {

using SimTK::MobilizedBody;
using SimTK::Rotation;
using SimTK::Stage;
using SimTK::Transform;
using SimTK::Vec3;

constexpr std::string_view kVersion = "eye_version";
constexpr std::string_view kVergence = "eye_vergence";
// A joint this close to a limit touches its stop. RK-Merson's step under a held stop force ends a
// few µrad inside the stop; counting that as free let the next step hit the stop again, every
// other step, each time with an impulse on the coupled joints (the eyes).
constexpr double kStopContact_rad = 1e-5;

Transform ToTransform(const UrdfPose& X) {
  const SimTK::Quaternion quat(X.quat_wxyz[0], X.quat_wxyz[1], X.quat_wxyz[2], X.quat_wxyz[3]);
  return Transform(Rotation(quat), Vec3(X.p_m[0], X.p_m[1], X.p_m[2]));
}

// Mass properties about the link origin, in the link frame, from the URDF inertial (about the COM,
// in the inertial frame I).
SimTK::MassProperties ToMassProperties(const UrdfLink& link) {
  const Transform X_LI = ToTransform(link.X_LI);
  const auto& in = link.inertia_kg_m2;         // ixx, iyy, izz, ixy, ixz, iyz
  const SimTK::Mat33 I_I(in[0], in[3], in[4],  //
                         in[3], in[1], in[5],  //
                         in[4], in[5], in[2]);
  const SimTK::Mat33 I_L = X_LI.R().asMat33() * I_I * X_LI.R().transpose().asMat33();
  const Vec3 p_LoCm = X_LI.p();
  // Element access I_L(r, c): Simbody's row view I_L[r] reinterprets a strided row over the matrix
  // storage, which UBSan reports as undefined behaviour (found by tests/fuzz).
  const SimTK::Inertia I_com(
      SimTK::SymMat33(I_L(0, 0), I_L(1, 0), I_L(1, 1), I_L(2, 0), I_L(2, 1), I_L(2, 2)));
  return SimTK::MassProperties(link.mass_kg, p_LoCm,
                               I_com.shiftFromMassCenter(-p_LoCm, link.mass_kg));
}

void AddVisuals(const UrdfLink& link, const Transform& X_BL, SimTK::Body* body) {
  for (const UrdfVisual& v : link.visuals) {
    const Transform X_BV = X_BL * ToTransform(v.X_LV);
    const Vec3 color(v.rgba[0], v.rgba[1], v.rgba[2]);
    switch (v.shape) {
      case UrdfShape::kSphere:
        body->addDecoration(X_BV, SimTK::DecorativeSphere(v.size_m[0]).setColor(color));
        break;
      case UrdfShape::kBox:
        body->addDecoration(X_BV,
                            SimTK::DecorativeBrick(Vec3(v.size_m[0], v.size_m[1], v.size_m[2]) / 2)
                                .setColor(color));
        break;
      case UrdfShape::kCylinder:  // URDF cylinders run along z, Simbody's along y
        body->addDecoration(
            X_BV * Transform(Rotation(SimTK::Pi / 2, SimTK::XAxis)),
            SimTK::DecorativeCylinder(v.size_m[0], v.size_m[1] / 2).setColor(color));
        break;
      case UrdfShape::kMesh:  // meshes are not loaded (drawing only; see docs/body.md)
        break;
    }
  }
}

[[noreturn]] void FailConfig(const std::string& where, const std::string& message) {
  throw ConfigError(where + ": " + message);
}

}  // namespace

struct BodyState::Impl {
  enum class Mode : uint8_t { kPosition, kVelocity, kEffort };
  struct Pid {
    double i_acc{0.0};   // ∫e dt
    double e_prev{0.0};  // error of the previous evaluation
  };
  SimTK::State state_;
  // Per movable joint (index = joint index):
  std::vector<Mode> mode_;
  std::vector<double> target_;  // rad, rad/s or N·m depending on mode_
  // separate PID memories per mode, never reset (docs/model.md §7.5)
  std::vector<Pid> position_pid_;
  std::vector<Pid> velocity_pid_;
  std::vector<double> tau_N_m_;  // torque applied during the current/last step
  // Working copies of q and u during a window (the SimTK::State is updated at the window end).
  std::vector<double> q_, u_;
  // Fast path (semi_implicit_euler_window): frozen dynamics of the current window, sized once.
  std::vector<double> chol_;  // mass matrix M, then its Cholesky factor L (row-major n×n), kg·m²
  std::vector<double> bias_;  // c(q, u) − τ_gravity, N·m
  // Per mobilized body, about the ground origin, in G: composite spatial inertia, composite
  // inertial-minus-gravity force, hinge column.
  std::vector<SimTK::SpatialInertia> inertia_O_;
  std::vector<SimTK::SpatialVec> force_O_, hinge_O_;
  std::vector<double> udot_;  // scratch: forces, then q̈
  // Hard stops (ProjectOntoStops): per movable joint the stop it rests on (+1 upper, −1 lower, 0
  // none) and the stop's generalized force (N·m) or impulse (N·m·s); one column of M⁻¹ (scratch).
  std::vector<int8_t> stop_side_;
  std::vector<double> stop_lambda_;
  std::vector<double> minv_col_;
  // RK option only: Simbody's integrator, re-initialised from state_ every physics step, so it
  // carries nothing between steps (copies of a BodyState may share it; one thread at a time).
  std::shared_ptr<SimTK::Integrator> rk_;
  int64_t step_{0};
  int64_t window_{0};
};

struct BodyPlant::Impl {
  struct Joint {
    std::string name;
    bool locked{false};
    bool has_limits{false};
    double lower{0.0}, upper{0.0};
    double damping{0.0};  // N·m·s/rad
    int servo{-1};        // index into config_.servos, or -1 (passive)
    SimTK::MobilizedBodyIndex mobod;
    SimTK::QIndex q;  // invalid for locked joints
    SimTK::UIndex u;
  };
  using State = BodyState::Impl;

  Impl(const UrdfModel& urdf, const BodyConfig& config);
  int joint_index(std::string_view name) const;
  int num_joints() const { return static_cast<int>(joint_names_.size()); }
  void InitState(State* s) const;
  bool ApplyCommands(const JointCommand* commands, size_t count, State* state) const;
  void ComputeTorques(State* state) const;
  int FindStops(State* state) const;
  template <class MinvColumn>
  void ProjectOntoStops(State* state, double* x, MinvColumn&& minv_column) const;
  template <class MinvColumn>
  void ApplyHardStops(State* state, MinvColumn&& minv_column) const;
  const double* FrozenMinvColumn(State* state, int u) const;
  void LoadBuffers(State* state) const;
  void StoreBuffers(State* state) const;
  void HoldTorques(State* state, const double* extra_N_m = nullptr) const;
  SimTK::Vec3 CalcGyro(const SimTK::State& s) const;
  void StepExact(State* state, JointState* sample) const;
  void FreezeDynamics(State* state) const;
  void StepFrozen(State* state, JointState* sample) const;
  void Sample(const State& state, const SimTK::Vec3& w_WG_G, JointState* out) const;
  void AdvanceWindow(State* state, JointState* sample) const;

  BodyConfig config_;
  double h_s_{0.001};
  SimTK::MultibodySystem system_;
  SimTK::SimbodyMatterSubsystem matter_;
  SimTK::GeneralForceSubsystem forces_;
  SimTK::Force::DiscreteForces discrete_;
  std::vector<Joint> joints_;             // movable URDF joints, file order
  std::vector<std::string> joint_names_;  // joints_ names, then the virtual ones
  int version_index_{-1}, vergence_index_{-1};
  int left_eye_{-1}, right_eye_{-1};
  std::vector<int> parent_of_body_;      // per mobilized body: parent's index (0 = Ground)
  std::vector<int> u_of_body_;           // per mobilized body: its (single) u index
  SimTK::MobilizedBodyIndex gyro_body_;  // body carrying the gyro link (may be Ground)
  SimTK::Rotation R_CG_;                 // gyro link frame in that body's frame
  SimTK::State default_state_;
};

BodyPlant::Impl::Impl(const UrdfModel& urdf, const BodyConfig& config)
    : config_(config),
      h_s_(static_cast<double>(config.physics_step_ns) * 1e-9),
      matter_(system_),
      forces_(system_),
      discrete_(forces_, matter_) {
  const std::string urdf_name = urdf.source.empty() ? urdf.name : urdf.source;
  auto movable_names = [&] {
    std::string names;
    for (const UrdfJoint& j : urdf.joints) {
      if (j.type != UrdfJointType::kFixed) names += (names.empty() ? "" : ", ") + j.name;
    }
    return names;
  };
  auto find_movable = [&](const std::string& name, const std::string& where) -> const UrdfJoint& {
    const int i = urdf.FindJoint(name);
    if (i < 0) {
      FailConfig(where, "no joint '" + name + "' in " + urdf_name + "; known: " + movable_names());
    }
    if (urdf.joints[i].type == UrdfJointType::kFixed) {
      FailConfig(where, "joint '" + name + "' is a fixed joint in " + urdf_name +
                            "; only movable joints can be " + "locked, servoed or paired");
    }
    return urdf.joints[i];
  };

  std::map<std::string, bool> locked;
  for (const std::string& name : config.locked_joints) {
    find_movable(name, config.locked_where);
    locked[name] = true;
  }
  std::map<std::string, int> servo_of;
  for (size_t i = 0; i < config.servos.size(); ++i) {
    const ServoConfig& s = config.servos[i];
    find_movable(s.joint, s.where);
    if (locked.count(s.joint)) FailConfig(s.where, "joint '" + s.joint + "' is locked");
    servo_of[s.joint] = static_cast<int>(i);
  }
  for (const UrdfJoint& j : urdf.joints) {
    if (j.name == kVersion || j.name == kVergence) {
      throw UrdfError(urdf_name + ":" + std::to_string(j.line) + ": joint '" + j.name +
                      "': this name is reserved for the virtual eye joints");
    }
  }

  // Joints in tree order (parents first); the checker guaranteed a tree.
  std::vector<const UrdfJoint*> order;
  {
    std::map<std::string, bool> reached{{urdf.links[urdf.root_link].name, true}};
    std::vector<const UrdfJoint*> pending;
    for (const UrdfJoint& j : urdf.joints) pending.push_back(&j);
    while (!pending.empty()) {
      const size_t before = pending.size();
      for (auto it = pending.begin(); it != pending.end();) {
        if (!reached.count((*it)->parent)) {
          ++it;
          continue;
        }
        reached[(*it)->child] = true;
        order.push_back(*it);
        it = pending.erase(it);
      }
      if (pending.size() == before) {
        throw UrdfError(urdf_name + ": joint '" + pending.front()->name +
                        "' cannot be reached from the root link");
      }
    }
  }

  // Welded links (fixed or locked joints) are merged into the nearest moving ancestor, their
  // "carrier" (or Ground): one rigid body per moving joint. This is exact for rigid welds and
  // keeps the per-step cost proportional to the moving joints only.
  struct Carried {
    std::string carrier;  // link name of the carrier body ("" = Ground)
    Transform X_CL;       // link frame in the carrier frame
  };
  std::map<std::string, Carried> carried{{urdf.links[urdf.root_link].name, {"", Transform()}}};
  std::map<std::string, SimTK::MassProperties> mass_of;  // per carrier, about its origin
  std::map<std::string, SimTK::Body::Rigid> body_of;
  auto is_moving = [&](const UrdfJoint& j) {
    return j.type != UrdfJointType::kFixed && !locked.count(j.name);
  };
  for (const UrdfJoint* j : order) {
    const Carried& parent = carried.at(j->parent);
    carried[j->child] = is_moving(*j) ? Carried{j->child, Transform()}
                                      : Carried{parent.carrier, parent.X_CL * ToTransform(j->X_PJ)};
  }
  for (const UrdfLink& link : urdf.links) {
    const Carried& c = carried.at(link.name);
    if (c.carrier.empty()) continue;  // welded to the world: no dynamics
    SimTK::MassProperties m;
    try {
      m = ToMassProperties(link).calcTransformedMassProps(~c.X_CL);
    } catch (const std::exception& e) {
      throw UrdfError(urdf_name + ":" + std::to_string(link.line) + ": link '" + link.name +
                      "': invalid mass/inertia (" + e.what() + ")");
    }
    if (mass_of.count(c.carrier)) {
      const SimTK::MassProperties& a = mass_of.at(c.carrier);
      const double total = a.getMass() + m.getMass();
      const Vec3 com =
          total > 0 ? (a.getMass() * a.getMassCenter() + m.getMass() * m.getMassCenter()) / total
                    : Vec3(0);
      mass_of[c.carrier] = SimTK::MassProperties(total, com, a.getInertia() + m.getInertia());
    } else {
      mass_of[c.carrier] = m;
    }
  }
  for (const auto& [carrier, m] : mass_of) body_of[carrier] = SimTK::Body::Rigid(m);
  for (const UrdfLink& link : urdf.links) {
    const Carried& c = carried.at(link.name);
    if (!c.carrier.empty()) AddVisuals(link, c.X_CL, &body_of.at(c.carrier));
  }

  system_.setUpDirection(SimTK::ZAxis);
  SimTK::Force::Gravity(
      forces_, matter_,
      Vec3(config.gravity_m_s2[0], config.gravity_m_s2[1], config.gravity_m_s2[2]));
  std::map<std::string, SimTK::MobilizedBodyIndex> mobod_of{{"", SimTK::GroundIndex}};
  std::map<std::string, size_t> joint_slot;
  for (const UrdfJoint* jp : order) {
    const UrdfJoint& j = *jp;
    joint_slot[j.name] = static_cast<size_t>(jp - urdf.joints.data());
    SimTK::MobilizedBodyIndex index;
    if (is_moving(j)) {
      const Carried& parent = carried.at(j.parent);
      MobilizedBody& parent_body = matter_.updMobilizedBody(mobod_of.at(parent.carrier));
      const Transform X_CJ = parent.X_CL * ToTransform(j.X_PJ);  // joint frame in parent carrier
      const SimTK::UnitVec3 axis(Vec3(j.axis_J[0], j.axis_J[1], j.axis_J[2]));
      const SimTK::Body::Rigid& body = body_of.at(j.child);
      if (j.type == UrdfJointType::kPrismatic) {
        const Rotation R_JM(axis, SimTK::XAxis);  // a Slider moves along M's x axis
        index = MobilizedBody::Slider(parent_body, X_CJ * Transform(R_JM), body, Transform(R_JM))
                    .getMobilizedBodyIndex();
      } else {
        const Rotation R_JM(axis, SimTK::ZAxis);  // a Pin turns about M's z axis
        index = MobilizedBody::Pin(parent_body, X_CJ * Transform(R_JM), body, Transform(R_JM))
                    .getMobilizedBodyIndex();
      }
      mobod_of[j.child] = index;
      if (j.damping > 0.0) {
        SimTK::Force::MobilityLinearDamper(forces_, matter_.getMobilizedBody(index),
                                           SimTK::MobilizerUIndex(0), j.damping);
      }
    }
    if (j.type == UrdfJointType::kFixed) continue;
    Joint joint;
    joint.name = j.name;
    joint.locked = !is_moving(j);
    joint.has_limits = j.has_limits;
    joint.lower = j.lower;
    joint.upper = j.upper;
    joint.damping = j.damping;
    joint.servo = servo_of.count(j.name) ? servo_of.at(j.name) : -1;
    joint.mobod = index;
    joints_.push_back(std::move(joint));
  }
  // Keep the file order of the joints for the joint list.
  std::sort(joints_.begin(), joints_.end(), [&](const Joint& a, const Joint& b) {
    return joint_slot.at(a.name) < joint_slot.at(b.name);
  });
  for (const Joint& j : joints_) joint_names_.push_back(j.name);

  if (config.eye_version.enabled) {
    const EyeVersionConfig& e = config.eye_version;
    for (const std::string* name : {&e.left_joint, &e.right_joint}) {
      find_movable(*name, e.where);
      if (locked.count(*name)) FailConfig(e.where, "eye joint '" + *name + "' is locked");
      if (!servo_of.count(*name)) {
        FailConfig(e.where, "eye joint '" + *name + "' has no servo (add it under 'servos')");
      }
    }
    if (e.left_joint == e.right_joint) FailConfig(e.where, "left and right are the same joint");
    left_eye_ = joint_index(e.left_joint);
    right_eye_ = joint_index(e.right_joint);
    version_index_ = num_joints();
    joint_names_.emplace_back(kVersion);
    vergence_index_ = num_joints();
    joint_names_.emplace_back(kVergence);
  }
  if (!config.gyro_link.empty()) {
    if (!carried.count(config.gyro_link)) {
      std::string names;
      for (const UrdfLink& l : urdf.links) names += (names.empty() ? "" : ", ") + l.name;
      FailConfig(config.gyro_where,
                 "no link '" + config.gyro_link + "' in " + urdf_name + "; known: " + names);
    }
    const Carried& c = carried.at(config.gyro_link);
    gyro_body_ = mobod_of.at(c.carrier);
    R_CG_ = c.X_CL.R();
  }

  default_state_ = system_.realizeTopology();
  system_.realizeModel(default_state_);
  for (Joint& j : joints_) {
    if (j.locked) continue;
    const MobilizedBody& b = matter_.getMobilizedBody(j.mobod);
    j.q = b.getFirstQIndex(default_state_);
    j.u = b.getFirstUIndex(default_state_);
  }
  system_.realize(default_state_, Stage::Instance);
  const int nb = matter_.getNumBodies();
  parent_of_body_.assign(static_cast<size_t>(nb), 0);
  u_of_body_.assign(static_cast<size_t>(nb), -1);
  for (SimTK::MobilizedBodyIndex b(1); b < nb; ++b) {
    const MobilizedBody& body = matter_.getMobilizedBody(b);
    parent_of_body_[b] = body.getParentMobilizedBody().getMobilizedBodyIndex();
    u_of_body_[b] = body.getFirstUIndex(default_state_);  // welds were merged: one u per body
  }
  // A moving joint whose child subtree has no inertia about its axis makes M singular (q̈ would be
  // NaN). Check it once here, at q = 0, so that such a URDF is rejected with a clear message.
  State probe;
  InitState(&probe);
  FreezeDynamics(&probe);
  const int n = static_cast<int>(probe.u_.size());
  for (const Joint& j : joints_) {
    if (j.locked) continue;
    const double d = probe.chol_[j.u * n + j.u];
    if (!std::isfinite(d) || d <= 1e-9) {
      throw UrdfError(urdf_name + ": joint '" + j.name +
                      "' moves links with no mass or inertia about its axis (singular mass "
                      "matrix); give the child link an <inertial>");
    }
  }
}

int BodyPlant::Impl::joint_index(std::string_view name) const {
  for (size_t i = 0; i < joint_names_.size(); ++i) {
    if (joint_names_[i] == name) return static_cast<int>(i);
  }
  std::string known;
  for (const std::string& n : joint_names_) known += (known.empty() ? "" : ", ") + n;
  throw std::invalid_argument("no joint '" + std::string(name) + "'; known: " + known);
}

bool BodyPlant::Impl::ApplyCommands(const JointCommand* commands, size_t count,
                                    State* state) const {
  using Mode = State::Mode;
  bool ok = true;
  const SimTK::Vector& q = state->state_.getQ();
  const SimTK::Vector& u = state->state_.getU();
  for (size_t n = 0; n < count; ++n) {
    const JointCommand& c = commands[n];
    if (c.joint < 0 || c.joint >= num_joints() || !std::isfinite(c.value)) {
      ok = false;
      continue;
    }
    if (c.joint == version_index_ || c.joint == vergence_index_) {
      if (c.mode == CommandMode::kEffort) {
        ok = false;
        continue;
      }
      const Joint& l = joints_[left_eye_];
      const Joint& r = joints_[right_eye_];
      const bool velocity = c.mode == CommandMode::kVelocity;
      const double x_l = velocity ? u[l.u] : q[l.q];
      const double x_r = velocity ? u[r.u] : q[r.q];
      double target_l = 0.0, target_r = 0.0;
      if (c.joint == version_index_) {
        // docs/model.md §7.4: both pans get ω (default), or ω ± current vergence/2
        // (preserve_vergence).
        const double half_vergence =
            (velocity && !config_.eye_version.preserve_vergence) ? 0.0 : (x_l - x_r) / 2;
        target_l = c.value + half_vergence;
        target_r = c.value - half_vergence;
      } else {
        const double version = (x_l + x_r) / 2;
        target_l = version + c.value / 2;
        target_r = version - c.value / 2;
      }
      const Mode mode = velocity ? Mode::kVelocity : Mode::kPosition;
      state->mode_[left_eye_] = state->mode_[right_eye_] = mode;
      state->target_[left_eye_] = target_l;
      state->target_[right_eye_] = target_r;
      continue;
    }
    const Joint& j = joints_[c.joint];
    if (j.locked || (c.mode != CommandMode::kEffort && j.servo < 0)) {
      ok = false;
      continue;
    }
    state->mode_[c.joint] = c.mode == CommandMode::kPosition   ? Mode::kPosition
                            : c.mode == CommandMode::kVelocity ? Mode::kVelocity
                                                               : Mode::kEffort;
    state->target_[c.joint] = c.value;
  }
  return ok;
}

// docs/model.md §7.5: e = measured − target; I ← I + h·e; i_term = K_i·I clamped to [i_min, i_max]
// (and I set back to i_limit/K_i); d_term = K_d·(e − e_prev)/h; τ = −(K_p·e + i_term + d_term),
// clipped. Reads q, u from the state's buffers q_/u_ (start of the step); writes tau_N_m_.
void BodyPlant::Impl::ComputeTorques(State* state) const {
  for (size_t i = 0; i < joints_.size(); ++i) {
    const Joint& j = joints_[i];
    if (j.locked) continue;
    double tau = 0.0;
    if (state->mode_[i] == State::Mode::kEffort) {
      tau = state->target_[i];
      if (j.servo >= 0) {
        const double limit = config_.servos[j.servo].torque_limit_N_m;
        tau = std::clamp(tau, -limit, limit);
      }
    } else {
      const ServoConfig& servo = config_.servos[j.servo];
      const bool position = state->mode_[i] == State::Mode::kPosition;
      const PidGains& g = position ? servo.position : servo.velocity;
      State::Pid& pid = position ? state->position_pid_[i] : state->velocity_pid_[i];
      const double e = (position ? state->q_[j.q] : state->u_[j.u]) - state->target_[i];
      pid.i_acc += h_s_ * e;
      double i_term = g.ki * pid.i_acc;
      if (i_term > servo.i_max_N_m) {
        i_term = servo.i_max_N_m;
        pid.i_acc = servo.i_max_N_m / g.ki;
      } else if (i_term < servo.i_min_N_m) {
        i_term = servo.i_min_N_m;
        pid.i_acc = servo.i_min_N_m / g.ki;
      }
      const double d_term = g.kd * (e - pid.e_prev) / h_s_;
      pid.e_prev = e;
      tau = std::clamp(-(g.kp * e + i_term + d_term), -servo.torque_limit_N_m,
                       servo.torque_limit_N_m);
    }
    state->tau_N_m_[i] = tau;
  }
}

// Hard stops (docs/body.md, "Hard stops"). A stop is a one-sided constraint on its own joint
// only: the force or impulse it exerts is a generalized force at that joint, and it reaches every
// coupled joint through M⁻¹ exactly as a motor torque would. (Setting only the stopped joint's
// speed or acceleration to zero, as this code once did, is not a force at all: a neck pushed into
// its stop by its servo kept giving the eyes the reaction of the neck torque every step, with no
// stop torque to cancel it, and the eyes were dragged to their limit while the head stood still.)

// Marks the joints that rest on a stop (q on, past or within 10 µrad of a limit) in stop_side_;
// returns how many.
int BodyPlant::Impl::FindStops(State* state) const {
  int count = 0;
  for (size_t i = 0; i < joints_.size(); ++i) {
    const Joint& j = joints_[i];
    int8_t side = 0;
    if (!j.locked && j.has_limits) {
      const double q = state->q_[j.q];
      side = q >= j.upper - kStopContact_rad ? 1 : q <= j.lower + kStopContact_rad ? -1 : 0;
    }
    state->stop_side_[i] = side;
    state->stop_lambda_[i] = 0.0;
    count += side != 0;
  }
  return count;
}

// Projected Gauss-Seidel over the stops marked by FindStops: x (generalized accelerations, or
// speeds) ← x + M⁻¹·λ with one λ per stop, such that no stopped joint moves outward and every stop
// only pushes inward (λ·side ≤ 0). `minv_column(u)` returns column u of M⁻¹ (n values). The result
// λ is left in stop_lambda_ (N·m for accelerations, N·m·s for speeds). A binding stop's own x is
// set to exactly 0, so a joint resting on its stop reports a speed of exactly 0.
template <class MinvColumn>
void BodyPlant::Impl::ProjectOntoStops(State* state, double* x, MinvColumn&& minv_column) const {
  const int n = static_cast<int>(state->u_.size());
  constexpr int kMaxPasses = 32;  // one pass is exact for a single stop or decoupled stops
  for (int pass = 0; pass < kMaxPasses; ++pass) {
    double largest_change = 0.0, largest_x = 0.0;
    for (size_t i = 0; i < joints_.size(); ++i) {
      const int side = state->stop_side_[i];
      if (side == 0) continue;
      const int uj = joints_[i].u;
      const double* c = minv_column(uj);
      double lambda = state->stop_lambda_[i] - x[uj] / c[uj];  // the λ that zeroes x_j
      if (lambda * side > 0.0) lambda = 0.0;                   // a stop cannot pull
      const double d = lambda - state->stop_lambda_[i];
      if (d == 0.0) continue;
      state->stop_lambda_[i] = lambda;
      for (int k = 0; k < n; ++k) x[k] += d * c[k];
      largest_change = std::max(largest_change, std::abs(d * c[uj]));
      largest_x = std::max(largest_x, std::abs(x[uj]));
    }
    if (largest_change <= 1e-12 * (1.0 + largest_x)) break;
  }
  for (size_t i = 0; i < joints_.size(); ++i) {
    if (state->stop_side_[i] != 0 && state->stop_lambda_[i] != 0.0) x[joints_[i].u] = 0.0;
  }
}

// After the position update: a coordinate past a limit is put back on it, and an impulse at that
// joint stops its outward speed (acting on the coupled joints through M⁻¹, like a real stop).
template <class MinvColumn>
void BodyPlant::Impl::ApplyHardStops(State* state, MinvColumn&& minv_column) const {
  bool any = false;
  for (const Joint& j : joints_) {
    if (j.locked || !j.has_limits) continue;
    double& q = state->q_[j.q];
    if (q > j.upper) {
      q = j.upper;
      any = true;
    } else if (q < j.lower) {
      q = j.lower;
      any = true;
    } else if (q >= j.upper - kStopContact_rad || q <= j.lower + kStopContact_rad) {
      any = true;
    }
  }
  if (!any || FindStops(state) == 0) return;
  ProjectOntoStops(state, state->u_.data(), minv_column);
  for (size_t i = 0; i < joints_.size(); ++i) {  // a joint resting on its stop is on it exactly
    const Joint& j = joints_[i];
    if (state->stop_side_[i] != 0 && state->u_[j.u] == 0.0)
      state->q_[j.q] = state->stop_side_[i] > 0 ? j.upper : j.lower;
  }
}

// Column u of the frozen M⁻¹ of the window path (Cholesky solve of M·x = e_u; no allocation).
const double* BodyPlant::Impl::FrozenMinvColumn(State* state, int u) const {
  const int n = static_cast<int>(state->u_.size());
  std::vector<double>& x = state->minv_col_;
  std::fill(x.begin(), x.end(), 0.0);
  x[u] = 1.0;
  const std::vector<double>& L = state->chol_;
  for (int r = 0; r < n; ++r) {
    for (int k = 0; k < r; ++k) x[r] -= L[r * n + k] * x[k];
    x[r] /= L[r * n + r];
  }
  for (int r = n - 1; r >= 0; --r) {
    for (int k = r + 1; k < n; ++k) x[r] -= L[k * n + r] * x[k];
    x[r] /= L[r * n + r];
  }
  return x.data();
}

void BodyPlant::Impl::LoadBuffers(State* state) const {
  const SimTK::Vector& q = state->state_.getQ();
  const SimTK::Vector& u = state->state_.getU();
  for (int i = 0; i < q.size(); ++i) state->q_[i] = q[i];
  for (int i = 0; i < u.size(); ++i) state->u_[i] = u[i];
}

void BodyPlant::Impl::StoreBuffers(State* state) const {
  SimTK::State& s = state->state_;
  s.setTime(static_cast<double>(state->step_) * h_s_);  // from the integer step count
  SimTK::Vector& q = s.updQ();
  for (int i = 0; i < q.size(); ++i) q[i] = state->q_[i];
  SimTK::Vector& u = s.updU();
  for (int i = 0; i < u.size(); ++i) u[i] = state->u_[i];
}

// Puts the held torques into the Simbody force subsystem (Force::DiscreteForces).
// `extra_N_m` (per movable joint, may be null) adds the stop forces of the RK path.
void BodyPlant::Impl::HoldTorques(State* state, const double* extra_N_m) const {
  for (size_t i = 0; i < joints_.size(); ++i) {
    if (joints_[i].locked) continue;
    const double tau = state->tau_N_m_[i] + (extra_N_m != nullptr ? extra_N_m[i] : 0.0);
    discrete_.setOneMobilityForce(state->state_, matter_.getMobilizedBody(joints_[i].mobod),
                                  SimTK::MobilizerUIndex(0), tau);
  }
}

// Gyro from a realized (Velocity) Simbody state.
SimTK::Vec3 BodyPlant::Impl::CalcGyro(const SimTK::State& s) const {
  if (!gyro_body_.isValid()) return Vec3(0);
  const MobilizedBody& g = matter_.getMobilizedBody(gyro_body_);
  return ~R_CG_ * (~g.getBodyRotation(s) * g.getBodyAngularVelocity(s));
}

// Reference path, one physics step with Simbody's forward dynamics at the step's own state.
void BodyPlant::Impl::StepExact(State* state, JointState* sample) const {
  SimTK::State& s = state->state_;
  ComputeTorques(state);
  HoldTorques(state);
  const bool euler = config_.integrator == IntegratorKind::kSemiImplicitEuler;
  const int n = static_cast<int>(state->u_.size());
  // Column u of M⁻¹ at the step's start state (Simbody's operator; this path may allocate).
  SimTK::Vector e(n, 0.0), minv_e(n, 0.0);
  auto minv_column = [&](int u) -> const double* {
    e = 0.0;
    e[u] = 1.0;
    matter_.multiplyByMInv(s, e, minv_e);
    for (int k = 0; k < n; ++k) state->minv_col_[k] = minv_e[k];
    return state->minv_col_.data();
  };
  const bool on_stop = FindStops(state) > 0;
  if (!euler && on_stop) {
    // RK: the stop forces that keep the resting joints from accelerating outward at the step's
    // start are held over the step like the servo torques.
    system_.realize(s, Stage::Acceleration);
    const SimTK::Vector& udot = s.getUDot();
    for (int i = 0; i < n; ++i) state->udot_[i] = udot[i];
    ProjectOntoStops(state, state->udot_.data(), minv_column);
    HoldTorques(state, state->stop_lambda_.data());
  }
  system_.realize(s, euler ? Stage::Acceleration : Stage::Velocity);
  // docs/model.md §7.5: before the step
  if (sample != nullptr) Sample(*state, CalcGyro(s), sample);
  if (euler) {
    const SimTK::Vector& udot = s.getUDot();
    for (int i = 0; i < n; ++i) state->udot_[i] = udot[i];
    if (on_stop) ProjectOntoStops(state, state->udot_.data(), minv_column);
    for (int i = 0; i < n; ++i) state->u_[i] += h_s_ * state->udot_[i];
    for (const Joint& j : joints_) {
      if (!j.locked) state->q_[j.q] += h_s_ * state->u_[j.u];
    }
  } else {
    SimTK::Integrator& rk = *state->rk_;
    const double t_end = static_cast<double>(state->step_ + 1) * h_s_;
    rk.initialize(s);
    // The first stepTo after initialize() only reports the start (Simbody 3.7: a stepTo right after
    // initialize() does not advance; docs/build.md).
    while (rk.getTime() < t_end - 1e-9 * h_s_) rk.stepTo(t_end, t_end);
    const SimTK::Vector& q = rk.getState().getQ();
    const SimTK::Vector& u = rk.getState().getU();
    for (int i = 0; i < q.size(); ++i) state->q_[i] = q[i];
    for (int i = 0; i < u.size(); ++i) state->u_[i] = u[i];
    // A joint the stop held at the step's start stays on it: the held force cancels its
    // acceleration only at the start, and the forces that vary within the step (damping of the
    // coupled joints) would let it drift off by µrad and hit the stop again a few steps later.
    if (on_stop) {
      for (size_t i = 0; i < joints_.size(); ++i) {
        if (state->stop_side_[i] == 0 || state->stop_lambda_[i] == 0.0) continue;
        const Joint& j = joints_[i];
        state->q_[j.q] = state->stop_side_[i] > 0 ? j.upper : j.lower;
        const double* c = minv_column(j.u);
        const double d = -state->u_[j.u] / c[j.u];
        for (int k = 0; k < n; ++k) state->u_[k] += d * c[k];
        state->u_[j.u] = 0.0;
      }
    }
  }
  ApplyHardStops(state, minv_column);
  ++state->step_;
  StoreBuffers(state);
}

// Fast path, setup per window: the mass matrix M(q) and the bias forces c(q, u) − τ_gravity(q) at
// the window's start state, by the composite-rigid-body method on Simbody's realized kinematics
// (hinge columns H, spatial inertias, Coriolis and gyroscopic forces). Everything is taken about
// the ground origin O and expressed in G, so composite inertias and forces are plain sums over
// subtrees. (Simbody's own calcM/calcResidualForce operators allocate temporaries; this does
// not.) M is then Cholesky-factored in place.
void BodyPlant::Impl::FreezeDynamics(State* state) const {
  SimTK::State& s = state->state_;
  system_.realize(s, Stage::Velocity);
  const Vec3 g(config_.gravity_m_s2[0], config_.gravity_m_s2[1], config_.gravity_m_s2[2]);
  const int nb = matter_.getNumBodies();
  for (SimTK::MobilizedBodyIndex b(1); b < nb; ++b) {
    const MobilizedBody& body = matter_.getMobilizedBody(b);
    const Vec3& p_GBo = body.getBodyOriginLocation(s);
    state->inertia_O_[b] = body.getBodySpatialInertiaInGround(s).shift(-p_GBo);
    // Velocity-dependent inertial force minus gravity, about Bo, then shifted to O.
    SimTK::SpatialVec F = matter_.getTotalCentrifugalForces(s, b);
    const double m = body.getBodyMass(s);
    const Vec3 p_BoCm_G = body.getBodyRotation(s) * body.getBodyMassCenterStation(s);
    F[0] -= p_BoCm_G % (m * g);
    F[1] -= m * g;
    F[0] += p_GBo % F[1];
    state->force_O_[b] = F;
    SimTK::SpatialVec h = body.getHCol(s, SimTK::MobilizerUIndex(0));
    h[1] -= h[0] % p_GBo;  // velocity of the body point at O: v_O = v_Bo − ω × p_GBo
    state->hinge_O_[b] = h;
  }
  for (int b = nb - 1; b >= 1; --b) {  // children have larger indices than their parents
    const int parent = parent_of_body_[b];
    if (parent > 0) {
      state->inertia_O_[parent] += state->inertia_O_[b];
      state->force_O_[parent] += state->force_O_[b];
    }
  }
  const int n = static_cast<int>(state->u_.size());
  std::vector<double>& L = state->chol_;
  std::fill(L.begin(), L.end(), 0.0);
  auto dot = [](const SimTK::SpatialVec& a, const SimTK::SpatialVec& b) {
    return SimTK::dot(a[0], b[0]) + SimTK::dot(a[1], b[1]);
  };
  for (int b = 1; b < nb; ++b) {
    const int j = u_of_body_[b];
    state->bias_[j] = dot(state->hinge_O_[b], state->force_O_[b]);
    const SimTK::SpatialVec Ih = state->inertia_O_[b] * state->hinge_O_[b];
    for (int k = b; k > 0; k = parent_of_body_[k]) {  // M_jk ≠ 0 only for ancestors k of j
      const int i = u_of_body_[k];
      L[i * n + j] = L[j * n + i] = dot(state->hinge_O_[k], Ih);
    }
  }
  for (int c = 0; c < n; ++c) {  // in-place Cholesky, M = L·Lᵀ (M is SPD for a valid model)
    for (int k = 0; k < c; ++k) L[c * n + c] -= L[c * n + k] * L[c * n + k];
    L[c * n + c] = std::sqrt(L[c * n + c]);
    for (int r = c + 1; r < n; ++r) {
      for (int k = 0; k < c; ++k) L[r * n + c] -= L[r * n + k] * L[c * n + k];
      L[r * n + c] /= L[c * n + c];
    }
  }
}

// Fast path, one physics step: u ← u + h·M⁻¹(τ − b·u − bias), q ← q + h·u, with M and bias frozen.
void BodyPlant::Impl::StepFrozen(State* state, JointState* sample) const {
  ComputeTorques(state);
  // docs/model.md §7.5: the state before the step; the gyro from exact kinematics
  if (sample != nullptr) {
    StoreBuffers(state);
    system_.realize(state->state_, Stage::Velocity);
    Sample(*state, CalcGyro(state->state_), sample);
  }
  const int n = static_cast<int>(state->u_.size());
  std::vector<double>& f = state->udot_;
  for (int i = 0; i < n; ++i) f[i] = -state->bias_[i];
  for (size_t i = 0; i < joints_.size(); ++i) {
    const Joint& j = joints_[i];
    if (!j.locked) f[j.u] += state->tau_N_m_[i] - j.damping * state->u_[j.u];
  }
  const std::vector<double>& L = state->chol_;
  for (int r = 0; r < n; ++r) {  // L·y = f
    for (int k = 0; k < r; ++k) f[r] -= L[r * n + k] * f[k];
    f[r] /= L[r * n + r];
  }
  for (int r = n - 1; r >= 0; --r) {  // Lᵀ·u̇ = y
    for (int k = r + 1; k < n; ++k) f[r] -= L[k * n + r] * f[k];
    f[r] /= L[r * n + r];
  }
  auto minv_column = [&](int u) { return FrozenMinvColumn(state, u); };
  if (FindStops(state) > 0) ProjectOntoStops(state, f.data(), minv_column);
  for (int i = 0; i < n; ++i) state->u_[i] += h_s_ * f[i];
  for (const Joint& j : joints_) {
    if (!j.locked) state->q_[j.q] += h_s_ * state->u_[j.u];
  }
  ApplyHardStops(state, minv_column);
  ++state->step_;
}

void BodyPlant::Impl::Sample(const State& state, const SimTK::Vec3& w_WG_G, JointState* out) const {
  for (size_t i = 0; i < joints_.size(); ++i) {
    const Joint& j = joints_[i];
    out->position[i] = j.locked ? 0.0 : state.q_[j.q];
    out->velocity[i] = j.locked ? 0.0 : state.u_[j.u];
    out->effort[i] = j.locked ? 0.0 : state.tau_N_m_[i];
  }
  // docs/model.md §7.4: version = mean, vergence = difference of the pans
  if (version_index_ >= 0) {
    for (std::vector<double>* x : {&out->position, &out->velocity, &out->effort}) {
      const double l = (*x)[left_eye_], r = (*x)[right_eye_];
      (*x)[version_index_] = (l + r) / 2;
      (*x)[vergence_index_] = l - r;
    }
  }
  out->sample_step = state.step_;
  out->w_WG_G_rad_s = {w_WG_G[0], w_WG_G[1], w_WG_G[2]};
}

void BodyPlant::Impl::AdvanceWindow(State* state, JointState* sample) const {
  const int sample_at = config_.window_steps - config_.joint_state_lag_steps;
  LoadBuffers(state);
  if (config_.integrator == IntegratorKind::kSemiImplicitEulerWindow) {
    FreezeDynamics(state);
    for (int k = 0; k < config_.window_steps; ++k) {
      StepFrozen(state, k == sample_at ? sample : nullptr);
    }
    StoreBuffers(state);
  } else {
    for (int k = 0; k < config_.window_steps; ++k) {
      StepExact(state, k == sample_at ? sample : nullptr);
    }
  }
  if (sample_at == config_.window_steps) {  // lag 0: the state at the end of the window
    SimTK::State& s = state->state_;
    system_.realize(s, Stage::Velocity);
    Sample(*state, CalcGyro(s), sample);
  }
  sample->window = state->window_;
  ++state->window_;
}

void BodyPlant::Impl::InitState(State* s) const {
  s->state_ = default_state_;
  const size_t n = joints_.size();
  s->mode_.assign(n, State::Mode::kEffort);
  for (size_t i = 0; i < n; ++i) {
    if (joints_[i].servo >= 0) s->mode_[i] = State::Mode::kPosition;
  }
  s->target_.assign(n, 0.0);
  s->position_pid_.assign(n, {});
  s->velocity_pid_.assign(n, {});
  s->tau_N_m_.assign(n, 0.0);
  const int nq = default_state_.getNQ(), nu = default_state_.getNU();
  s->q_.assign(static_cast<size_t>(nq), 0.0);
  s->u_.assign(static_cast<size_t>(nu), 0.0);
  s->chol_.assign(static_cast<size_t>(nu * nu), 0.0);
  s->bias_.assign(static_cast<size_t>(nu), 0.0);
  const size_t nb = static_cast<size_t>(matter_.getNumBodies());
  s->inertia_O_.assign(nb, SimTK::SpatialInertia());
  s->force_O_.assign(nb, SimTK::SpatialVec(Vec3(0), Vec3(0)));
  s->hinge_O_.assign(nb, SimTK::SpatialVec(Vec3(0), Vec3(0)));
  s->udot_.assign(static_cast<size_t>(nu), 0.0);
  s->stop_side_.assign(n, 0);
  s->stop_lambda_.assign(n, 0.0);
  s->minv_col_.assign(static_cast<size_t>(nu), 0.0);
  s->step_ = 0;
  s->window_ = 0;
  s->rk_.reset();
  if (config_.integrator == IntegratorKind::kRungeKuttaMerson) {
    auto rk = std::make_shared<SimTK::RungeKuttaMersonIntegrator>(system_);
    rk->setAccuracy(config_.rk_accuracy);
    rk->setMaximumStepSize(h_s_);
    s->rk_ = std::move(rk);
  }
}

// ---- BodyState (value semantics over the opaque Impl) -------------------------------------

BodyState::BodyState() : impl_(std::make_unique<Impl>()) {}
BodyState::~BodyState() = default;
BodyState::BodyState(const BodyState& other) : impl_(std::make_unique<Impl>(*other.impl_)) {}
BodyState& BodyState::operator=(const BodyState& other) {
  *impl_ = *other.impl_;
  return *this;
}
BodyState::BodyState(BodyState&& other) noexcept = default;
BodyState& BodyState::operator=(BodyState&& other) noexcept = default;
int64_t BodyState::step() const { return impl_->step_; }
int64_t BodyState::window() const { return impl_->window_; }

// ---- BodyPlant: thin forwarding to the Impl ------------------------------------------------

BodyPlant::BodyPlant(std::unique_ptr<const Impl> impl) : impl_(std::move(impl)) {}
BodyPlant::~BodyPlant() = default;

std::unique_ptr<BodyPlant> BodyPlant::Build(const UrdfModel& urdf, const BodyConfig& config) {
  return std::unique_ptr<BodyPlant>(new BodyPlant(std::make_unique<const Impl>(urdf, config)));
}

int BodyPlant::joint_index(std::string_view name) const { return impl_->joint_index(name); }
const std::vector<std::string>& BodyPlant::joint_names() const { return impl_->joint_names_; }
const BodyConfig& BodyPlant::config() const { return impl_->config_; }

bool BodyPlant::is_locked(int joint) const {
  return joint >= 0 && joint < static_cast<int>(impl_->joints_.size()) &&
         impl_->joints_[joint].locked;
}

BodyState BodyPlant::MakeInitialState() const {
  BodyState s;
  impl_->InitState(s.impl_.get());
  return s;
}

JointState BodyPlant::MakeJointState() const {
  JointState js;
  js.position.assign(impl_->joint_names_.size(), 0.0);
  js.velocity.assign(impl_->joint_names_.size(), 0.0);
  js.effort.assign(impl_->joint_names_.size(), 0.0);
  return js;
}

bool BodyPlant::ApplyCommands(const JointCommand* commands, size_t count, BodyState* state) const {
  return impl_->ApplyCommands(commands, count, state->impl_.get());
}

void BodyPlant::AdvanceWindow(BodyState* state, JointState* sample) const {
  impl_->AdvanceWindow(state->impl_.get(), sample);
}

int BodyPlant::num_movable_joints() const { return static_cast<int>(impl_->joints_.size()); }
int BodyPlant::num_q() const { return impl_->default_state_.getNQ(); }
int BodyPlant::num_u() const { return impl_->default_state_.getNU(); }
int BodyPlant::num_z() const { return impl_->default_state_.getNZ(); }

BodyStateImage BodyPlant::MakeStateImage() const {
  BodyStateImage image;
  image.q.assign(static_cast<size_t>(num_q()), 0.0);
  image.u.assign(static_cast<size_t>(num_u()), 0.0);
  image.z.assign(static_cast<size_t>(num_z()), 0.0);
  const size_t n = impl_->joints_.size();
  image.mode.assign(n, 0);
  for (std::vector<double>* v : {&image.target, &image.position_i_acc, &image.position_e_prev,
                                 &image.velocity_i_acc, &image.velocity_e_prev, &image.tau_N_m}) {
    v->assign(n, 0.0);
  }
  return image;
}

namespace {

// BodyState::Impl::Mode and CommandMode list the modes in the same order, but the image stores
// CommandMode so that its meaning does not depend on the private enum.
uint8_t ToImageMode(BodyState::Impl::Mode m) {
  using Mode = BodyState::Impl::Mode;
  const CommandMode c = m == Mode::kPosition   ? CommandMode::kPosition
                        : m == Mode::kVelocity ? CommandMode::kVelocity
                                               : CommandMode::kEffort;
  return static_cast<uint8_t>(c);
}

BodyState::Impl::Mode FromImageMode(uint8_t m) {
  using Mode = BodyState::Impl::Mode;
  switch (static_cast<CommandMode>(m)) {
    case CommandMode::kPosition:
      return Mode::kPosition;
    case CommandMode::kVelocity:
      return Mode::kVelocity;
    case CommandMode::kEffort:
      break;
  }
  return Mode::kEffort;
}

template <class T>
void CopyInto(const T& from, std::vector<double>* to) {
  to->resize(static_cast<size_t>(from.size()));
  for (size_t i = 0; i < to->size(); ++i) (*to)[i] = from[static_cast<int>(i)];
}

}  // namespace

void BodyPlant::ExportState(const BodyState& state, BodyStateImage* image) const {
  const BodyState::Impl& s = *state.impl_;
  image->step = s.step_;
  image->window = s.window_;
  image->time_s = s.state_.getTime();
  CopyInto(s.state_.getQ(), &image->q);
  CopyInto(s.state_.getU(), &image->u);
  CopyInto(s.state_.getZ(), &image->z);
  const size_t n = impl_->joints_.size();
  image->mode.resize(n);
  for (std::vector<double>* v :
       {&image->target, &image->position_i_acc, &image->position_e_prev, &image->velocity_i_acc,
        &image->velocity_e_prev, &image->tau_N_m}) {
    v->resize(n);
  }
  for (size_t i = 0; i < n; ++i) {
    image->mode[i] = ToImageMode(s.mode_[i]);
    image->target[i] = s.target_[i];
    image->position_i_acc[i] = s.position_pid_[i].i_acc;
    image->position_e_prev[i] = s.position_pid_[i].e_prev;
    image->velocity_i_acc[i] = s.velocity_pid_[i].i_acc;
    image->velocity_e_prev[i] = s.velocity_pid_[i].e_prev;
    image->tau_N_m[i] = s.tau_N_m_[i];
  }
}

std::optional<StateImageProblem> BodyPlant::CheckStateImage(const BodyStateImage& image) const {
  auto count = [](size_t n) { return std::to_string(n) + " elements"; };
  const size_t n = impl_->joints_.size();
  struct Size {
    const char* field;
    size_t found, expected;
  };
  const Size sizes[] = {
      {"q", image.q.size(), static_cast<size_t>(num_q())},
      {"u", image.u.size(), static_cast<size_t>(num_u())},
      {"z", image.z.size(), static_cast<size_t>(num_z())},
      {"mode", image.mode.size(), n},
      {"target", image.target.size(), n},
      {"position_i_acc", image.position_i_acc.size(), n},
      {"position_e_prev", image.position_e_prev.size(), n},
      {"velocity_i_acc", image.velocity_i_acc.size(), n},
      {"velocity_e_prev", image.velocity_e_prev.size(), n},
      {"tau_N_m", image.tau_N_m.size(), n},
  };
  for (const Size& z : sizes) {
    if (z.found != z.expected) return StateImageProblem{z.field, count(z.expected), count(z.found)};
  }
  const int64_t steps = window_steps();
  if (image.window < 0 || image.window > std::numeric_limits<int64_t>::max() / steps) {
    return StateImageProblem{"window", "a window index >= 0", std::to_string(image.window)};
  }
  if (image.step != image.window * steps) {
    return StateImageProblem{"step",
                             std::to_string(image.window * steps) +
                                 " (window x window_steps, a state between two windows)",
                             std::to_string(image.step)};
  }
  // The same expression as StoreBuffers, so a saved time compares bit for bit.
  const double time_s = static_cast<double>(image.step) * impl_->h_s_;
  if (std::memcmp(&time_s, &image.time_s, sizeof time_s) != 0) {
    char buf[64];
    std::snprintf(buf, sizeof buf, "%.17g", image.time_s);
    char want[64];
    std::snprintf(want, sizeof want, "%.17g s (step x physics step)", time_s);
    return StateImageProblem{"time_s", want, buf};
  }
  for (size_t i = 0; i < n; ++i) {
    const Impl::Joint& j = impl_->joints_[i];
    const uint8_t m = image.mode[i];
    const std::string where = "mode[" + std::to_string(i) + "] (joint '" + j.name + "')";
    if (m > static_cast<uint8_t>(CommandMode::kEffort)) {
      return StateImageProblem{where, "0 (position), 1 (velocity) or 2 (effort)",
                               std::to_string(m)};
    }
    if ((j.locked || j.servo < 0) && m != static_cast<uint8_t>(CommandMode::kEffort)) {
      return StateImageProblem{
          where, std::string("2 (effort): the joint is ") + (j.locked ? "locked" : "not servoed"),
          std::to_string(m)};
    }
  }
  return std::nullopt;
}

BodyState BodyPlant::ImportState(const BodyStateImage& image) const {
  if (const std::optional<StateImageProblem> p = CheckStateImage(image)) {
    throw std::invalid_argument("body state, field '" + p->field + "': expected " + p->expected +
                                ", found " + p->found);
  }
  BodyState state = MakeInitialState();
  BodyState::Impl& s = *state.impl_;
  s.step_ = image.step;
  s.window_ = image.window;
  SimTK::State& ss = s.state_;
  ss.setTime(image.time_s);
  SimTK::Vector& q = ss.updQ();
  for (int i = 0; i < q.size(); ++i) q[i] = image.q[static_cast<size_t>(i)];
  SimTK::Vector& u = ss.updU();
  for (int i = 0; i < u.size(); ++i) u[i] = image.u[static_cast<size_t>(i)];
  SimTK::Vector& z = ss.updZ();
  for (int i = 0; i < z.size(); ++i) z[i] = image.z[static_cast<size_t>(i)];
  s.q_ = image.q;  // the working copies equal the Simbody state between windows
  s.u_ = image.u;
  for (size_t i = 0; i < impl_->joints_.size(); ++i) {
    s.mode_[i] = FromImageMode(image.mode[i]);
    s.target_[i] = image.target[i];
    s.position_pid_[i] = {image.position_i_acc[i], image.position_e_prev[i]};
    s.velocity_pid_[i] = {image.velocity_i_acc[i], image.velocity_e_prev[i]};
    s.tau_N_m_[i] = image.tau_N_m[i];
  }
  // The per-step paths leave the last step's torques in Force::DiscreteForces (overwritten before
  // they are read again); putting them back makes the Simbody state equal to the saved one. The
  // window path never sets them (they stay 0, as in MakeInitialState).
  if (impl_->config_.integrator != IntegratorKind::kSemiImplicitEulerWindow) impl_->HoldTorques(&s);
  return state;
}

void BodyPlant::SetPosition(int joint, double q, BodyState* state) const {
  const Impl::Joint& j = impl_->joints_.at(static_cast<size_t>(joint));
  if (j.locked) throw std::invalid_argument("joint '" + j.name + "' is locked");
  state->impl_->state_.updQ()[j.q] = q;
}

void BodyPlant::SetVelocity(int joint, double u, BodyState* state) const {
  const Impl::Joint& j = impl_->joints_.at(static_cast<size_t>(joint));
  if (j.locked) throw std::invalid_argument("joint '" + j.name + "' is locked");
  state->impl_->state_.updU()[j.u] = u;
}

double BodyPlant::CalcMechanicalEnergy(const BodyState& state) const {
  SimTK::State s = state.impl_->state_;
  impl_->system_.realize(s, SimTK::Stage::Dynamics);
  return impl_->system_.calcKineticEnergy(s) + impl_->system_.calcPotentialEnergy(s);
}

}  // namespace vorloop::body
