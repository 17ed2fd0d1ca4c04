// The body side of the lockstep protocol: one 10 ms window of the BodyPlant per StepRequest.
//
// Used by the body server process (serve mode, over DDS) and by the orchestrator's in-process
// mode alike, so both run exactly the same code between the wire messages and the engine.
//
//   JointCommands{window k}: set points (by joint name, virtual joints included) applied at the
//                            start of window k and held (docs/model.md §7.5); no command keeps the
//                            last ones.
//   JointState{window k}:    every joint (movable URDF joints in file order, then eye_version and
//                            eye_vergence) sampled after window_steps − lag physics steps of window
//                            k (docs/model.md §7.5: T_k + 9 ms by default); sim_time_ns is that
//                            sample time.
//
// Model and State: the BodyPlant (built from the config and the URDF, immutable) is the model;
// the BodyState (Simbody q, u, z and time, held commands and their modes, PID memories, last
// torques), the last JointState sample and the next window are the state, which SaveState /
// LoadState write and read between two windows (checkpoints, body_server/body_state_io.h). There
// is no sensor-lag buffer to save: the lagged sample is taken inside the window it belongs to.
//
// Threads: one thread at a time. Served over DDS, Step() runs in Fast DDS's receive thread and
// SaveState/LoadState in the Serve thread, never at once (common/transport/step_server.h,
// "Threads"). Step() does not throw and, after the first window, does not allocate on
// success (failures build a message, which allocates). SaveState and LoadState allocate.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "body_server/body_plant.h"
#include "common/state/state_io.h"
#include "vorloop/vorloop_msgs.h"

namespace vorloop::body {

class BodyService {
 public:
  /// Loads the body config and its URDF (or `urdf_override` if not empty) and builds the plant.
  /// Throws ConfigError / UrdfError naming the file, line and element.
  explicit BodyService(const std::filesystem::path& config,
                       const std::filesystem::path& urdf_override = {});
  /// The same from texts (an attached server gets them in the join handshake): the body config
  /// and the URDF that its `urdf:` (or the participant's override) names; the names stand in for
  /// the files in messages. The config's own `urdf:` is not read: no file of this host is opened.
  /// Builds the same plant and reports the same config_sha256 as the files with these texts.
  BodyService(std::string_view config_text, const std::string& config_name,
              std::string_view urdf_text, const std::string& urdf_name);

  /// config_sha256() of a service built from these texts.
  static std::string ConfigSha256(std::string_view config_text, std::string_view urdf_text);

  /// Simulates window `window` (must be the next one) under `in`; fills `*out` except run_id and
  /// window. Returns STEP_OK, or STEP_HANDLER_FAILED with *detail naming the bad command.
  msg::StepStatus Step(uint64_t window, uint64_t duration_ns, const msg::JointCommands& in,
                       msg::JointState* out, std::string* detail);

  /// Appends the complete mutable state (sections "body.state" and "body.sample") to `w`. Call it
  /// between two windows; the run continues bit for bit after LoadState in a new service.
  void SaveState(state::StateWriter& w) const;
  /// Replaces the state by one written by SaveState of a service of the same body. Throws
  /// state::StateError naming the field (truncated bytes, another URDF or config structure,
  /// inconsistent values); everything is checked before anything is replaced, so after a refusal
  /// the service continues as before. Does not check that `r` is at its end (the caller's
  /// StateReader::ExpectEnd does, if the state was alone in its bytes).
  void LoadState(state::StateReader& r);
  /// The window that Step() expects next (= windows simulated so far).
  uint64_t next_window() const { return static_cast<uint64_t>(state_.window()); }

  /// The body's window: window_steps physics steps, in ns.
  int64_t window_ns() const { return plant_->physics_step_ns() * plant_->window_steps(); }

  const std::string& config_sha256() const { return config_sha256_; }
  /// The URDF's root link (the link with no parent joint): the frame of the joint states.
  const std::string& root_link() const { return root_link_; }
  const BodyPlant& plant() const { return *plant_; }
  const JointState& last_sample() const { return sample_; }

 private:
  void Build(const UrdfModel& urdf, const BodyConfig& cfg);

  std::string config_sha256_;
  std::string root_link_;
  std::unique_ptr<BodyPlant> plant_;
  BodyState state_;
  JointState sample_;
  std::vector<JointCommand> commands_;  // reused every window
};

}  // namespace vorloop::body
