#include "body_server/body_service.h"

#include <cmath>
#include <stdexcept>
#include <utility>

#include "body_server/body_config.h"
#include "body_server/body_state_io.h"
#include "body_server/urdf_model.h"
#include "common/config.h"
#include "common/sha256.h"

namespace vorloop::body {

BodyService::BodyService(const std::filesystem::path& config,
                         const std::filesystem::path& urdf_override) {
  BodyConfig cfg = LoadBodyConfigFile(config);
  if (!urdf_override.empty()) cfg.urdf = urdf_override;
  const UrdfModel urdf = ParseUrdfFile(cfg.urdf);
  // The hash covers both files: equal hashes mean the same plant and the same servos.
  config_sha256_ = Sha256OfString(Sha256OfFile(config) + Sha256OfFile(cfg.urdf));
  Build(urdf, cfg);
}

BodyService::BodyService(std::string_view config_text, const std::string& config_name,
                         std::string_view urdf_text, const std::string& urdf_name) {
  const BodyConfig cfg = ReadBodyConfig(ConfigNode::LoadString(config_text, config_name));
  const UrdfModel urdf = ParseUrdfString(urdf_text, urdf_name);
  config_sha256_ = ConfigSha256(config_text, urdf_text);
  Build(urdf, cfg);
}

std::string BodyService::ConfigSha256(std::string_view config_text, std::string_view urdf_text) {
  return Sha256OfString(Sha256OfString(config_text) + Sha256OfString(urdf_text));
}

void BodyService::Build(const UrdfModel& urdf, const BodyConfig& cfg) {
  root_link_ = urdf.links.at(static_cast<std::size_t>(urdf.root_link)).name;
  plant_ = BodyPlant::Build(urdf, cfg);
  state_ = plant_->MakeInitialState();
  sample_ = plant_->MakeJointState();
  commands_.reserve(64);
}

void BodyService::SaveState(state::StateWriter& w) const {
  SaveBodyState(*plant_, state_, w);
  SaveJointState(sample_, w);
}

void BodyService::LoadState(state::StateReader& r) {
  BodyState state = LoadBodyState(*plant_, r);
  JointState sample = LoadJointState(*plant_, state.window(), r);
  // Both reads succeeded; the moves cannot throw, so the state is replaced whole or not at all.
  state_ = std::move(state);
  sample_ = std::move(sample);
}

msg::StepStatus BodyService::Step(uint64_t window, uint64_t duration_ns,
                                  const msg::JointCommands& in, msg::JointState* out,
                                  std::string* detail) {
  if (static_cast<int64_t>(window) != state_.window()) {
    *detail = "body: asked for window " + std::to_string(window) + " but the plant is at window " +
              std::to_string(state_.window());
    return msg::STEP_HANDLER_FAILED;
  }
  if (static_cast<int64_t>(duration_ns) != window_ns()) {
    *detail = "body: window " + std::to_string(window) + " is " + std::to_string(duration_ns) +
              " ns long, but the body config makes windows of " + std::to_string(window_ns()) +
              " ns (physics.window_steps x step_us); the experiment's window_us must match";
    return msg::STEP_HANDLER_FAILED;
  }
  commands_.clear();
  for (const msg::JointCommand& c : in.commands()) {
    int joint = -1;
    try {
      joint = plant_->joint_index(c.joint());
    } catch (const std::invalid_argument& e) {
      *detail = "body: JointCommands of window " + std::to_string(window) + ": " + e.what();
      return msg::STEP_HANDLER_FAILED;
    }
    if (!std::isfinite(c.value())) {
      *detail = "body: JointCommands of window " + std::to_string(window) + ": joint '" +
                c.joint() + "' has a non-finite value";
      return msg::STEP_HANDLER_FAILED;
    }
    CommandMode mode = CommandMode::kEffort;
    switch (c.mode()) {
      case msg::JOINT_POSITION:
        mode = CommandMode::kPosition;
        break;
      case msg::JOINT_VELOCITY:
        mode = CommandMode::kVelocity;
        break;
      case msg::JOINT_TORQUE:
        mode = CommandMode::kEffort;
        break;
      default:
        *detail = "body: JointCommands of window " + std::to_string(window) + ": joint '" +
                  c.joint() + "' has an unknown mode " + std::to_string(static_cast<int>(c.mode()));
        return msg::STEP_HANDLER_FAILED;
    }
    commands_.push_back({joint, mode, c.value()});
  }
  if (!plant_->StepWindow(commands_, &state_, &sample_)) {
    *detail = "body: a command of window " + std::to_string(window) +
              " was rejected by the plant (locked joint, joint without servo, or effort on a "
              "virtual joint); the valid commands were applied";
    return msg::STEP_HANDLER_FAILED;
  }
  const auto& names = plant_->joint_names();
  auto& joints = out->joints();
  if (joints.size() != names.size()) {
    joints.resize(names.size());
    for (std::size_t j = 0; j < names.size(); ++j) joints[j].joint(names[j]);
  }
  for (std::size_t j = 0; j < names.size(); ++j) {
    joints[j].position(sample_.position[j]);
    joints[j].velocity(sample_.velocity[j]);
    joints[j].effort(sample_.effort[j]);
  }
  out->sim_time_ns(static_cast<uint64_t>(sample_.sample_step * plant_->physics_step_ns()));
  return msg::STEP_OK;
}

}  // namespace vorloop::body
