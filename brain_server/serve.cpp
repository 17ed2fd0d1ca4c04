#include "brain_server/serve.h"

#include <chrono>
#include <exception>
#include <functional>

#include "brain_server/brain_service.h"
#include "brain_server/offline.h"
#include "common/state/service_state.h"
#include "common/transport/lobby.h"
#include "common/transport/server_process.h"

namespace vorloop::brain {

namespace {

// One run of `service` over `participant`: the same for a launched and an attached server.
// `serving` is called with the StepServer once its endpoints exist (attach: then the join reply
// goes out) and with nullptr after Serve() returned.
int ServeRun(BrainService& service, transport::Participant& participant, const ServerArgs& args,
             std::ostream& err, const std::function<void(transport::StepServerBase*)>& serving) {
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
  serving(&server);
  const transport::ServeResult r = server.Serve();
  serving(nullptr);
  if (!args.out_dir.empty()) service.WriteWeights(args.out_dir);
  return transport::ReportServeEnd(r, args, "brain", err);
}

int RunAttachedBrain(transport::AttachedRun& run) {
  const att::JoinRequest& req = *run.request;
  // A fresh engine per run: the next run is the same as on a freshly started server.
  BrainService service(req.config_text(), req.config_name(), run.args.seed);
  PrintNetworkSummary(service.network(), *run.log);
  return ServeRun(service, *run.participant, run.args, *run.log, [&](transport::StepServerBase* s) {
    if (s != nullptr) run.ready(service.config_sha256(), service.window_ns());
    run.serving(s);
  });
}

}  // namespace

int RunBrainServe(const ServerArgs& args, std::ostream& err) {
  if (args.attach) return transport::RunLobby(args, "brain", RunAttachedBrain, err);
  try {
    // The participant first: its discovery with the orchestrator runs while the network is
    // built (the endpoints follow in ServeRun).
    transport::Participant participant(transport::TransportConfigFor(args), "vorloop " + args.name);
    BrainService service(args.config, args.seed);
    PrintNetworkSummary(service.network(), err);
    return ServeRun(service, participant, args, err, [](transport::StepServerBase*) {});
  } catch (const std::exception& e) {
    err << "brain server '" << args.name << "': " << e.what() << "\n";
    return 2;
  }
}

}  // namespace vorloop::brain
