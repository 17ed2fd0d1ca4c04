#include "brain_server/serve.h"

#include <chrono>
#include <exception>

#include "brain_server/brain_service.h"
#include "brain_server/offline.h"
#include "common/transport/server_process.h"

namespace vorloop::brain {

int RunBrainServe(const ServerArgs& args, std::ostream& err) {
  try {
    BrainService service(args.config, args.seed);
    PrintNetworkSummary(service.network(), err);
    transport::Participant participant(transport::TransportConfigFor(args), "vorloop " + args.name);
    const transport::StepServerOptions opts =
        transport::StepServerOptionsFor(args, "brain", service.config_sha256());
    transport::StepServer<msg::BrainInput, msg::BrainOutput> server(
        participant, opts,
        [&service](const msg::StepRequest& req, const msg::BrainInput& in, msg::BrainOutput* out,
                   std::string* detail) {
          return service.Step(req.window(), req.duration_ns(), in, out, detail);
        });
    const transport::ServeResult r = server.Serve();
    if (!args.out_dir.empty()) service.WriteWeights(args.out_dir);
    return transport::ReportServeEnd(r, args, "brain", err);
  } catch (const std::exception& e) {
    err << "brain server '" << args.name << "': " << e.what() << "\n";
    return 2;
  }
}

}  // namespace vorloop::brain
