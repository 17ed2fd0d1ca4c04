// Checkpoint encoding of the body's mutable state (common/state/state_io.h): a BodyState and the
// last JointState sample, each in its own versioned section.
//
//   section "body.state" v1   the model it belongs to, then the state:
//     joints (u32) + joint (string) × joints   joint_names() of the plant, virtual joints included
//     integrator (string, the config's name), physics_step_ns (i64), window_steps (i32),
//     joint_state_lag_steps (i32)
//     step (i64), window (i64, the next window), time_s (f64)
//     q, u, z (f64 arrays, Simbody order)
//     mode (u8 CommandMode), target, position_i_acc, position_e_prev, velocity_i_acc,
//     velocity_e_prev, tau_N_m (f64)  — one element per movable joint (BodyStateImage)
//   section "body.sample" v1  window (i64), sample_step (i64), position, velocity, effort (f64 per
//     joint), w_WG_G_rad_s (3 × f64)
//
// The model fields are checked against the loading plant, so a state of another URDF or body
// config structure (other joints, locked set, integrator, step, window or lag) is refused with a
// StateError naming the field. Servo gains, limits and masses are not in the state: a config that
// differs only in those loads, and the state file's config_sha256 (common/state/state_file.h) is
// the check that the config is the same.
//
// Not on the hot path (allocates). Threads: the caller's.
#pragma once

#include "body_server/body_plant.h"
#include "common/state/state_io.h"

namespace vorloop::body {

/// Writes section "body.state" (the model summary and `state`).
void SaveBodyState(const BodyPlant& plant, const BodyState& state, state::StateWriter& w);

/// Reads section "body.state" into a new state of `plant`. Throws state::StateError naming the
/// field (and nothing is changed anywhere) if the bytes are truncated, of another model or version,
/// or not a state the plant can continue from.
BodyState LoadBodyState(const BodyPlant& plant, state::StateReader& r);

/// Writes section "body.sample" (the last sample of the run).
void SaveJointState(const JointState& sample, state::StateWriter& w);

/// Reads section "body.sample" into a JointState sized for `plant`. `next_window` is the window of
/// the state it belongs to: the sample must be of the window before it (-1 before the first).
/// Throws state::StateError naming the field.
JointState LoadJointState(const BodyPlant& plant, int64_t next_window, state::StateReader& r);

}  // namespace vorloop::body
