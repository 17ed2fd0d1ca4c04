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

namespace vt = vorloop::transport;
namespace fs = std::filesystem;
using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

namespace {

std::string ReadFile(const fs::path& p) {
  std::ifstream f(p);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

fs::path IpTool() {
  for (const char* p : {"/usr/sbin/ip", "/sbin/ip", "/usr/bin/ip", "/bin/ip"}) {
    if (fs::exists(p)) return p;
  }
  return {};
}

// Runs `ip ARGS` and returns "" on success, else the command and its output.
std::string Ip(const std::vector<std::string>& args, const fs::path& log) {
  vt::ChildSpec spec;
  spec.executable = IpTool();
  spec.args = args;
  spec.stdout_file = log;
  spec.stderr_file = log;
  vt::ChildProcess p(spec);
  const auto st = p.WaitFor(10s);
  if (st && st->ok()) return {};
  std::string cmd = "ip";
  for (const auto& a : args) cmd += " " + a;
  return cmd + ": " + (st ? st->Describe() : "timed out") + ": " + ReadFile(log);
}

// The host's profiles plus a UDP participant profile "udp_ns" for the host with address `own`:
// interface white list, unicast locators = own address, initial peers = the other hosts.
fs::path WriteProfiles(const fs::path& dir, const std::string& own,
                       const std::vector<std::string>& peers) {
  std::string xml = ReadFile(VL_DDS_PROFILES_XML);
  const std::string transport =
      "<transport_descriptor><transport_id>vl_udp_ns</transport_id><type>UDPv4</type>"
      "<sendBufferSize>4194304</sendBufferSize><receiveBufferSize>4194304</receiveBufferSize>"
      "<maxInitialPeersRange>4</maxInitialPeersRange><interfaceWhiteList><address>" +
      own + "</address></interfaceWhiteList></transport_descriptor>\n";
  const auto locator = [](const std::string& a) {
    return "<locator><udpv4><address>" + a + "</address></udpv4></locator>";
  };
  std::string initial;
  for (const auto& p : peers) initial += locator(p);
  const std::string participant =
      "<participant profile_name=\"udp_ns\"><rtps><builtin><discovery_config>"
      "<leaseDuration><sec>3</sec><nanosec>0</nanosec></leaseDuration>"
      "<leaseAnnouncement><sec>0</sec><nanosec>100000000</nanosec></leaseAnnouncement>"
      "</discovery_config><metatrafficUnicastLocatorList>" +
      locator(own) + "</metatrafficUnicastLocatorList><initialPeersList>" + initial +
      "</initialPeersList></builtin><defaultUnicastLocatorList>" + locator(own) +
      "</defaultUnicastLocatorList><userTransports><transport_id>vl_udp_ns</transport_id>"
      "</userTransports><useBuiltinTransports>false</useBuiltinTransports></rtps>"
      "</participant>\n";
  const auto t = xml.find("</transport_descriptors>");
  if (t == std::string::npos) throw std::runtime_error("no </transport_descriptors> in profiles");
  xml.insert(t, transport);
  const auto p = xml.find("<participant ");
  if (p == std::string::npos) throw std::runtime_error("no <participant> in profiles");
  xml.insert(p, participant);
  const fs::path out = dir / ("profiles_" + own + ".xml");
  std::ofstream(out) << xml;
  return out;
}

// sw holds bridge br0; host i (1..3) is namespace h<i> with veth e0 = 10.231.0.<i>/24, its peer
// s<i> on the bridge.
class NetnsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("vl_netns_" + std::to_string(::getpid()));
    fs::create_directories(dir_);
    if (::geteuid() != 0 || IpTool().empty()) {
      GTEST_SKIP() << "needs root and the `ip` tool (iproute2) for network namespaces";
    }
    const std::string tag = "vl" + std::to_string(::getpid());
    sw_ = tag + "sw";
    const std::string probe = Ip({"netns", "add", sw_}, dir_ / "ip.log");
    if (!probe.empty()) GTEST_SKIP() << "network namespaces are not available here: " << probe;
    created_.push_back(sw_);
    for (int i = 1; i <= 3; ++i) {
      hosts_.push_back(tag + "h" + std::to_string(i));
      addrs_.push_back("10.231.0." + std::to_string(i));
    }
    std::vector<std::vector<std::string>> cmds = {
        {"-n", sw_, "link", "add", "br0", "type", "bridge"},
        {"-n", sw_, "link", "set", "br0", "up"}};
    for (size_t i = 0; i < hosts_.size(); ++i) {
      std::string s = "s";  // not "s" + to_string(): g++ 12 -Wrestrict false positive
      s += std::to_string(i + 1);
      ASSERT_EQ(Ip({"netns", "add", hosts_[i]}, dir_ / "ip.log"), "");
      created_.push_back(hosts_[i]);
      cmds.push_back(
          {"-n", hosts_[i], "link", "add", "e0", "type", "veth", "peer", "name", s, "netns", sw_});
      cmds.push_back({"-n", sw_, "link", "set", s, "master", "br0"});
      cmds.push_back({"-n", sw_, "link", "set", s, "up"});
      cmds.push_back({"-n", hosts_[i], "addr", "add", addrs_[i] + "/24", "dev", "e0"});
      cmds.push_back({"-n", hosts_[i], "link", "set", "e0", "up"});
      cmds.push_back({"-n", hosts_[i], "link", "set", "lo", "up"});
    }
    for (const auto& c : cmds) ASSERT_EQ(Ip(c, dir_ / "ip.log"), "");
    for (size_t i = 0; i < hosts_.size(); ++i) {
      std::vector<std::string> peers;
      for (size_t j = 0; j < hosts_.size(); ++j) {
        if (j != i) peers.push_back(addrs_[j]);
      }
      profiles_.push_back(WriteProfiles(dir_, addrs_[i], peers));
    }
    domain_ = vt::DomainIdFromPid();
    run_id_ = 1000 + static_cast<uint64_t>(::getpid());
  }

  void TearDown() override {
    procs_.clear();  // stops (SIGTERM, then SIGKILL) and reaps what still runs
    for (const auto& ns : created_) {
      const std::string err = Ip({"netns", "del", ns}, dir_ / "ip.log");
      if (!err.empty()) ADD_FAILURE() << err;
    }
    if (HasFailure()) {
      for (const auto& e : fs::directory_iterator(dir_)) {
        if (e.path().extension() == ".xml") continue;
        std::cout << "---- " << e.path().filename().string() << ":\n" << ReadFile(e.path());
      }
    }
    fs::remove_all(dir_);
  }

  // transport_test_peer in host i's namespace (`ip netns exec` execs it: the pid is the peer's).
  vt::ChildProcess* StartPeer(size_t host, const std::string& label,
                              std::vector<std::string> args) {
    vt::ChildSpec spec;
    spec.executable = IpTool();
    spec.args = {"netns",      "exec",
                 hosts_[host], VL_TEST_PEER,
                 "--domain",   std::to_string(domain_),
                 "--profile",  "udp_ns",
                 "--profiles", profiles_[host].string(),
                 "--run-id",   std::to_string(run_id_)};
    spec.args.insert(spec.args.end(), args.begin(), args.end());
    spec.stdout_file = dir_ / (label + ".out");
    spec.stderr_file = dir_ / (label + ".err");
    procs_.push_back(std::make_unique<vt::ChildProcess>(spec));
    return procs_.back().get();
  }

  // Waits until `label`.out contains `text`; false after `timeout`.
  bool WaitForOutput(const std::string& label, const std::string& text,
                     std::chrono::nanoseconds timeout) {
    const auto deadline = Clock::now() + timeout;
    while (ReadFile(dir_ / (label + ".out")).find(text) == std::string::npos) {
      if (Clock::now() >= deadline) return false;
      std::this_thread::sleep_for(20ms);
    }
    return true;
  }

  std::string Output(const std::string& label) { return ReadFile(dir_ / (label + ".out")); }

  fs::path dir_;
  std::string sw_;
  std::vector<std::string> hosts_, addrs_, created_;
  std::vector<fs::path> profiles_;
  std::vector<std::unique_ptr<vt::ChildProcess>> procs_;
  int domain_{0};
  uint64_t run_id_{0};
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
  ASSERT_EQ(Ip({"-n", hosts_[0], "link", "set", "e0", "down"}, dir_ / "ip.log"), "");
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
