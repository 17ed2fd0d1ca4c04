// Serve mode of the brain server process: BrainService behind a transport::StepServer.
#pragma once

#include <ostream>

#include "common/server_args.h"

namespace vorloop::brain {

/// Builds the network, joins the DDS domain, answers StepRequests until Shutdown or until the
/// orchestrator disappears, then writes the final weights into args.out_dir (if set).
/// Returns the process exit code: 0 after Shutdown, 1 if the orchestrator was lost or the idle
/// timeout ended the loop, 2 for a bad config or a DDS set-up failure (message on `err`).
/// With args.attach: the lobby loop of common/transport/lobby.h instead (a fresh engine per run,
/// built from the texts of the join; exit 0 after SIGINT/SIGTERM).
int RunBrainServe(const ServerArgs& args, std::ostream& err);

}  // namespace vorloop::brain
