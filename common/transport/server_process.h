// What every server process does around its StepServer, in one place: join the DDS domain named
// by its command line (common/server_args.h), fill the lifecycle options, report how it ended.
#pragma once

#include <ostream>
#include <string>

#include "common/server_args.h"
#include "common/transport/dds.h"
#include "common/transport/step_server.h"

namespace vorloop::transport {

/// The DDS settings of a server launched with `args`.
TransportConfig TransportConfigFor(const ServerArgs& args);

/// StepServer options for a server of `role` launched with `args` that loaded a config with hash
/// `config_sha256`.
StepServerOptions StepServerOptionsFor(const ServerArgs& args, std::string role,
                                       std::string config_sha256);

/// Writes "<role> server '<name>': <how it ended> after N windows[: detail]" and returns the
/// process exit code: 0 after a Shutdown, 1 otherwise (orchestrator lost, idle, transport error).
int ReportServeEnd(const ServeResult& result, const ServerArgs& args, const std::string& role,
                   std::ostream& err);

}  // namespace vorloop::transport
