#include "brain_server/serve.h"

#include <chrono>
#include <exception>

#include "brain_server/brain_service.h"
#include "brain_server/offline.h"
#include "common/state/service_state.h"
#include "common/transport/server_process.h"

namespace vorloop::brain {

int RunBrainServe(const ServerArgs& args, std::ostream& err) {
  try {
    BrainService service(args.config, args.seed);
    PrintNetworkSummary(service.network(), err);
    transport::Participant participant(transport::TransportConfigFor(args), "vorloop " + args.name);
    transport::StepServerOptions opts =
        transport::StepServerOptionsFor(args, "brain", service.config_sha256());
    // Checkpoints: the complete state between two windows, as the in-process link saves it.
    opts.save_state = [&service] { return state::SaveServiceState(service); };
    opts.load_state = [&service, &args](std::span<const uint8_t> bytes, uint64_t window) {
      state::LoadServiceState(service, bytes, window,
                              "state sent to brain server '" + args.name + "'");
    };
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
