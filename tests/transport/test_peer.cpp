// A real brain/body stand-in for the transport tests and bench_barrier, run as its own process.
//
//   transport_test_peer --mode serve --role brain|body --name NAME --domain D --profile P
//                       --run-id R [--idle-timeout-ms T] [--work-us U] [--fail-at-window W]
//                       [--state-bytes N] [--drop-request-of W] [--drop-result-of W]
//                       [--answer-in-receive-thread 0|1]
//   transport_test_peer --mode client --name NAME --domain D --profile P --run-id R --windows N
//                       [--body NAME] [--keep-stepping 1] [--reply-timeout-ms T]
//   Both modes: [--profiles XML] (default: configs/dds/vorloop_profiles.xml).
//
// serve: a StepServer whose handler is deterministic arithmetic on its input (the tests recompute
//        the expected output from the input they sent; see ExpectedBrainOutput in the tests):
//   brain: BrainInput -> BrainOutput. readout i = device i: value = sum(rates_hz) + window.
//          Every injected spike {tick, pop, index} becomes an output spike of population `pop`
//          ("pop<pop>", populations in ascending pop order, spikes in input order) with the
//          same tick, index + 1 and multiplicity 1 + index % 2.
//   body:  JointCommands -> JointState. joint i = command i: position = value + window,
//          velocity = 2 * value, effort = mode (0/1/2); sim_time_ns = (window + 1) * duration.
//          The same state is published as ROS 2 sensor_msgs/JointState on rt/icub/joints.
//   --drop-request-of W / --drop-result-of W: the first request of window W is ignored / its
//          first result is computed but not published, as if a best-effort sample were lost
//          (StepServerOptions::test_drop_*; the re-send tests).
//   --answer-in-receive-thread 0: the Serve thread answers the steps instead of the step
//          reader's listener (StepServerOptions::answer_in_receive_thread, default 1).
//   --state-bytes N: the server can save and load its state, an opaque blob of N bytes
//          (initially byte i = i % 251) that load_state replaces with whatever it is given
//          (for the state transfer timings). Without it the server has no save_state/load_state.
// client: an orchestrator with one brain server NAME (and a body server if --body): waits READY,
//         steps N windows, prints "stepped N" and the barrier timings ("timings {...}") and then
//         blocks until killed (the test kills it with SIGKILL). With --keep-stepping 1 it then
//         steps on until the barrier fails, prints "client failed at window K: DETAIL" and
//         exits with 1 (the network fault tests).
// Exit codes: 0 Shutdown, 3 orchestrator lost, 4 idle timeout, 5 transport error, 2 bad usage,
// 1 any other error.
#include <signal.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <iostream>
#include <map>
#include <memory>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "common/transport/barrier.h"
#include "common/transport/step_server.h"

namespace vt = vorloop::transport;
namespace msg = vorloop::msg;

namespace {

struct Args {
  std::map<std::string, std::string> kv;
  std::string Get(const std::string& key, const std::string& def = {}) const {
    const auto it = kv.find(key);
    if (it != kv.end()) return it->second;
    if (def.empty()) throw std::invalid_argument("missing required flag --" + key);
    return def;
  }
  int64_t GetInt(const std::string& key, int64_t lo, int64_t hi,
                 const std::string& def = {}) const {
    const std::string v = Get(key, def);
    size_t used = 0;
    int64_t x = 0;
    try {
      x = std::stoll(v, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != v.size() || x < lo || x > hi) {
      throw std::invalid_argument("flag --" + key + ": value '" + v + "' is not an integer in [" +
                                  std::to_string(lo) + ", " + std::to_string(hi) + "]");
    }
    return x;
  }
};

Args Parse(int argc, char** argv) {
  Args a;
  for (int i = 1; i < argc; ++i) {
    const std::string k = argv[i];
    if (k.rfind("--", 0) != 0 || i + 1 >= argc) {
      throw std::invalid_argument("argument '" + k + "': expected --flag value pairs");
    }
    a.kv[k.substr(2)] = argv[++i];
  }
  return a;
}

vt::TransportConfig Transport(const Args& a) {
  vt::TransportConfig cfg;
  cfg.domain_id = static_cast<int>(a.GetInt("domain", 0, 232));
  cfg.profiles_xml = a.Get("profiles", VL_DDS_PROFILES_XML);
  cfg.participant_profile = a.Get("profile", "shm");
  return cfg;
}

void Work(std::chrono::microseconds us) {
  if (us.count() > 0) std::this_thread::sleep_for(us);
}

int ExitCode(vt::ServeEnd e) {
  switch (e) {
    case vt::ServeEnd::kShutdown:
      return 0;
    case vt::ServeEnd::kOrchestratorLost:
      return 3;
    case vt::ServeEnd::kIdleTimeout:
      return 4;
    case vt::ServeEnd::kTransportError:
      return 5;
    case vt::ServeEnd::kStopRequested:
      return 6;
  }
  return 1;
}

vt::StepServerOptions ServerOptions(const Args& a, const std::string& role) {
  vt::StepServerOptions o;
  o.server = a.Get("name");
  o.role = role;
  o.run_id = static_cast<uint64_t>(a.GetInt("run-id", 0, INT64_MAX));
  o.config_sha256 = std::string(64, role == "brain" ? 'b' : 'd');
  o.idle_timeout = std::chrono::milliseconds(a.GetInt("idle-timeout-ms", 1, 3'600'000, "30000"));
  const int64_t drop_request = a.GetInt("drop-request-of", -1, INT64_MAX, "-1");
  const int64_t drop_result = a.GetInt("drop-result-of", -1, INT64_MAX, "-1");
  if (drop_request >= 0) o.test_drop_request_of = static_cast<uint64_t>(drop_request);
  if (drop_result >= 0) o.test_drop_result_of = static_cast<uint64_t>(drop_result);
  o.answer_in_receive_thread = a.GetInt("answer-in-receive-thread", 0, 1, "1") == 1;
  const int64_t state_bytes = a.GetInt("state-bytes", -1, int64_t{1} << 30, "-1");
  if (state_bytes >= 0) {
    // Shared by both functions; Serve() calls them in its own thread, one at a time.
    auto state = std::make_shared<std::vector<uint8_t>>(static_cast<size_t>(state_bytes));
    for (size_t i = 0; i < state->size(); ++i) (*state)[i] = static_cast<uint8_t>(i % 251);
    o.save_state = [state] { return *state; };
    o.load_state = [state](std::span<const uint8_t> bytes, uint64_t) {
      state->assign(bytes.begin(), bytes.end());
    };
  }
  return o;
}

int ServeBrain(const Args& a, vt::Participant& p) {
  const std::chrono::microseconds work(a.GetInt("work-us", 0, 10'000'000, "0"));
  const int64_t fail_at = a.GetInt("fail-at-window", -1, INT64_MAX, "-1");
  vt::StepServer<msg::BrainInput, msg::BrainOutput> server(
      p, ServerOptions(a, "brain"),
      [&](const msg::StepRequest& req, const msg::BrainInput& in, msg::BrainOutput* out,
          std::string* detail) {
        Work(work);
        if (static_cast<int64_t>(req.window()) == fail_at) {
          *detail = "test failure injected at window " + std::to_string(req.window());
          return msg::STEP_HANDLER_FAILED;
        }
        out->readout_names().clear();
        out->readout_values().clear();
        for (const auto& d : in.devices()) {
          double sum = 0;
          for (double r : d.rates_hz()) sum += r;
          out->readout_names().push_back(d.device());
          out->readout_values().push_back(sum + static_cast<double>(req.window()));
        }
        out->populations().clear();
        std::map<uint16_t, size_t> slot;  // pop id -> index in populations (ascending pop)
        for (const auto& s : in.spikes()) slot.emplace(s.pop(), 0);
        for (auto& [pop, i] : slot) {
          i = out->populations().size();
          out->populations().emplace_back();
          out->populations().back().pop(pop);
          out->populations().back().population("pop" + std::to_string(pop));
        }
        for (const auto& s : in.spikes()) {
          auto& ps = out->populations()[slot[s.pop()]];
          ps.tick().push_back(s.tick());
          ps.index().push_back(s.index() + 1);
          ps.multiplicity().push_back(static_cast<uint16_t>(1 + s.index() % 2));
        }
        return msg::STEP_OK;
      });
  const vt::ServeResult r = server.Serve();
  std::cout << "serve ended: " << vt::ToString(r.end) << " after " << r.windows_done
            << " windows: " << r.detail << std::endl;
  return ExitCode(r.end);
}

int ServeBody(const Args& a, vt::Participant& p) {
  const std::chrono::microseconds work(a.GetInt("work-us", 0, 10'000'000, "0"));
  const int64_t fail_at = a.GetInt("fail-at-window", -1, INT64_MAX, "-1");
  auto ros = p.MakeWriter<sensor_msgs::msg::JointState>(vt::topics::kRos2Joints,
                                                        p.config().observer_writer_profile);
  sensor_msgs::msg::JointState ros_state;
  vt::StepServer<msg::JointCommands, msg::JointState> server(
      p, ServerOptions(a, "body"),
      [&](const msg::StepRequest& req, const msg::JointCommands& in, msg::JointState* out,
          std::string* detail) {
        Work(work);
        if (static_cast<int64_t>(req.window()) == fail_at) {
          *detail = "test failure injected at window " + std::to_string(req.window());
          return msg::STEP_HANDLER_FAILED;
        }
        out->sim_time_ns(req.t_start_ns() + req.duration_ns());
        out->joints().resize(in.commands().size());
        ros_state.name().clear();
        ros_state.position().clear();
        ros_state.velocity().clear();
        ros_state.effort().clear();
        for (size_t i = 0; i < in.commands().size(); ++i) {
          const msg::JointCommand& c = in.commands()[i];
          msg::JointSample& j = out->joints()[i];
          j.joint(c.joint());
          j.position(c.value() + static_cast<double>(req.window()));
          j.velocity(2.0 * c.value());
          j.effort(static_cast<double>(c.mode()));
          ros_state.name().push_back(j.joint());
          ros_state.position().push_back(j.position());
          ros_state.velocity().push_back(j.velocity());
          ros_state.effort().push_back(j.effort());
        }
        ros_state.header().stamp().sec(static_cast<int32_t>(out->sim_time_ns() / 1'000'000'000));
        ros_state.header().stamp().nanosec(
            static_cast<uint32_t>(out->sim_time_ns() % 1'000'000'000));
        ros_state.header().frame_id("icub");
        ros->Write(ros_state);
        return msg::STEP_OK;
      });
  const vt::ServeResult r = server.Serve();
  std::cout << "serve ended: " << vt::ToString(r.end) << " after " << r.windows_done
            << " windows: " << r.detail << std::endl;
  return ExitCode(r.end);
}

int RunClient(const Args& a, vt::Participant& p) {
  const auto run_id = static_cast<uint64_t>(a.GetInt("run-id", 0, INT64_MAX));
  const int64_t windows = a.GetInt("windows", 0, 1'000'000);
  const std::string body_name = a.Get("body", "-");
  const bool keep_stepping = a.GetInt("keep-stepping", 0, 1, "0") == 1;
  vt::BarrierOptions opts;
  opts.reply_timeout = std::chrono::milliseconds(a.GetInt("reply-timeout-ms", 1, 600'000, "5000"));
  vt::ServerClient<msg::BrainInput, msg::BrainOutput> brain(p, a.Get("name"), run_id);
  std::unique_ptr<vt::ServerClient<msg::JointCommands, msg::JointState>> body;
  std::vector<vt::ServerLink*> links{&brain};
  if (body_name != "-") {
    body = std::make_unique<vt::ServerClient<msg::JointCommands, msg::JointState>>(p, body_name,
                                                                                   run_id);
    links.push_back(body.get());
  }
  vt::Barrier barrier(links, opts);
  vt::BarrierResult r = barrier.WaitReady();
  int64_t k = 0;
  for (; r.ok && k < windows; ++k) r = barrier.Step(static_cast<uint64_t>(k));
  if (r.ok) {
    std::cout << "stepped " << windows << std::endl;
    std::cout << "timings " << barrier.TimingsJson() << std::endl;
  }
  while (r.ok && keep_stepping) r = barrier.Step(static_cast<uint64_t>(k++));
  if (!r.ok) {
    std::cout << "client failed at window " << (k - 1) << ": " << r.detail << std::endl;
    barrier.Shutdown("client failed");
    return 1;
  }
  for (;;) ::pause();  // until the test kills us
}

}  // namespace

int main(int argc, char** argv) {
  try {
    const Args a = Parse(argc, argv);
    const std::string mode = a.Get("mode", "serve");
    vt::Participant p(Transport(a), "vl_test_" + mode + "_" + a.Get("name"));
    if (mode == "client") return RunClient(a, p);
    if (mode != "serve") throw std::invalid_argument("flag --mode: expected serve or client");
    const std::string role = a.Get("role");
    if (role == "brain") return ServeBrain(a, p);
    if (role == "body") return ServeBody(a, p);
    throw std::invalid_argument("flag --role: value '" + role + "' is not one of brain, body");
  } catch (const std::invalid_argument& e) {
    std::cerr << "transport_test_peer: " << e.what() << std::endl;
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "transport_test_peer: " << e.what() << std::endl;
    return 1;
  }
}
