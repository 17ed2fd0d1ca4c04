#include "body_server/serve.h"

#include <chrono>
#include <exception>
#include <functional>

#include "body_server/body_service.h"
#include "common/state/service_state.h"
#include "common/transport/lobby.h"
#include "common/transport/server_process.h"

namespace vorloop::body {

namespace {

// One run of `service` over `participant`: the same for a launched and an attached server.
// `serving` is called with the StepServer once its endpoints exist (attach: then the join reply
// goes out) and with nullptr after Serve() returned.
int ServeRun(BodyService& service, transport::Participant& participant, const ServerArgs& args,
             std::ostream& err, const std::function<void(transport::StepServerBase*)>& serving) {
  // ROS 2 view of the same samples (topic /icub/joints, default partition), stamped with
  // simulated time. Observer profile: its keep-last write never waits for a slow reader.
  auto ros_joints = participant.MakeWriter<sensor_msgs::msg::JointState>(
      transport::topics::kRos2Joints, participant.config().observer_writer_profile);
  sensor_msgs::msg::JointState ros;
  ros.header().frame_id(service.root_link());
  ros.name(service.plant().joint_names());

  transport::StepServerOptions opts =
      transport::StepServerOptionsFor(args, "body", service.config_sha256());
  // Checkpoints: the complete state between two windows, as the in-process link saves it.
  opts.save_state = [&service] { return state::SaveServiceState(service); };
  opts.load_state = [&service, &args](std::span<const uint8_t> bytes, uint64_t window) {
    state::LoadServiceState(service, bytes, window,
                            "state sent to body server '" + args.name + "'");
  };
  transport::StepServer<msg::JointCommands, msg::JointState> server(
      participant, opts,
      [&](const msg::StepRequest& req, const msg::JointCommands& in, msg::JointState* out,
          std::string* detail) {
        const msg::StepStatus s = service.Step(req.window(), req.duration_ns(), in, out, detail);
        if (s != msg::STEP_OK) return s;
        const JointState& q = service.last_sample();
        ros.header().stamp().sec(static_cast<int32_t>(out->sim_time_ns() / 1'000'000'000));
        ros.header().stamp().nanosec(static_cast<uint32_t>(out->sim_time_ns() % 1'000'000'000));
        ros.position().assign(q.position.begin(), q.position.end());
        ros.velocity().assign(q.velocity.begin(), q.velocity.end());
        ros.effort().assign(q.effort.begin(), q.effort.end());
        ros_joints->Write(ros);  // never blocks (keep-last); the run does not depend on it
        return s;
      });
  serving(&server);
  const transport::ServeResult r = server.Serve();
  serving(nullptr);
  return transport::ReportServeEnd(r, args, "body", err);
}

int RunAttachedBody(transport::AttachedRun& run) {
  const att::JoinRequest& req = *run.request;
  if (req.urdf_text().empty())
    throw transport::JoinRefused("the join carries no URDF text for body '" + run.args.name + "'");
  // A fresh plant per run, from the texts of the join: no file of this host is read.
  BodyService service(req.config_text(), req.config_name(), req.urdf_text(), req.urdf_name());
  return ServeRun(service, *run.participant, run.args, *run.log, [&](transport::StepServerBase* s) {
    if (s != nullptr) run.ready(service.config_sha256(), service.window_ns());
    run.serving(s);
  });
}

}  // namespace

int RunBodyServe(const ServerArgs& args, std::ostream& err) {
  if (args.attach) return transport::RunLobby(args, "body", RunAttachedBody, err);
  try {
    // The participant first: its discovery with the orchestrator runs while the body is built.
    transport::Participant participant(transport::TransportConfigFor(args), "vorloop " + args.name);
    BodyService service(args.config, args.urdf);
    return ServeRun(service, participant, args, err, [](transport::StepServerBase*) {});
  } catch (const std::exception& e) {
    err << "body server '" << args.name << "': " << e.what() << "\n";
    return 2;
  }
}

}  // namespace vorloop::body
