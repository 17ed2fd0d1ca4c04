// Issue 9, tests 2 and 3: the orchestrator in namespace h3 launches the brain on h1 and the body
// on h2 over OpenSSH (launcher: ssh; an sshd with keys made by the test in each server namespace),
// UDP only between the namespaces, no shared memory. The result (spike hash, cycles.csv) equals
// the local shared-memory run bit for bit, with initial peers (test 2) and with Fast DDS's
// Discovery Server in the orchestrator's namespace instead (test 3). Afterwards no server, ssh or
// wrapper process is left. Needs root, `ip netns`, openssh-server (and fastdds-tools for test 3);
// skips with a message otherwise.
#include <gtest/gtest.h>

#include <signal.h>

#include <string>
#include <thread>
#include <vector>

#include "tests/common/netns_hosts.h"
#include "tests/common/sshd_host.h"
#include "tests/e2e/e2e_util.h"

namespace vorloop::e2e {
namespace {

using namespace std::chrono_literals;
using vorloop::testing::NetnsHosts;
using vorloop::testing::ProcessesWith;
using vorloop::testing::SshdInHost;

// Trials per run: 3 in CI (each run is three processes on a 2-core machine); the 60 with
// VL_NETNS_TRIALS=60.
std::string Trials() {
  const char* t = std::getenv("VL_NETNS_TRIALS");
  return t != nullptr ? t : "3";
}

class NetnsSsh : public ::testing::Test {
 protected:
  void SetUp() override {
    const std::string missing = vorloop::testing::SshToolsMissing();
    if (!missing.empty()) GTEST_SKIP() << missing;
    dir_ = FreshDir("netns_ssh_" +
                    std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
    const std::string why = net_.Create(dir_, 3);
    if (!why.empty()) GTEST_SKIP() << why;
    ASSERT_EQ(sshd_[0].Start(net_, 0, dir_ / "sshd_h1"), "");
    ASSERT_EQ(sshd_[1].Start(net_, 1, dir_ / "sshd_h2"), "");
  }

  void TearDown() override {
    sshd_[0].Stop();
    sshd_[1].Stop();
    const std::string err = net_.Destroy();
    if (!err.empty()) ADD_FAILURE() << err;
  }

  // The r-VOR config with both servers launched over ssh (participant profile `profile` of
  // `profiles[i]` on host i) and the orchestrator on h3 with profiles[2].
  fs::path WriteSshConfig(const std::string& profile, const std::vector<fs::path>& profiles) {
    const fs::path cfg = WriteExperimentConfig(dir_, "rvor_ssh.yaml",
                                               {{"trials", Trials()},
                                                {"participant_profile", profile},
                                                {"profiles_xml", profiles[2].string()},
                                                {"domain_id", "7"}});
    std::string text = ReadFile(cfg);
    for (size_t i = 0; i < 2; ++i) {
      const std::string name = i == 0 ? "brain" : "body";
      const std::string entry = "- {name: " + name + ",";
      const auto at = text.find(entry);
      if (at == std::string::npos) throw std::runtime_error("no '" + entry + "' in rvor.yaml");
      const std::string from = "launcher: local}";
      const auto l = text.find(from, at);
      if (l == std::string::npos) throw std::runtime_error("no '" + from + "' for " + name);
      text.replace(l, from.size(),
                   "launcher: ssh, host: " + net_.addr(i) +
                       ", ssh: {user: root, port: " + std::to_string(sshd_[i].port()) +
                       ", identity_file: " + sshd_[i].identity_file().string() + ", known_hosts: " +
                       sshd_[i].known_hosts().string() + ", bin_dir: " + BinDir().string() +
                       ", profiles_xml: " + profiles[i].string() +
                       ", participant_profile: " + profile + "}}");
    }
    std::ofstream(cfg) << text;
    return cfg;
  }

  // Runs the orchestrator inside h3 to completion.
  OrchestratorRun RunInH3(const fs::path& cfg, const fs::path& out) {
    transport::ChildSpec spec = net_.InHost(2, BinDir() / "orchestrator",
                                            {"run", cfg.string(), "--out", out.string(),
                                             "--no-figures", "--no-control", "--seed", "5"});
    spec.stdout_file = out.string() + ".stdout.log";
    spec.stderr_file = out.string() + ".log";
    transport::ChildProcess p(spec);
    const auto st = p.WaitFor(600s);
    OrchestratorRun r;
    r.status = st ? *st : p.Stop(1s);
    r.log = ReadFile(out.string() + ".log");
    r.out = out;
    return r;
  }

  // The local shared-memory run of the same config and seed.
  void ExpectEqualsTheShmRun(const fs::path& out) {
    const fs::path cfg =
        WriteExperimentConfig(dir_, "rvor_shm.yaml", {{"trials", Trials()}, {"domain_id", "9"}});
    const OrchestratorRun shm = RunOrchestrator(cfg, dir_ / "shm", {"--seed", "5", "--no-control"});
    ASSERT_TRUE(shm.status.ok()) << shm.log;
    const auto a = ReadJson(out / "summary.json");
    const auto b = ReadJson(dir_ / "shm/summary.json");
    EXPECT_EQ(a["status"], "completed");
    EXPECT_EQ(a["spike_raster_sha256"], b["spike_raster_sha256"]);
    EXPECT_EQ(ReadFile(out / "cycles.csv"), ReadFile(dir_ / "shm/cycles.csv"));
    std::cout << out.filename().string() << ": wall " << a.value("wall_seconds", 0.0)
              << " s, barrier median " << a["barrier_us"].value("median", 0.0) << " us, p99 "
              << a["barrier_us"].value("p99", 0.0) << " us; shm: wall "
              << b.value("wall_seconds", 0.0) << " s, barrier "
              << b["barrier_us"].value("median", 0.0) << " / " << b["barrier_us"].value("p99", 0.0)
              << std::endl;
  }

  // The servers' output came back through ssh (<name>_ssh.log: the remote stdout and stderr),
  // and nothing of the run is left on any host.
  void ExpectCleanEnd(const fs::path& out, const std::vector<fs::path>& profiles) {
    for (const std::string name : {"brain", "body"}) {
      const std::string log = ReadFile(out / (name + "_ssh.log"));
      EXPECT_FALSE(log.empty()) << name << "'s ssh log is missing or empty";
    }
    const auto deadline = std::chrono::steady_clock::now() + 10s;
    while (!ProcessesWith(profiles[0].string()).empty() ||
           !ProcessesWith(profiles[1].string()).empty()) {
      ASSERT_LT(std::chrono::steady_clock::now(), deadline)
          << "a remote server, wrapper or ssh client outlived the run by 10 s";
      std::this_thread::sleep_for(100ms);
    }
  }

  fs::path dir_;
  NetnsHosts net_;
  SshdInHost sshd_[2];
};

TEST_F(NetnsSsh, ServersLaunchedOverSshGiveTheShmResult) {
  std::vector<fs::path> profiles;
  for (size_t i = 0; i < 3; ++i) {
    profiles.push_back(net_.WriteUdpProfiles(i, SourceDir() / "configs/dds/vorloop_profiles.xml"));
  }
  const fs::path cfg = WriteSshConfig("udp_ns", profiles);
  const OrchestratorRun r = RunInH3(cfg, dir_ / "ssh");
  ASSERT_TRUE(r.status.ok()) << r.log;
  ExpectEqualsTheShmRun(dir_ / "ssh");
  ExpectCleanEnd(dir_ / "ssh", profiles);
}

TEST_F(NetnsSsh, DiscoveryServerInsteadOfInitialPeersGivesTheShmResult) {
  const fs::path server_bin = "/usr/bin/fast-discovery-server";
  if (!fs::exists(server_bin)) GTEST_SKIP() << server_bin.string() << " is missing (fastdds-tools)";
  std::vector<fs::path> profiles;
  for (size_t i = 0; i < 3; ++i) {
    profiles.push_back(net_.WriteDiscoveryClientProfiles(
        i, SourceDir() / "configs/dds/vorloop_profiles.xml", net_.addr(2), 11811));
  }
  transport::ChildSpec spec =
      net_.InHost(2, server_bin, {"-i", "0", "-l", net_.addr(2), "-p", "11811"});
  spec.stdout_file = dir_ / "discovery_server.log";
  spec.stderr_file = dir_ / "discovery_server.log";
  spec.append_output = true;
  transport::ChildProcess server(spec);
  const fs::path cfg = WriteSshConfig("udp_ds", profiles);
  const OrchestratorRun r = RunInH3(cfg, dir_ / "ds");
  ASSERT_TRUE(r.status.ok()) << r.log;
  EXPECT_FALSE(server.Poll()) << "the discovery server ended during the run";
  server.Signal(SIGINT);  // the tool ends cleanly on SIGINT (its shared-memory files too)
  server.WaitFor(5s);
  ExpectEqualsTheShmRun(dir_ / "ds");
  ExpectCleanEnd(dir_ / "ds", profiles);
}

}  // namespace
}  // namespace vorloop::e2e
