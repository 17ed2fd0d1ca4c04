// End-to-end tests of the closed loop: the real orchestrator binary, the real brain and body
// server processes, real Fast DDS (shared memory, or UDP on 127.0.0.1 only), real plugins.
#include <gtest/gtest.h>

#include <signal.h>

#include <cerrno>

#include <thread>

#include "common/transport/cpu_placement.h"
#include "tests/e2e/e2e_util.h"

namespace vorloop::e2e {
namespace {

using namespace std::chrono_literals;

TEST(ClosedLoop, ShortRunOverDdsIsBitIdenticalToInProcessAndRepeatable) {
  const fs::path dir = FreshDir("short_run");
  const fs::path cfg = WriteExperimentConfig(dir, "rvor.yaml", {{"trials", "3"}});
  const OrchestratorRun dds1 = RunOrchestrator(cfg, dir / "dds1", {"--seed", "7"});
  ASSERT_TRUE(dds1.status.ok()) << dds1.status.Describe() << "\n" << dds1.log;
  const OrchestratorRun dds2 = RunOrchestrator(cfg, dir / "dds2", {"--seed", "7"});
  ASSERT_TRUE(dds2.status.ok()) << dds2.log;
  const OrchestratorRun local =
      RunOrchestrator(cfg, dir / "local", {"--seed", "7", "--in-process"});
  ASSERT_TRUE(local.status.ok()) << local.log;
  const OrchestratorRun other = RunOrchestrator(cfg, dir / "seed8", {"--seed", "8"});
  ASSERT_TRUE(other.status.ok()) << other.log;

  const auto s1 = ReadJson(dir / "dds1/summary.json");
  const auto s2 = ReadJson(dir / "dds2/summary.json");
  const auto s3 = ReadJson(dir / "local/summary.json");
  const auto s4 = ReadJson(dir / "seed8/summary.json");
  EXPECT_EQ(s1["status"], "completed");
  EXPECT_EQ(s1["trials"], 3);
  EXPECT_EQ(s1["windows"], 300);
  EXPECT_EQ(s1["spike_raster_sha256"].get<std::string>().size(), 64u);
  EXPECT_EQ(s1["spike_raster_sha256"], s2["spike_raster_sha256"]);
  EXPECT_EQ(s1["spike_raster_sha256"], s3["spike_raster_sha256"]);
  EXPECT_NE(s1["spike_raster_sha256"], s4["spike_raster_sha256"]);
  // The recorded loop signals are identical to the last bit, live over DDS or in one process.
  EXPECT_EQ(ReadFile(dir / "dds1/cycles.csv"), ReadFile(dir / "local/cycles.csv"));
  EXPECT_EQ(ReadFile(dir / "dds1/trials.csv"), ReadFile(dir / "dds2/trials.csv"));
  EXPECT_EQ(CsvRows(dir / "dds1/cycles.csv"), 300);
  EXPECT_EQ(CsvRows(dir / "dds1/trials.csv"), 3);
  // Weight statistics per trial (docs/model.md §8.2): PF-PC weights start at 0.005 nS and only fall
  // while the eye is still (LTD from the CF bursts dominates LTP).
  const auto w = s1["weights_nS_per_trial"]["w_pfpc_ag_mean"].get<std::vector<double>>();
  ASSERT_EQ(w.size(), 3u);
  EXPECT_LT(w[0], 0.005);
  EXPECT_LT(w[2], w[0]);
  EXPECT_NE(ReadFile(dir / "dds1/trials.csv").find(",w_mfvn_an_max"), std::string::npos);
  // Eye still at first: MAE of trial 1 is the mean |v_h| of the head twist (docs/model.md §8.3).
  const double mae1 = s1["mae_per_trial"][0];
  EXPECT_GT(mae1, 3.0);
  EXPECT_LT(mae1, 3.3);
  EXPECT_TRUE(fs::exists(dir / "dds1/spikes.bin"));
  EXPECT_TRUE(fs::exists(dir / "dds1/weights.json"));
  // CPU per process: the orchestrator's and each local server's (reaped with its rusage). The
  // brain simulates 3 s of a 2800-neuron network: it used CPU time, more than the body did.
  ASSERT_TRUE(s1.contains("cpu_s")) << s1.dump(2);
  for (const char* p : {"orchestrator", "brain", "body"}) {
    ASSERT_TRUE(s1["cpu_s"].contains(p)) << p << ": " << s1["cpu_s"].dump();
    EXPECT_GE(s1["cpu_s"][p]["sys"].get<double>(), 0.0) << p;
  }
  EXPECT_GT(s1["cpu_s"]["brain"]["user"].get<double>(), 0.02);
  EXPECT_GT(s1["cpu_s"]["brain"]["user"].get<double>(), s1["cpu_s"]["body"]["user"].get<double>());
  EXPECT_FALSE(s3.contains("cpu_s")) << "in-process participants have no process of their own";
}

// --cpus (the config's placement: section): the servers run on the CPUs given, the run is the same
// to the last bit, and summary.json and run.json record the placement. An unavailable CPU is
// refused before anything starts.
TEST(ClosedLoop, CpuPlacementPinsTheServersAndChangesNoResult) {
  const std::vector<int> allowed = transport::AllowedCpus();
  ASSERT_FALSE(allowed.empty());
  const std::string a = std::to_string(allowed.front()), b = std::to_string(allowed.back());
  const fs::path dir = FreshDir("cpu_placement");
  const fs::path cfg = WriteExperimentConfig(dir, "rvor.yaml", {{"trials", "20"}});
  auto pinned = StartOrchestrator(cfg, dir / "pinned",
                                  {"--seed", "5", "--quiet", "--cpus", "orchestrator=" + a,
                                   "--cpus", "brain=" + b, "--cpus", "body=" + a});
  std::string brain_cpus;
  for (int i = 0; i < 400 && brain_cpus.empty(); ++i) {
    for (pid_t pid : ChildrenNamed(pinned->pid(), "brain_server")) {
      const std::string status = ReadFile("/proc/" + std::to_string(pid) + "/status");
      const std::size_t at = status.find("Cpus_allowed_list:\t");
      if (at != std::string::npos)
        brain_cpus = status.substr(at + 19, status.find('\n', at) - at - 19);
    }
    if (brain_cpus.empty()) std::this_thread::sleep_for(5ms);
  }
  const auto st = pinned->WaitFor(120s);
  ASSERT_TRUE(st && st->ok()) << ReadFile(dir / "pinned.log");
  EXPECT_EQ(brain_cpus, b);
  const OrchestratorRun free = RunOrchestrator(cfg, dir / "free", {"--seed", "5", "--quiet"});
  ASSERT_TRUE(free.status.ok()) << free.log;
  EXPECT_EQ(ReadFile(dir / "pinned/trials.csv"), ReadFile(dir / "free/trials.csv"));
  EXPECT_EQ(ReadFile(dir / "pinned/cycles.csv"), ReadFile(dir / "free/cycles.csv"));
  const auto s = ReadJson(dir / "pinned/summary.json");
  EXPECT_EQ(s["orchestrator_cpus"], a);
  EXPECT_EQ(s["participants"][0]["name"], "brain");
  EXPECT_EQ(s["participants"][0]["cpus"], b);
  EXPECT_FALSE(ReadJson(dir / "free/summary.json").contains("orchestrator_cpus"));
  EXPECT_EQ(ReadJson(dir / "pinned/run.json")["cpus"]["brain"], b);
  EXPECT_NE(ReadFile(dir / "pinned.log").find("brain (local, cpus " + b + ")"), std::string::npos);

  const OrchestratorRun bad = RunOrchestrator(cfg, dir / "bad", {"--cpus", "brain=1023"}, 30s);
  EXPECT_EQ(bad.status.code, 2) << bad.log;
  EXPECT_NE(bad.log.find("CPU 1023 is not available"), std::string::npos) << bad.log;
  EXPECT_FALSE(fs::exists(dir / "bad/summary.json"));
}

TEST(ClosedLoop, UdpLoopbackProfileGivesTheSameRun) {
  const fs::path dir = FreshDir("udp_run");
  const fs::path shm = WriteExperimentConfig(dir, "shm.yaml", {{"trials", "1"}});
  const fs::path udp = WriteExperimentConfig(
      dir, "udp.yaml", {{"trials", "1"}, {"participant_profile", "udp_loopback"}});
  const OrchestratorRun a = RunOrchestrator(shm, dir / "shm", {"--seed", "3"});
  const OrchestratorRun b = RunOrchestrator(udp, dir / "udp", {"--seed", "3"});
  ASSERT_TRUE(a.status.ok()) << a.log;
  ASSERT_TRUE(b.status.ok()) << b.log;
  const auto sa = ReadJson(dir / "shm/summary.json");
  const auto sb = ReadJson(dir / "udp/summary.json");
  EXPECT_EQ(sa["participant_profile"], "shm");
  EXPECT_EQ(sb["participant_profile"], "udp_loopback");
  EXPECT_EQ(sa["spike_raster_sha256"], sb["spike_raster_sha256"]);
  EXPECT_EQ(ReadFile(dir / "shm/cycles.csv"), ReadFile(dir / "udp/cycles.csv"));
}

TEST(ClosedLoop, KilledServerIsReportedAndOutputsUpToThatWindowAreKept) {
  const fs::path dir = FreshDir("kill");
  const fs::path cfg =
      WriteExperimentConfig(dir, "rvor.yaml", {{"trials", "60"}, {"barrier_timeout_ms", "3000"}});
  const fs::path out = dir / "run";
  auto orch = StartOrchestrator(cfg, out, {"--seed", "1"});
  // Wait until the run is well under way (a few trials written), then kill the brain server.
  const auto deadline = std::chrono::steady_clock::now() + 120s;
  while (CsvRows(out / "trials.csv") < 2 && std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(20ms);
  ASSERT_GE(CsvRows(out / "trials.csv"), 2) << ReadFile(out.string() + ".log");
  const std::vector<pid_t> brains = ChildrenNamed(orch->pid(), "brain_server");
  const std::vector<pid_t> bodies = ChildrenNamed(orch->pid(), "body_server");
  ASSERT_EQ(brains.size(), 1u);
  ASSERT_EQ(bodies.size(), 1u);
  ASSERT_EQ(::kill(brains[0], SIGKILL), 0);
  const auto killed_at = std::chrono::steady_clock::now();

  const std::optional<transport::ExitStatus> st = orch->WaitFor(20s);
  ASSERT_TRUE(st.has_value()) << "the orchestrator hung after its brain server was killed";
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - killed_at).count();
  EXPECT_LT(seconds, 10.0) << "the death must be noticed at once, not after a timeout";
  EXPECT_FALSE(st->ok());
  EXPECT_EQ(st->code, 1);
  const std::string log = ReadFile(out.string() + ".log");
  EXPECT_NE(log.find("brain"), std::string::npos) << log;
  EXPECT_NE(log.find("aborted at window"), std::string::npos) << log;

  const auto summary = ReadJson(out / "summary.json");
  EXPECT_EQ(summary["status"], "aborted");
  const int64_t window = summary["aborted_window"];
  EXPECT_GE(window, 200);
  EXPECT_NE(summary["error"].get<std::string>().find("brain"), std::string::npos)
      << summary["error"];
  // Every window before the failure is on disk: one cycles.csv row each, trials up to then.
  EXPECT_EQ(CsvRows(out / "cycles.csv"), window);
  EXPECT_EQ(CsvRows(out / "trials.csv"), window / 100);
  EXPECT_EQ(summary["trials"], window / 100);
  // No server outlives the run: the body server was stopped too (and reaped, so it is gone).
  EXPECT_EQ(::kill(bodies[0], 0), -1);
  EXPECT_EQ(errno, ESRCH);
}

TEST(ClosedLoop, PluginWithAPortTypeNoParticipantHasIsRefusedNamingPluginPortAndTypes) {
  const fs::path dir = FreshDir("wrong_port");
  fs::path cfg = WriteExperimentConfig(dir, "rvor.yaml", {{"trials", "1"}});
  std::string text = ReadFile(cfg);
  text.replace(text.find("  - plugin: head_twist"), std::string("  - plugin: head_twist").size(),
               "  - plugin: bad_head\n    library: " VL_WRONG_PORT_PLUGIN);
  std::ofstream(cfg) << text;
  const OrchestratorRun r = RunOrchestrator(cfg, dir / "run", {}, 60s);
  EXPECT_FALSE(r.status.ok());
  EXPECT_NE(r.log.find("bad_head"), std::string::npos) << r.log;
  EXPECT_NE(r.log.find("joint_state"), std::string::npos) << r.log;
  EXPECT_NE(r.log.find("vorloop::msg::ImuState"), std::string::npos) << r.log;
  EXPECT_NE(r.log.find("body publishes vorloop::msg::JointState"), std::string::npos) << r.log;
  EXPECT_EQ(ReadJson(dir / "run/summary.json")["status"], "aborted");
}

TEST(ClosedLoop, PluginWithWrongAbiVersionIsRefused) {
  const fs::path dir = FreshDir("bad_abi");
  fs::path cfg = WriteExperimentConfig(dir, "rvor.yaml", {{"trials", "1"}});
  std::string text = ReadFile(cfg);
  text.replace(text.find("  - plugin: head_twist"), std::string("  - plugin: head_twist").size(),
               "  - plugin: old_head\n    library: " VL_BAD_ABI_PLUGIN);
  std::ofstream(cfg) << text;
  const OrchestratorRun r = RunOrchestrator(cfg, dir / "run", {}, 60s);
  EXPECT_FALSE(r.status.ok());
  EXPECT_NE(r.log.find("ABI"), std::string::npos) << r.log;
  EXPECT_NE(r.log.find("99"), std::string::npos) << r.log;
}

TEST(ClosedLoop, ConfigErrorsNameFileLineAndKey) {
  const fs::path dir = FreshDir("bad_config");
  const fs::path cfg = WriteExperimentConfig(dir, "rvor.yaml", {{"trials", "-4"}});
  const OrchestratorRun r = RunOrchestrator(cfg, dir / "run", {}, 30s);
  EXPECT_EQ(r.status.code, 2);
  EXPECT_NE(r.log.find(cfg.string() + ":"), std::string::npos) << r.log;
  EXPECT_NE(r.log.find("key 'experiment.trials': value -4 is out of range"), std::string::npos)
      << r.log;

  const fs::path typo =
      WriteExperimentConfig(dir, "typo.yaml", {{"stimulus_hz", "1.0\n  sede: 3"}});
  const OrchestratorRun t = RunOrchestrator(typo, dir / "run2", {}, 30s);
  EXPECT_EQ(t.status.code, 2);
  EXPECT_NE(t.log.find("unknown key 'experiment.sede'"), std::string::npos) << t.log;
}

}  // namespace
}  // namespace vorloop::e2e
