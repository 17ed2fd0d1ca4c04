// DDS topic names of the lockstep protocol (docs/transport.md, "Topics").
// Every server has its own topics, prefixed "vl/<server>/", so that a recorder can tell the
// streams apart by topic name alone and the orchestrator can address one server without filters.
// The vl/ topics are in the run's partition (dds.h RunPartition); the rt/ topics (ROS 2 names)
// are in the default partition, for outside tools.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

namespace vorloop::transport::topics {

inline std::string Hello(std::string_view server) { return "vl/" + std::string(server) + "/hello"; }
/// Orchestrator -> server: the window's step request with its input (BrainStep, BodyStep).
inline std::string Input(std::string_view server) { return "vl/" + std::string(server) + "/input"; }
/// Server -> orchestrator: the reply with the window's output (BrainStepResult, BodyStepResult).
inline std::string Output(std::string_view server) {
  return "vl/" + std::string(server) + "/output";
}
/// The window of a join probe: a step on Input(server) with this window (and this run id and
/// server name) is answered on Output(server) with STEP_OK, this window, the server's expected
/// window and an empty output, and changes nothing. The orchestrator sends it until the answer
/// comes back: the proof that its step writer reaches this server's reader and the server's
/// result writer reaches its reader (matched counts can be satisfied by any reader or writer in
/// the run partition). Tools reading step topics should skip this window.
inline constexpr uint64_t kJoinProbeWindow = UINT64_MAX;
/// Orchestrator -> server: save or load the server's state between windows (StateRequest).
inline std::string StateRequest(std::string_view server) {
  return "vl/" + std::string(server) + "/state_request";
}
/// Server -> orchestrator: the answer to a StateRequest, with the saved state (StateReply).
inline std::string StateReply(std::string_view server) {
  return "vl/" + std::string(server) + "/state_reply";
}
/// Shared by all servers; Shutdown.server selects the addressee ("" = everybody).
inline constexpr std::string_view kShutdown = "vl/shutdown";
/// ROS 2 topic /icub/joints (the "rt/" prefix is ROS 2's mapping of topics to DDS), default
/// partition, sensor_msgs/msg/JointState from the body server.
inline constexpr std::string_view kRos2Joints = "rt/icub/joints";
/// ROS 2 topic /clock, default partition, rosgraph_msgs/msg/Clock from the orchestrator: the
/// simulated time at the end of every window.
inline constexpr std::string_view kRos2Clock = "rt/clock";

}  // namespace vorloop::transport::topics
