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
    std::vector<std::string> all = {
        "--domain",   std::to_string(domain_),  "--profile", "udp_ns",
        "--profiles", profiles_[host].string(), "--run-id",  std::to_string(run_id_)};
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

}  // namespace
