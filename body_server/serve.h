// Serve mode of the body server process: BodyService behind a transport::StepServer, plus the
// joint state on the ROS 2 topic /icub/joints (sensor_msgs/msg/JointState) for ROS 2 tools.
#pragma once

#include <ostream>

#include "common/server_args.h"

namespace vorloop::body {

/// Builds the plant, joins the DDS domain, answers StepRequests until Shutdown or until the
/// orchestrator disappears. Returns 0 after Shutdown, 1 if the orchestrator was lost or the idle
/// timeout ended the loop, 2 for a bad config/URDF or a DDS set-up failure (message on `err`).
/// With args.attach: the lobby loop of common/transport/lobby.h instead (a fresh engine per run,
/// built from the texts of the join; exit 0 after SIGINT/SIGTERM).
int RunBodyServe(const ServerArgs& args, std::ostream& err);

}  // namespace vorloop::body
