// Fast DDS's Discovery Server instead of initial peers, end to end: the orchestrator and its two
// servers use participant profile udp_discovery_client (configs/dds/vorloop_profiles.xml, UDP on
// 127.0.0.1, no initial peers, no multicast), the server is Debian's fast-discovery-server (what
// `fastdds discovery -i 0 -l 127.0.0.1 -p PORT` runs). Same result as the shared-memory run, bit
// for bit; without the server the run cannot start.
#include <gtest/gtest.h>

#include <signal.h>

#include <string>
#include <thread>

#include "tests/e2e/e2e_util.h"

namespace vorloop::e2e {
namespace {

using namespace std::chrono_literals;

constexpr const char* kDiscoveryServer = "/usr/bin/fast-discovery-server";

// The repo's profiles with the discovery server's port 11811 replaced by `port` (the server
// ignores DDS domains, so concurrent test processes need servers of their own).
fs::path ProfilesWithServerPort(const fs::path& dir, int port) {
  std::string xml = ReadFile(SourceDir() / "configs/dds/vorloop_profiles.xml");
  const std::string from = "<port>11811</port>";
  const auto at = xml.find(from);
  if (at == std::string::npos) throw std::runtime_error("no " + from + " in the profiles");
  xml.replace(at, from.size(), "<port>" + std::to_string(port) + "</port>");
  // The experiment config accepts only the profile names shm and udp_loopback so far
  // (orchestrator/experiment_config.cpp): the Discovery Server client goes by the second name
  // here. Remove this once the config takes any profile of the XML.
  for (const auto& [a, b] :
       {std::pair<std::string, std::string>{"\"udp_loopback\"", "\"udp_initial_peers\""},
        {"\"udp_discovery_client\"", "\"udp_loopback\""}}) {
    const auto n = xml.find("profile_name=" + a);
    if (n == std::string::npos) throw std::runtime_error("no profile " + a + " in the profiles");
    xml.replace(n + 13, a.size(), b);
  }
  const fs::path p = dir / "profiles_ds.xml";
  std::ofstream(p) << xml;
  return p;
}

TEST(DiscoveryServer, RunThroughTheDiscoveryServerEqualsTheShmRun) {
  if (!fs::exists(kDiscoveryServer)) {
    GTEST_SKIP() << kDiscoveryServer << " is missing (Debian package fastdds-tools)";
  }
  const fs::path dir = FreshDir("discovery_server");
  // Below Fast DDS's RTPS port range (7400 + 250 * domain + ...), unique per test process.
  const int port = 6000 + static_cast<int>(::getpid() % 1000);
  const fs::path profiles = ProfilesWithServerPort(dir, port);
  const int domain = 150 + static_cast<int>(::getpid() % 60);
  const fs::path ds_cfg =
      WriteExperimentConfig(dir, "rvor_ds.yaml",
                            {{"trials", "3"},
                             {"participant_profile", "udp_loopback"},  // = udp_discovery_client
                             {"profiles_xml", profiles.string()},
                             {"domain_id", std::to_string(domain)},
                             {"startup_timeout_ms", "4000"}});

  // No server yet: no initial peers, no multicast, so nobody is found and the start-up times out.
  const OrchestratorRun alone = RunOrchestrator(ds_cfg, dir / "no_server", {"--seed", "5"}, 60s);
  EXPECT_FALSE(alone.status.ok()) << "the run started without its discovery server: " << alone.log;

  transport::ChildSpec spec;
  spec.executable = kDiscoveryServer;
  spec.args = {"-i", "0", "-l", "127.0.0.1", "-p", std::to_string(port)};
  spec.stdout_file = dir / "discovery_server.log";
  spec.stderr_file = dir / "discovery_server.err";
  transport::ChildProcess server(spec);
  const auto t0 = std::chrono::steady_clock::now();
  const OrchestratorRun ds = RunOrchestrator(ds_cfg, dir / "ds", {"--seed", "5"});
  const auto ds_ms =
      std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::steady_clock::now() - t0);
  ASSERT_TRUE(ds.status.ok()) << ds.log << ReadFile(dir / "discovery_server.log");
  EXPECT_FALSE(server.Poll()) << "the discovery server ended during the run";
  server.Signal(SIGINT);  // the tool ends cleanly on SIGINT (its shared-memory files too)
  server.WaitFor(5s);

  const fs::path shm_cfg = WriteExperimentConfig(
      dir, "rvor_shm.yaml", {{"trials", "3"}, {"domain_id", std::to_string(domain)}});
  const OrchestratorRun shm = RunOrchestrator(shm_cfg, dir / "shm", {"--seed", "5"});
  ASSERT_TRUE(shm.status.ok()) << shm.log;

  const auto s_ds = ReadJson(dir / "ds/summary.json");
  const auto s_shm = ReadJson(dir / "shm/summary.json");
  EXPECT_EQ(s_ds["status"], "completed");
  EXPECT_EQ(s_ds["spike_raster_sha256"], s_shm["spike_raster_sha256"]);
  EXPECT_EQ(ReadFile(dir / "ds/cycles.csv"), ReadFile(dir / "shm/cycles.csv"));
  std::cout << "discovery server run: " << ds_ms.count() << " ms in all, barrier median "
            << s_ds["barrier_us"].value("median", 0.0) << " us, p99 "
            << s_ds["barrier_us"].value("p99", 0.0)
            << " us (shm: " << s_shm["barrier_us"].value("median", 0.0) << " / "
            << s_shm["barrier_us"].value("p99", 0.0) << ")" << std::endl;
}

}  // namespace
}  // namespace vorloop::e2e
