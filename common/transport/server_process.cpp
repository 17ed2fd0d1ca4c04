#include "common/transport/server_process.h"

#include <chrono>

namespace vorloop::transport {

TransportConfig TransportConfigFor(const ServerArgs& args) {
  TransportConfig tc;
  tc.domain_id = args.domain_id;
  tc.profiles_xml = args.profiles_xml;
  tc.participant_profile = args.participant_profile;
  tc.security_dir = args.security_dir;
  tc.security_identity = args.name;
  tc.peer_lease = std::chrono::milliseconds(args.peer_lease_ms);
  return tc;
}

StepServerOptions StepServerOptionsFor(const ServerArgs& args, std::string role,
                                       std::string config_sha256) {
  StepServerOptions opts;
  opts.server = args.name;
  opts.role = std::move(role);
  opts.run_id = args.run_id;
  opts.config_sha256 = std::move(config_sha256);
  opts.idle_timeout = std::chrono::seconds(args.idle_timeout_s);
  return opts;
}

int ReportServeEnd(const ServeResult& result, const ServerArgs& args, const std::string& role,
                   std::ostream& err) {
  err << role << " server '" << args.name << "': " << ToString(result.end) << " after "
      << result.windows_done << " windows" << (result.detail.empty() ? "" : ": " + result.detail)
      << "\n";
  return result.end == ServeEnd::kShutdown ? 0 : 1;
}

}  // namespace vorloop::transport
