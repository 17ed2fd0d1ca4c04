#include "body_server/serve.h"

#include <chrono>
#include <exception>

#include "body_server/body_service.h"
#include "common/state/state_io.h"
#include "common/transport/server_process.h"
#include "vorloop/version.h"

namespace vorloop::body {

int RunBodyServe(const ServerArgs& args, std::ostream& err) {
  try {
    BodyService service(args.config, args.urdf);
    transport::Participant participant(transport::TransportConfigFor(args), "vorloop " + args.name);

    // ROS 2 view of the same samples (topic /icub/joints), stamped with simulated time.
    auto ros_joints =
        participant.MakeWriter<sensor_msgs::msg::JointState>(transport::topics::kRos2Joints);
    sensor_msgs::msg::JointState ros;
    ros.header().frame_id("");
    ros.name(service.plant().joint_names());

    transport::StepServerOptions opts =
        transport::StepServerOptionsFor(args, "body", service.config_sha256());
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
      state::StateReader r(bytes, "state sent to body server '" + args.name + "'");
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
          ros_joints->Write(ros);  // best effort for observers; the run does not depend on it
          return s;
        });
    const transport::ServeResult r = server.Serve();
    return transport::ReportServeEnd(r, args, "body", err);
  } catch (const std::exception& e) {
    err << "body server '" << args.name << "': " << e.what() << "\n";
    return 2;
  }
}

}  // namespace vorloop::body
