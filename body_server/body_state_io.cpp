#include "body_server/body_state_io.h"

#include <optional>
#include <string>

namespace vorloop::body {
namespace {

constexpr uint32_t kStateVersion = 1;
constexpr uint32_t kSampleVersion = 1;

// Stored by name, so that the encoding does not depend on the order of IntegratorKind.
const char* IntegratorName(IntegratorKind kind) {
  switch (kind) {
    case IntegratorKind::kSemiImplicitEuler:
      return "semi_implicit_euler";
    case IntegratorKind::kSemiImplicitEulerWindow:
      return "semi_implicit_euler_window";
    case IntegratorKind::kRungeKuttaMerson:
      return "rk_merson";
  }
  return "?";
}

/// Reads a model field and refuses a value other than the plant's.
template <class T>
void Expect(state::StateReader& r, std::string_view field, const T& want) {
  const T got = r.Get<T>(field);
  if (got != want) r.Fail(field, std::to_string(want) + " (this body)", std::to_string(got));
}

}  // namespace

void SaveBodyState(const BodyPlant& plant, const BodyState& state, state::StateWriter& w) {
  const BodyConfig& c = plant.config();
  w.Begin("body.state", kStateVersion);
  w.Put("joints", static_cast<uint32_t>(plant.joint_names().size()));
  for (const std::string& name : plant.joint_names()) w.PutString("joint", name);
  w.PutString("integrator", IntegratorName(c.integrator));
  w.Put("physics_step_ns", c.physics_step_ns);
  w.Put("window_steps", static_cast<int32_t>(c.window_steps));
  w.Put("joint_state_lag_steps", static_cast<int32_t>(c.joint_state_lag_steps));

  BodyStateImage image = plant.MakeStateImage();
  plant.ExportState(state, &image);
  w.Put("step", image.step);
  w.Put("window", image.window);
  w.Put("time_s", image.time_s);
  w.PutVec("q", image.q);
  w.PutVec("u", image.u);
  w.PutVec("z", image.z);
  w.PutVec("mode", image.mode);
  w.PutVec("target", image.target);
  w.PutVec("position_i_acc", image.position_i_acc);
  w.PutVec("position_e_prev", image.position_e_prev);
  w.PutVec("velocity_i_acc", image.velocity_i_acc);
  w.PutVec("velocity_e_prev", image.velocity_e_prev);
  w.PutVec("tau_N_m", image.tau_N_m);
}

BodyState LoadBodyState(const BodyPlant& plant, state::StateReader& r) {
  const BodyConfig& c = plant.config();
  r.Begin("body.state", kStateVersion);
  const std::vector<std::string>& names = plant.joint_names();
  Expect(r, "joints", static_cast<uint32_t>(names.size()));
  for (size_t i = 0; i < names.size(); ++i) {
    const std::string name = r.GetString("joint");
    if (name != names[i]) {
      r.Fail("joint", "'" + names[i] + "' (joint " + std::to_string(i) + " of this body)",
             "'" + name + "'");
    }
  }
  const std::string integrator = r.GetString("integrator");
  if (integrator != IntegratorName(c.integrator)) {
    r.Fail("integrator", std::string(IntegratorName(c.integrator)) + " (this body)", integrator);
  }
  Expect(r, "physics_step_ns", c.physics_step_ns);
  Expect(r, "window_steps", static_cast<int32_t>(c.window_steps));
  Expect(r, "joint_state_lag_steps", static_cast<int32_t>(c.joint_state_lag_steps));

  // GetVec checks every count against the plant's sizes (MakeStateImage).
  BodyStateImage image = plant.MakeStateImage();
  r.Get("step", &image.step);
  r.Get("window", &image.window);
  r.Get("time_s", &image.time_s);
  r.GetVec("q", &image.q);
  r.GetVec("u", &image.u);
  r.GetVec("z", &image.z);
  r.GetVec("mode", &image.mode);
  r.GetVec("target", &image.target);
  r.GetVec("position_i_acc", &image.position_i_acc);
  r.GetVec("position_e_prev", &image.position_e_prev);
  r.GetVec("velocity_i_acc", &image.velocity_i_acc);
  r.GetVec("velocity_e_prev", &image.velocity_e_prev);
  r.GetVec("tau_N_m", &image.tau_N_m);
  if (const std::optional<StateImageProblem> p = plant.CheckStateImage(image)) {
    r.Fail(p->field, p->expected, p->found);
  }
  return plant.ImportState(image);
}

void SaveJointState(const JointState& sample, state::StateWriter& w) {
  w.Begin("body.sample", kSampleVersion);
  w.Put("window", sample.window);
  w.Put("sample_step", sample.sample_step);
  w.PutVec("position", sample.position);
  w.PutVec("velocity", sample.velocity);
  w.PutVec("effort", sample.effort);
  w.PutSpan<double>("w_WG_G_rad_s", sample.w_WG_G_rad_s);
}

JointState LoadJointState(const BodyPlant& plant, int64_t next_window, state::StateReader& r) {
  r.Begin("body.sample", kSampleVersion);
  JointState sample = plant.MakeJointState();
  r.Get("window", &sample.window);
  if (sample.window != next_window - 1) {
    r.Fail("window",
           std::to_string(next_window - 1) + " (the window before the state's next window)",
           std::to_string(sample.window));
  }
  r.Get("sample_step", &sample.sample_step);
  r.GetVec("position", &sample.position);
  r.GetVec("velocity", &sample.velocity);
  r.GetVec("effort", &sample.effort);
  r.GetSpan<double>("w_WG_G_rad_s", sample.w_WG_G_rad_s);
  return sample;
}

}  // namespace vorloop::body
