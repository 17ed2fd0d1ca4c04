// bench_barrier: the cost of the 10 ms barrier against a bare Fast DDS request/reply round trip,
// measured in the same run, on the same participant profile, in alternating blocks (so that load
// from other processes on the machine hits both alike). Prints one JSON object per profile.
//
//   bench_barrier [--profile shm|udp_loopback] [--windows N] [--block B] [--servers 1|2]
//                 [--rates R] [--check-targets]
//
// bare:    this process writes StepRequest{k} to a pong process (this binary, --pong), which
//          answers StepReply{k} (WaitSet wake-up, take, write): one message each way. The
//          readers use the participant's step-reader profile (Participant::StepReaderProfile:
//          best effort with shm), as the barrier's do, the writers vl_reliable.
// fanout2: the same to two pongs at once (one message each way per peer): the floor for any
//          barrier over two servers.
// barrier: Barrier::Step(k) with two no-work servers (transport_test_peer brain + body): per
//          server one step sample {request, input} out and one result {reply, output} back
//          (protocol v2), both servers in parallel. --servers 1: brain only (the same exchange
//          as bare, through StepServer/Barrier). --rates: size of the brain input (default 300).
// floor:   the same exchange without DDS, with a forked peer (floor_peer.h): a futex word each
//          way in shared memory, and a UDP datagram each way on 127.0.0.1. The barrier's cost is
//          reported against these too, in the same run ("barrier_minus_futex_us").
// Targets (README.md, "Performance"): barrier median <= 1.3 x bare median, barrier p99 <= 500 us;
// every JSON object says whether they were met ("pass"). Exit code: 0 = measured and printed
// (targets not checked), 1 = a target was missed (only with
// --check-targets), 2 = the bench itself failed (nothing or not everything was measured).
// Nobody spins: every wait is a WaitSet wait (2 shared cores).
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <iostream>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "common/transport/barrier.h"
#include "common/transport/transport_config.h"
#include "tests/transport/floor_peer.h"

namespace vt = vorloop::transport;
namespace msg = vorloop::msg;
namespace fs = std::filesystem;
using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

namespace {

constexpr uint64_t kStopWindow = UINT64_MAX;

// The bare ping-pong's own topics (not part of the lockstep protocol).
std::string PingTopic(const std::string& name) { return "vl_bench/" + name + "/ping"; }
std::string PongTopic(const std::string& name) { return "vl_bench/" + name + "/pong"; }

vt::TransportConfig Config(int domain, const std::string& profile) {
  vt::TransportConfig cfg;
  cfg.domain_id = domain;
  cfg.profiles_xml = VL_DDS_PROFILES_XML;
  cfg.participant_profile = profile;
  return cfg;
}

int Pong(int domain, const std::string& profile, const std::string& name) {
  vt::Participant p(Config(domain, profile), "vl_bench_" + name);
  auto requests = p.MakeReader<msg::StepRequest>(PingTopic(name), p.StepReaderProfile());
  auto replies = p.MakeWriter<msg::StepReply>(PongTopic(name));
  msg::StepRequest req;
  msg::StepReply reply;
  reply.server(name);
  while (requests->WaitTake(&req, 30s)) {
    if (req.window() == kStopWindow) return 0;
    reply.run_id(req.run_id());
    reply.window(req.window());
    if (!replies->Write(reply)) return 5;
  }
  return 4;  // idle: the bench went away
}

struct Bench {
  std::string profile;
  int windows{4000};
  int block{250};
  int servers{2};  // servers in the barrier: 2 (brain + body) or 1 (brain only)
  int rates{300};  // brain input size: rates/3 MF rates + 2*rates/3 CF rates (doubles)
};

std::string Measure(const Bench& b, const fs::path& self) {
  const int domain = vt::DomainIdFromPid();
  const uint64_t run_id = 7;
  const fs::path dir = fs::temp_directory_path() / ("vl_bench_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const auto spec = [&](const std::string& exe, std::vector<std::string> args,
                        const std::string& name) {
    vt::ChildSpec s;
    s.executable = exe;
    s.args = std::move(args);
    s.stdout_file = dir / (name + ".out");
    s.stderr_file = dir / (name + ".err");
    return s;
  };
  // Before any DDS participant of this process exists (the peers are fork()ed).
  vorloop::bench::FloorPeer futex_peer(vorloop::bench::FloorKind::kFutex);
  vorloop::bench::FloorPeer udp_peer(vorloop::bench::FloorKind::kUdp);
  const std::string d = std::to_string(domain);
  const auto pong_spec = [&](const std::string& name) {
    return spec(self.string(), {"--pong", name, "--domain", d, "--profile", b.profile}, name);
  };
  vt::ChildProcess pong(pong_spec("pong"));
  vt::ChildProcess pong2(pong_spec("pong2"));
  const auto peer = [&](const std::string& role) {
    return spec(VL_TEST_PEER,
                {"--mode", "serve", "--role", role, "--name", role, "--domain", d, "--profile",
                 b.profile, "--run-id", std::to_string(run_id), "--idle-timeout-ms", "30000"},
                role);
  };
  vt::ChildProcess brain_proc(peer("brain"));
  vt::ChildProcess body_proc(peer("body"));

  const auto t_participant = Clock::now();
  vt::Participant p(Config(domain, b.profile), "vl_bench_orchestrator");
  const double participant_ms =
      std::chrono::duration<double, std::milli>(Clock::now() - t_participant).count();
  auto ping = p.MakeWriter<msg::StepRequest>(PingTopic("pong"));
  auto pong_replies = p.MakeReader<msg::StepReply>(PongTopic("pong"), p.StepReaderProfile());
  auto ping2 = p.MakeWriter<msg::StepRequest>(PingTopic("pong2"));
  auto pong2_replies = p.MakeReader<msg::StepReply>(PongTopic("pong2"), p.StepReaderProfile());
  vt::ServerClient<msg::BrainInput, msg::BrainOutput> brain(p, "brain", run_id);
  vt::ServerClient<msg::JointCommands, msg::JointState> body(p, "body", run_id);
  brain.WatchProcess(&brain_proc);
  body.WatchProcess(&body_proc);
  std::vector<vt::ServerLink*> links{&brain, &body};
  if (b.servers == 1) links = {&brain};
  vt::Barrier barrier(links);
  const auto t_ready = Clock::now();
  const vt::BarrierResult ready = barrier.WaitReady();
  const double ready_ms = std::chrono::duration<double, std::milli>(Clock::now() - t_ready).count();
  if (!ready.ok) throw std::runtime_error(ready.detail);
  const auto t0 = Clock::now();
  while (ping->matched_readers() == 0 || pong_replies->matched_writers() == 0 ||
         ping2->matched_readers() == 0 || pong2_replies->matched_writers() == 0) {
    if (Clock::now() - t0 > 20s) throw std::runtime_error("pong did not match within 20 s");
    std::this_thread::sleep_for(5ms);
  }
  // Small, realistic inputs: by default 100 MF rates + 200 CF rates for the brain, 3 joints for
  // the body.
  brain.next_input().devices().resize(2);
  brain.next_input().devices()[0].device("mf");
  brain.next_input().devices()[0].rates_hz().assign(static_cast<size_t>(b.rates / 3), 10.0);
  brain.next_input().devices()[1].device("cf");
  brain.next_input().devices()[1].rates_hz().assign(static_cast<size_t>(b.rates - b.rates / 3),
                                                    1.0);
  body.next_input().commands().resize(3);
  for (auto& c : body.next_input().commands()) {
    c.joint("neck_yaw");
    c.mode(msg::JOINT_VELOCITY);
  }

  vt::LogHistogram floor_futex, floor_udp, bare, fanout, step;
  msg::StepRequest req;
  req.run_id(run_id);
  req.server("pong");
  msg::StepReply reply;
  uint64_t k_bare = 0;
  uint64_t k_barrier = 0;
  const int warmup = 100;
  for (int done = -warmup; done < b.windows;) {
    const int n = done < 0 ? warmup : std::min(b.block, b.windows - done);
    using Floor = std::pair<vorloop::bench::FloorPeer*, vt::LogHistogram*>;
    for (const Floor& f : {Floor{&futex_peer, &floor_futex}, Floor{&udp_peer, &floor_udp}}) {
      for (int i = 0; i < n; ++i) {  // the floor: no DDS
        const auto s = Clock::now();
        if (!f.first->Round()) throw std::runtime_error("floor peer round trip failed");
        if (done >= 0) f.second->Record(Clock::now() - s);
      }
    }
    // The reply of window k_bare from `r`. The readers are the participants' step readers
    // (best effort with the shm profile, as the barrier's): a ping written before the pong's
    // reader had matched ours is dropped, so in the warm-up a ping without a reply within 100 ms
    // is written again (`again`); afterwards a lost sample fails the bench.
    const auto await = [&](vt::Reader<msg::StepReply>* r, const std::function<bool()>& again) {
      for (int attempts = 0;; ++attempts) {
        const bool warm = done < 0 && attempts < 50;
        while (r->WaitTake(&reply,
                           warm ? std::chrono::nanoseconds(100ms) : std::chrono::nanoseconds(5s))) {
          if (reply.window() == k_bare) return;
        }
        if (!warm) throw std::runtime_error("pong timed out");
        if (!again()) throw std::runtime_error("ping write failed");
      }
    };
    for (int i = 0; i < n; ++i) {  // bare round trips
      req.window(k_bare);
      const auto s = Clock::now();
      if (!ping->Write(req)) throw std::runtime_error("ping write failed");
      await(pong_replies.get(), [&] { return ping->Write(req); });
      if (done >= 0) bare.Record(Clock::now() - s);
      ++k_bare;
    }
    for (int i = 0; i < n; ++i) {  // one request/reply each to two pongs, in parallel
      req.window(k_bare);
      const auto s = Clock::now();
      if (!ping->Write(req) || !ping2->Write(req)) throw std::runtime_error("ping write failed");
      await(pong_replies.get(), [&] { return ping->Write(req); });
      await(pong2_replies.get(), [&] { return ping2->Write(req); });
      if (done >= 0) fanout.Record(Clock::now() - s);
      ++k_bare;
    }
    for (int i = 0; i < n; ++i) {  // barrier windows
      const auto s = Clock::now();
      const vt::BarrierResult r = barrier.Step(k_barrier++);
      if (!r.ok) throw std::runtime_error(r.detail);
      if (done >= 0) step.Record(Clock::now() - s);
    }
    done += n;
  }
  req.window(kStopWindow);
  ping->Write(req);
  ping2->Write(req);
  ping->WaitAcknowledged(1s);
  ping2->WaitAcknowledged(1s);
  barrier.Shutdown("bench done");
  pong.WaitFor(5s);
  pong2.WaitFor(5s);
  brain_proc.WaitFor(5s);
  body_proc.WaitFor(5s);
  fs::remove_all(dir);

  if (bare.count() == 0 || fanout.count() == 0 || step.count() == 0) {
    throw std::runtime_error("no round trip was measured");
  }
  const double ratio = static_cast<double>(step.median().count()) /
                       static_cast<double>(std::max<int64_t>(1, bare.median().count()));
  const double p99_us = static_cast<double>(step.p99().count()) / 1e3;
  const double over_futex_us =
      static_cast<double>(step.median().count() - floor_futex.median().count()) / 1e3;
  char buf[320];
  std::snprintf(buf, sizeof buf,
                "\"participant_create_ms\":%.1f,\"wait_ready_ms\":%.1f,"
                "\"barrier_minus_futex_us\":%.1f,\"median_ratio\":%.3f,\"median_ratio_max\":1.3,"
                "\"barrier_p99_us\":%.1f,"
                "\"barrier_p99_max_us\":500,\"pass\":%s",
                participant_ms, ready_ms, over_futex_us, ratio, p99_us,
                (ratio <= 1.3 && p99_us <= 500) ? "true" : "false");
  return "{\"profile\":\"" + b.profile + "\",\"windows\":" + std::to_string(b.windows) +
         ",\"servers\":" + std::to_string(b.servers) + ",\"rates\":" + std::to_string(b.rates) +
         ",\"floor_futex_rtt\":" + floor_futex.ToJson() +
         ",\"floor_udp_rtt\":" + floor_udp.ToJson() + ",\"bare_rtt\":" + bare.ToJson() +
         ",\"fanout2_rtt\":" + fanout.ToJson() + ",\"barrier_step\":" + step.ToJson() +
         ",\"barrier_stages\":" + barrier.TimingsJson() + "," + buf + "}";
}

}  // namespace

int main(int argc, char** argv) {
  try {
    std::vector<std::string> args(argv + 1, argv + argc);
    std::string profile;
    int domain = -1;
    Bench b;
    bool pong = false;
    bool check_targets = false;
    std::string pong_name;
    for (size_t i = 0; i < args.size(); ++i) {
      const auto value = [&]() -> std::string {
        if (i + 1 >= args.size()) throw std::invalid_argument(args[i] + " needs a value");
        return args[++i];
      };
      if (args[i] == "--pong") {
        pong = true;
        pong_name = value();
      } else if (args[i] == "--profile") {
        profile = value();
      } else if (args[i] == "--domain") {
        domain = std::stoi(value());
      } else if (args[i] == "--windows") {
        b.windows = std::stoi(value());
      } else if (args[i] == "--block") {
        b.block = std::stoi(value());
      } else if (args[i] == "--servers") {
        b.servers = std::stoi(value());
      } else if (args[i] == "--rates") {
        b.rates = std::stoi(value());
      } else if (args[i] == "--check-targets") {
        check_targets = true;
      } else {
        throw std::invalid_argument(
            "unknown argument '" + args[i] +
            "' (expected --profile, --windows, --block, --servers, --rates, --check-targets)");
      }
    }
    if (b.windows < 1 || b.block < 1 || b.rates < 0 || (b.servers != 1 && b.servers != 2)) {
      throw std::invalid_argument("--windows/--block must be >= 1, --rates >= 0, --servers 1 or 2");
    }
    if (pong) return Pong(domain, profile, pong_name);
    const fs::path self = fs::read_symlink("/proc/self/exe");
    std::vector<std::string> profiles = profile.empty()
                                            ? std::vector<std::string>{"shm", "udp_loopback"}
                                            : std::vector<std::string>{profile};
    bool pass = true;
    for (const auto& pr : profiles) {
      b.profile = pr;
      const std::string json = Measure(b, self);
      std::cout << json << std::endl;
      pass = pass && json.find("\"pass\":true") != std::string::npos;
    }
    return check_targets && !pass ? 1 : 0;
  } catch (const std::exception& e) {
    std::cerr << "bench_barrier: " << e.what() << std::endl;
    return 2;
  }
}
