// The text of the IDL files in idl/, embedded at build time (embed_idl.cmake): the schemas of the
// recording's channels (schema encoding "omgidl").
#pragma once

namespace vorloop::orchestrator::recording {

/// idl/vorloop_msgs.idl: every vorloop::msg type.
extern const char* const kVorloopMsgsIdl;
/// idl/ros2/ros2_msgs.idl: sensor_msgs::msg::JointState and what it uses.
extern const char* const kRos2JointStateIdl;

}  // namespace vorloop::orchestrator::recording
