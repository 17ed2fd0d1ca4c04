#include "brain_server/serve.h"

#include <chrono>
#include <exception>

#include "brain_server/brain_service.h"
#include "brain_server/offline.h"
#include "common/transport/step_server.h"

namespace vorloop::brain {

int RunBrainServe(const ServerArgs& args, std::ostream& err) {
  try {
    BrainService service(args.config, args.seed);
    PrintNetworkSummary(service.network(), err);
    transport::TransportConfig tc;
    tc.domain_id = args.domain_id;
    tc.profiles_xml = args.profiles_xml;
    tc.participant_profile = args.participant_profile;
    transport::Participant participant(tc, "vorloop " + args.name);

    transport::StepServerOptions opts;
    opts.server = args.name;
    opts.role = "brain";
    opts.run_id = args.run_id;
    opts.config_sha256 = service.config_sha256();
    opts.idle_timeout = std::chrono::seconds(args.idle_timeout_s);
    transport::StepServer<msg::BrainInput, msg::BrainOutput> server(
        participant, opts,
        [&service](const msg::StepRequest& req, const msg::BrainInput& in, msg::BrainOutput* out,
                   std::string* detail) {
          return service.Step(req.window(), req.duration_ns(), in, out, detail);
        });
    const transport::ServeResult r = server.Serve();
    if (!args.out_dir.empty()) service.WriteWeights(args.out_dir);
    err << "brain server '" << args.name << "': " << transport::ToString(r.end) << " after "
        << r.windows_done << " windows" << (r.detail.empty() ? "" : ": " + r.detail) << "\n";
    return r.end == transport::ServeEnd::kShutdown ? 0 : 1;
  } catch (const std::exception& e) {
    err << "brain server '" << args.name << "': " << e.what() << "\n";
    return 2;
  }
}

}  // namespace vorloop::brain
