#include "brain_server/serve.h"

#include <chrono>
#include <exception>

#include "brain_server/brain_service.h"
#include "brain_server/offline.h"
#include "common/state/state_io.h"
#include "common/transport/server_process.h"
#include "vorloop/version.h"

namespace vorloop::brain {

int RunBrainServe(const ServerArgs& args, std::ostream& err) {
  try {
    BrainService service(args.config, args.seed);
    PrintNetworkSummary(service.network(), err);
    transport::Participant participant(transport::TransportConfigFor(args), "vorloop " + args.name);
    transport::StepServerOptions opts =
        transport::StepServerOptionsFor(args, "brain", service.config_sha256());
    // Checkpoints: the complete state between two windows, as the in-process link saves it.
    opts.save_state = [&service] {
      state::StateWriter w;
      service.SaveState(w);
      return w.Take();
    };
    opts.load_state = [&service, &args](std::span<const uint8_t> bytes, uint64_t window) {
      // A state for another window than the request's is refused and the old state kept.
      state::StateWriter previous;
      service.SaveState(previous);
      state::StateReader r(bytes, "state sent to brain server '" + args.name + "'");
      service.LoadState(r);
      r.ExpectEnd();
      if (service.next_window() != window) {
        const uint64_t got = service.next_window();
        state::StateReader back(previous.bytes(), "previous state");
        service.LoadState(back);
        throw std::runtime_error("the state resumes at window " + std::to_string(got) +
                                 ", the request says " + std::to_string(window));
      }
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
