// The lockstep transport across real, separate network stacks: three Linux network namespaces
// (h1, h2, h3), each with its own veth and address on a bridge that lives in a fourth namespace
// (sw), so nothing is added to the host's own namespace. transport_test_peer serves the brain in
// h1 and the body in h2, its client (an orchestrator with a Barrier) runs in h3; UDP only, with
// initial peers = the other hosts' addresses (a profile written for the test), no multicast, no
// shared memory. Needs root and `ip netns`; skips with a message otherwise.
#include <signal.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <regex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "common/transport/child_process.h"
#include "common/transport/dds.h"
#include "common/transport/transport_config.h"
#include "tests/common/netns_hosts.h"

namespace vt = vorloop::transport;
namespace fs = std::filesystem;
using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

namespace {

using vorloop::testing::NetnsHosts;
using vorloop::testing::ReadWholeFile;

// Hosts h1..h3 of a NetnsHosts; peers get a UDP-only profile "udp_ns" per host.
class NetnsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("vl_netns_" + std::to_string(::getpid()));
    fs::create_directories(dir_);
    const std::string why = net_.Create(dir_, 3);
    if (!why.empty()) GTEST_SKIP() << why;
    for (size_t i = 0; i < net_.size(); ++i) {
      profiles_.push_back(net_.WriteUdpProfiles(i, VL_DDS_PROFILES_XML));
    }
    domain_ = vt::DomainIdFromPid();
    run_id_ = 1000 + static_cast<uint64_t>(::getpid());
  }

  void TearDown() override {
    procs_.clear();  // stops (SIGTERM, then SIGKILL) and reaps what still runs
    const std::string err = net_.Destroy();
    if (!err.empty()) ADD_FAILURE() << err;
    if (HasFailure()) {
      for (const auto& e : fs::directory_iterator(dir_)) {
        if (e.path().extension() == ".xml") continue;
        std::cout << "---- " << e.path().filename().string() << ":\n" << ReadWholeFile(e.path());
      }
    }
    fs::remove_all(dir_);
  }

  // transport_test_peer in host i's namespace.
  vt::ChildProcess* StartPeer(size_t host, const std::string& label,
                              std::vector<std::string> args) {
    return StartPeerWith(host, label, "udp_ns", profiles_[host], std::move(args));
  }

  // The same with participant profile `profile` of `profiles`.
  vt::ChildProcess* StartPeerWith(size_t host, const std::string& label, const std::string& profile,
                                  const fs::path& profiles, std::vector<std::string> args) {
    std::vector<std::string> all = {
        "--domain",   std::to_string(domain_), "--profile", profile,
        "--profiles", profiles.string(),       "--run-id",  std::to_string(run_id_)};
    all.insert(all.end(), args.begin(), args.end());
    vt::ChildSpec spec = net_.InHost(host, VL_TEST_PEER, all);
    spec.stdout_file = dir_ / (label + ".out");
    spec.stderr_file = dir_ / (label + ".err");
    procs_.push_back(std::make_unique<vt::ChildProcess>(spec));
    return procs_.back().get();
  }

  // Waits until `label`.out contains `text`; false after `timeout`.
  bool WaitForOutput(const std::string& label, const std::string& text,
                     std::chrono::nanoseconds timeout) {
    const auto deadline = Clock::now() + timeout;
    while (ReadWholeFile(dir_ / (label + ".out")).find(text) == std::string::npos) {
      if (Clock::now() >= deadline) return false;
      std::this_thread::sleep_for(20ms);
    }
    return true;
  }

  std::string Output(const std::string& label) { return ReadWholeFile(dir_ / (label + ".out")); }

  fs::path dir_;
  std::vector<fs::path> profiles_;
  std::vector<std::unique_ptr<vt::ChildProcess>> procs_;
  int domain_{0};
  uint64_t run_id_{0};
  NetnsHosts net_;
};

// "median_us":X of the histogram `name` in a TimingsJson line.
double MedianUs(const std::string& timings, const std::string& name, const char* key) {
  const std::regex re("\"" + name + "\":\\{[^}]*\"" + key + "\":([0-9.]+)");
  std::smatch m;
  return std::regex_search(timings, m, re) ? std::stod(m[1]) : -1;
}

TEST_F(NetnsTest, ServersInTwoNamespacesAreSteppedFromAThirdOverUdp) {
  vt::ChildProcess* brain = StartPeer(
      0, "brain",
      {"--mode", "serve", "--role", "brain", "--name", "brain", "--idle-timeout-ms", "30000"});
  vt::ChildProcess* body = StartPeer(
      1, "body",
      {"--mode", "serve", "--role", "body", "--name", "body", "--idle-timeout-ms", "30000"});
  vt::ChildProcess* client = StartPeer(
      2, "client", {"--mode", "client", "--name", "brain", "--body", "body", "--windows", "500"});
  ASSERT_TRUE(WaitForOutput("client", "timings ", 60s)) << Output("client");
  const std::string out = Output("client");
  ASSERT_NE(out.find("stepped 500"), std::string::npos) << out;
  std::cout << "round trip over veth/bridge (us): median "
            << MedianUs(out, "round_trip", "median_us") << ", p99 "
            << MedianUs(out, "round_trip", "p99_us") << std::endl;
  // The orchestrator disappears (SIGKILL): both servers notice it by themselves (lease) and exit
  // with 3 ("orchestrator lost"): nothing is left behind in the other namespaces.
  ASSERT_EQ(::kill(client->pid(), SIGKILL), 0);
  const auto b = brain->WaitFor(15s);
  const auto d = body->WaitFor(15s);
  ASSERT_TRUE(b && d) << "a server outlived its orchestrator by 15 s";
  EXPECT_EQ(b->Describe(), "exited with code 3") << Output("brain");
  EXPECT_EQ(d->Describe(), "exited with code 3") << Output("body");
}

// A host's link is cut mid-run (`ip link set e0 down` in the brain's namespace): the barrier
// reports the brain by name within its reply timeout (2 s here), stops the body cleanly, and the
// cut-off brain ends by itself (orchestrator lost); no process is left behind.
TEST_F(NetnsTest, CutLinkIsReportedByTheBarrierWithinTheTimeout) {
  vt::ChildProcess* brain = StartPeer(
      0, "brain",
      {"--mode", "serve", "--role", "brain", "--name", "brain", "--idle-timeout-ms", "30000"});
  vt::ChildProcess* body = StartPeer(
      1, "body",
      {"--mode", "serve", "--role", "body", "--name", "body", "--idle-timeout-ms", "30000"});
  vt::ChildProcess* client =
      StartPeer(2, "client",
                {"--mode", "client", "--name", "brain", "--body", "body", "--windows", "100",
                 "--keep-stepping", "1", "--reply-timeout-ms", "2000"});
  ASSERT_TRUE(WaitForOutput("client", "stepped 100", 60s)) << Output("client");
  const auto t0 = Clock::now();
  ASSERT_EQ(net_.SetLink(0, false), "");
  // The report is the client's line; its exit follows after Barrier::Shutdown, which waits up
  // to 2 s for the cut-off brain's confirmation.
  ASSERT_TRUE(WaitForOutput("client", "client failed", 10s))
      << "the barrier did not report the cut link within 10 s: " << Output("client");
  const auto elapsed = Clock::now() - t0;
  const auto c = client->WaitFor(5s);
  ASSERT_TRUE(c) << "the client did not exit after its report";
  EXPECT_EQ(c->Describe(), "exited with code 1");
  const std::string out = Output("client");
  EXPECT_NE(out.find("client failed at window"), std::string::npos) << out;
  EXPECT_NE(out.find("server 'brain'"), std::string::npos) << out;
  EXPECT_LT(elapsed, 2s + 1500ms) << out;
  std::cout << "cut link reported after "
            << std::chrono::duration_cast<std::chrono::milliseconds>(elapsed).count()
            << " ms: " << out.substr(out.find("client failed")) << std::endl;
  const auto d = body->WaitFor(10s);
  ASSERT_TRUE(d) << "the body server did not stop";
  EXPECT_EQ(d->Describe(), "exited with code 0") << Output("body");  // Shutdown received
  const auto b = brain->WaitFor(15s);
  ASSERT_TRUE(b) << "the cut-off brain server did not end by itself";
  EXPECT_EQ(b->Describe(), "exited with code 3") << Output("brain");  // orchestrator lost
}

// Fast DDS's Discovery Server instead of initial peers: the server (`fast-discovery-server -i 0`,
// what `fastdds discovery` runs) in the orchestrator's namespace h3, every peer a CLIENT of it
// with no initial peers. Before the server starts nobody finds anybody (so discovery really goes
// through it); after, the client joins both servers and steps 500 windows.
TEST_F(NetnsTest, DiscoveryServerInTheOrchestratorsNamespaceJoinsTheHosts) {
  const fs::path server_bin = "/usr/bin/fast-discovery-server";
  if (!fs::exists(server_bin)) {
    GTEST_SKIP() << server_bin.string() << " is missing (Debian package fastdds-tools)";
  }
  const int port = 11811;  // the tool's default; each namespace has ports of its own
  std::vector<fs::path> ds;
  for (size_t i = 0; i < net_.size(); ++i) {
    ds.push_back(net_.WriteDiscoveryClientProfiles(i, VL_DDS_PROFILES_XML, net_.addr(2), port));
  }
  vt::ChildProcess* brain = StartPeerWith(
      0, "brain", "udp_ds", ds[0],
      {"--mode", "serve", "--role", "brain", "--name", "brain", "--idle-timeout-ms", "30000"});
  vt::ChildProcess* body = StartPeerWith(
      1, "body", "udp_ds", ds[1],
      {"--mode", "serve", "--role", "body", "--name", "body", "--idle-timeout-ms", "30000"});
  vt::ChildProcess* client =
      StartPeerWith(2, "client", "udp_ds", ds[2],
                    {"--mode", "client", "--name", "brain", "--body", "body", "--windows", "500"});
  std::this_thread::sleep_for(2s);
  ASSERT_EQ(Output("client").find("stepped"), std::string::npos)
      << "the peers found each other without the discovery server: " << Output("client");
  const auto t0 = Clock::now();
  vt::ChildSpec spec =
      net_.InHost(2, server_bin, {"-i", "0", "-l", net_.addr(2), "-p", std::to_string(port)});
  spec.stdout_file = dir_ / "discovery_server.out";
  spec.stderr_file = dir_ / "discovery_server.err";
  procs_.push_back(std::make_unique<vt::ChildProcess>(spec));
  vt::ChildProcess* server = procs_.back().get();
  ASSERT_TRUE(WaitForOutput("client", "timings ", 60s)) << Output("client");
  const std::string out = Output("client");
  ASSERT_NE(out.find("stepped 500"), std::string::npos) << out;
  EXPECT_FALSE(server->Poll()) << "the discovery server ended during the run";
  std::cout << "through the discovery server: joined and stepped 500 windows "
            << std::chrono::duration_cast<std::chrono::milliseconds>(Clock::now() - t0).count()
            << " ms after it started; round trip (us): median "
            << MedianUs(out, "round_trip", "median_us") << ", p99 "
            << MedianUs(out, "round_trip", "p99_us") << std::endl;
  ASSERT_EQ(::kill(client->pid(), SIGKILL), 0);
  const auto b = brain->WaitFor(15s);
  const auto d = body->WaitFor(15s);
  ASSERT_TRUE(b && d) << "a server outlived its orchestrator by 15 s";
  EXPECT_EQ(b->Describe(), "exited with code 3") << Output("brain");
  EXPECT_EQ(d->Describe(), "exited with code 3") << Output("body");
  server->Signal(SIGINT);  // the tool ends cleanly on SIGINT (its shared-memory files too)
  EXPECT_TRUE(server->WaitFor(5s)) << "the discovery server did not end on SIGINT";
}

// tc netem: 1 ms delay on every host's link (so 1 ms per hop, 2 ms per round trip). The barrier's
// round trip must grow by at least that; the figures are printed for docs/. Skips where the
// kernel has no sch_netem.
TEST_F(NetnsTest, NetemDelayOfOneMillisecondPerHopShowsInTheRoundTrip) {
  const std::string probe = net_.AddNetemDelay(0, "1ms");
  if (!probe.empty()) {
    GTEST_SKIP() << "tc netem is not available (the kernel lacks sch_netem?): " << probe;
  }
  ASSERT_EQ(net_.AddNetemDelay(1, "1ms"), "");
  ASSERT_EQ(net_.AddNetemDelay(2, "1ms"), "");
  vt::ChildProcess* brain = StartPeer(
      0, "brain",
      {"--mode", "serve", "--role", "brain", "--name", "brain", "--idle-timeout-ms", "30000"});
  vt::ChildProcess* body = StartPeer(
      1, "body",
      {"--mode", "serve", "--role", "body", "--name", "body", "--idle-timeout-ms", "30000"});
  vt::ChildProcess* client = StartPeer(
      2, "client", {"--mode", "client", "--name", "brain", "--body", "body", "--windows", "300"});
  ASSERT_TRUE(WaitForOutput("client", "timings ", 60s)) << Output("client");
  const std::string out = Output("client");
  const double median = MedianUs(out, "round_trip", "median_us");
  std::cout << "round trip with 1 ms netem per hop (us): median " << median << ", p99 "
            << MedianUs(out, "round_trip", "p99_us") << std::endl;
  EXPECT_GE(median, 2000) << out;
  ASSERT_EQ(::kill(client->pid(), SIGKILL), 0);
  EXPECT_TRUE(brain->WaitFor(15s) && body->WaitFor(15s));
}

}  // namespace
