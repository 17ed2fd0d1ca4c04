#include "body_server/body_config.h"

namespace vorloop::body {
namespace {

PidGains ReadGains(const ConfigNode& servo, std::string_view key) {
  PidGains g;
  if (!servo.Has(key)) return g;
  const ConfigNode n = servo.Child(key);
  n.Read("kp", &g.kp, 0.0, 1e9);
  n.Read("ki", &g.ki, 0.0, 1e9);
  n.Read("kd", &g.kd, 0.0, 1e9);
  n.RequireAllKeysUsed();
  return g;
}

}  // namespace

BodyConfig ReadBodyConfig(const ConfigNode& root) {
  BodyConfig c;
  std::string urdf;
  root.Read("urdf", &urdf);
  c.urdf = urdf;

  if (root.Has("physics")) {
    const ConfigNode p = root.Child("physics");
    int64_t step_us = c.physics_step_ns / 1000;
    p.Read("step_us", &step_us, 1, 100'000);
    c.physics_step_ns = step_us * 1000;
    p.Read("window_steps", &c.window_steps, 1, 100'000);
    std::string integrator = "semi_implicit_euler";
    p.ReadChoice("integrator", &integrator,
                 {"semi_implicit_euler", "semi_implicit_euler_window", "rk_merson"});
    c.integrator = integrator == "rk_merson" ? IntegratorKind::kRungeKuttaMerson
                   : integrator == "semi_implicit_euler_window"
                       ? IntegratorKind::kSemiImplicitEulerWindow
                       : IntegratorKind::kSemiImplicitEuler;
    p.Read("rk_accuracy", &c.rk_accuracy, 1e-12, 1e-1);
    if (p.Has("gravity_m_s2")) {
      std::vector<double> g;
      p.Read("gravity_m_s2", &g, -1e3, 1e3);
      if (g.size() != 3) p.Fail("gravity_m_s2", "expected 3 numbers [x, y, z]");
      c.gravity_m_s2 = {g[0], g[1], g[2]};
    }
    p.RequireAllKeysUsed();
  }

  if (root.Has("sensors")) {
    const ConfigNode s = root.Child("sensors");
    s.Read("joint_state_lag_steps", &c.joint_state_lag_steps, 0, 100'000);
    s.Read("gyro_link", &c.gyro_link);
    if (s.Has("gyro_link")) c.gyro_where = s.Where("gyro_link");
    s.RequireAllKeysUsed();
  }
  if (c.joint_state_lag_steps >= c.window_steps) {
    root.Fail(root.Has("sensors") ? "sensors" : "",
              "joint_state_lag_steps (" + std::to_string(c.joint_state_lag_steps) +
                  ") must be < physics.window_steps (" + std::to_string(c.window_steps) + ")");
  }

  // Where(key) only for present keys: ConfigNode::Where throws a YAML error for absent ones.
  c.locked_where = root.Has("locked_joints") ? root.Where("locked_joints") : root.Where();
  for (const ConfigNode& j : root.Sequence("locked_joints"))
    c.locked_joints.push_back(j.AsString());

  if (root.Has("eye_version")) {
    const ConfigNode e = root.Child("eye_version");
    c.eye_version.enabled = true;
    c.eye_version.where = root.Where("eye_version");
    c.eye_version.left_joint = e.RequireString("left");
    c.eye_version.right_joint = e.RequireString("right");
    std::string split = "both_equal";
    e.ReadChoice("split", &split, {"both_equal", "preserve_vergence"});
    c.eye_version.preserve_vergence = split == "preserve_vergence";
    e.RequireAllKeysUsed();
  }

  if (root.Has("servos")) {
    const ConfigNode servos = root.Child("servos");
    for (const std::string& joint : servos.Keys()) {
      const ConfigNode n = servos.Child(joint);
      ServoConfig s;
      s.joint = joint;
      s.where = servos.Where(joint);
      s.position = ReadGains(n, "position");
      s.velocity = ReadGains(n, "velocity");
      n.Read("i_min_N_m", &s.i_min_N_m, -1e9, 0.0);
      n.Read("i_max_N_m", &s.i_max_N_m, 0.0, 1e9);
      n.Read("torque_limit_N_m", &s.torque_limit_N_m, 0.0, 1e9);
      n.RequireAllKeysUsed();
      c.servos.push_back(std::move(s));
    }
  }
  root.RequireAllKeysUsed();
  return c;
}

BodyConfig LoadBodyConfigFile(const std::filesystem::path& file) {
  BodyConfig c = ReadBodyConfig(ConfigNode::LoadFile(file));
  if (!c.urdf.empty() && c.urdf.is_relative()) c.urdf = file.parent_path() / c.urdf;
  return c;
}

}  // namespace vorloop::body
