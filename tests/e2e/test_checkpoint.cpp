// Checkpoint and resume, end to end: a 60-trial run with checkpoints every 10 trials is killed
// (-9) after trial 30, resumed from its newest checkpoint, and must end byte-identical to an
// uninterrupted run of the same seed (summary's raster hash, cycles.csv, trials.csv). Also: the
// in-process launcher, a killed brain server, and the refusals of unusable checkpoints. And a
// second experiment (kind: tracking, body only) that runs on the same loop.
#include <gtest/gtest.h>

#include <algorithm>

#include <signal.h>

#include <thread>

#include "common/transport/shm_cleanup.h"
#include "tests/e2e/e2e_util.h"

namespace vorloop::e2e {
namespace {

using namespace std::chrono_literals;

void ExpectSameResults(const fs::path& a, const fs::path& b) {
  const auto sa = ReadJson(a / "summary.json");
  const auto sb = ReadJson(b / "summary.json");
  EXPECT_EQ(sa["status"], "completed");
  EXPECT_EQ(sb["status"], "completed") << sb.dump(2);
  EXPECT_EQ(sa["windows"], sb["windows"]);
  EXPECT_EQ(sa["spike_raster_sha256"], sb["spike_raster_sha256"]);
  EXPECT_EQ(sa["mae_per_trial"], sb["mae_per_trial"]);
  EXPECT_TRUE(ReadFile(a / "cycles.csv") == ReadFile(b / "cycles.csv")) << "cycles.csv differs";
  EXPECT_TRUE(ReadFile(a / "trials.csv") == ReadFile(b / "trials.csv")) << "trials.csv differs";
  EXPECT_TRUE(ReadFile(a / "spikes.bin") == ReadFile(b / "spikes.bin")) << "spikes.bin differs";
}

/// Whether `pid` is a live (non-zombie) process.
bool Alive(pid_t pid) {
  const std::string stat = ReadFile(fs::path("/proc") / std::to_string(pid) / "stat");
  const std::size_t close = stat.rfind(')');
  return close != std::string::npos && close + 2 < stat.size() && stat[close + 2] != 'Z';
}

/// Starts a checkpointed run, waits for checkpoints/trial-30, kills the process `victim`
/// ("orchestrator" itself, or one of its servers) with SIGKILL and waits for the orchestrator.
void RunAndKillAfterTrial30(const fs::path& cfg, const fs::path& out,
                            const std::vector<std::string>& extra, const std::string& victim) {
  std::vector<std::string> args{"--seed", "1", "--checkpoint-every", "10"};
  args.insert(args.end(), extra.begin(), extra.end());
  auto orch = StartOrchestrator(cfg, out, args);
  const auto deadline = std::chrono::steady_clock::now() + 120s;
  while (!fs::exists(out / "checkpoints/trial-30/manifest.json") &&
         std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(5ms);
  ASSERT_TRUE(fs::exists(out / "checkpoints/trial-30/manifest.json"))
      << ReadFile(out.string() + ".log");
  // A killed orchestrator cannot clean up its shared memory (it does so for a killed server): what
  // it and its servers own now goes once they are all gone (shm_cleanup.h).
  std::vector<pid_t> procs = ChildrenNamed(orch->pid(), "brain_server");
  for (pid_t p : ChildrenNamed(orch->pid(), "body_server")) procs.push_back(p);
  procs.push_back(orch->pid());
  transport::ShmOwnerWatch shm;
  for (pid_t p : procs) shm.Add(p);
  if (victim == "orchestrator") {
    ASSERT_EQ(::kill(orch->pid(), SIGKILL), 0);
  } else {
    const std::vector<pid_t> v = ChildrenNamed(orch->pid(), victim);
    ASSERT_EQ(v.size(), 1u);
    ASSERT_EQ(::kill(v[0], SIGKILL), 0);
  }
  const auto st = orch->WaitFor(30s);
  ASSERT_TRUE(st.has_value()) << "the orchestrator hung";
  EXPECT_FALSE(st->ok()) << "the run must not complete after the kill";
  EXPECT_LT(CsvRows(out / "trials.csv"), 60) << "killed too late to test anything";
  // The servers of a killed orchestrator are killed with it (PR_SET_PDEATHSIG).
  for (pid_t p : procs) {
    for (int i = 0; i < 2000 && Alive(p); ++i) std::this_thread::sleep_for(5ms);
  }
  shm.RemoveDead();
  // The killed orchestrator's ports that the servers' writers re-created before they ended (a
  // port without a lock file, which nothing ties to a process): the run's domain says they are
  // this test's (shm_cleanup.h).
  const bool in_process = std::find(extra.begin(), extra.end(), "--in-process") != extra.end();
  const int domain = LoggedDomain(ReadFile(out.string() + ".log"));
  if (!in_process) {
    ASSERT_GE(domain, 0) << "no 'DDS domain N' in " << out.string() << ".log";
    transport::RemoveDeadDomainPorts(domain);
  }
}

TEST(Checkpoint, KilledOrchestratorResumesBitIdenticalOverDds) {
  const fs::path dir = FreshDir("ckpt_dds");
  const fs::path cfg = WriteExperimentConfig(dir, "rvor.yaml", {});
  const OrchestratorRun ref = RunOrchestrator(cfg, dir / "ref", {"--seed", "1"});
  ASSERT_TRUE(ref.status.ok()) << ref.log;
  RunAndKillAfterTrial30(cfg, dir / "run", {}, "orchestrator");
  // The servers of the killed orchestrator exit by themselves (it is gone from the DDS domain).
  const OrchestratorRun r = ResumeOrchestrator(dir / "run", {});
  ASSERT_TRUE(r.status.ok()) << r.status.Describe() << "\n" << r.log;
  EXPECT_NE(r.log.find("resumed from"), std::string::npos) << r.log;
  ExpectSameResults(dir / "ref", dir / "run");
  const auto s = ReadJson(dir / "run/summary.json");
  EXPECT_EQ(s["resumed_from"].get<std::string>().rfind("trial-", 0), 0u);
  EXPECT_TRUE(fs::exists(dir / "run/checkpoints/trial-60/manifest.json"));
  // The cost of a checkpoint is reported (its target, <= 50 ms, is measured in docs/checkpoints.md,
  // not asserted here: a loaded CI machine would make it flaky).
  EXPECT_GT(s["stage_us"]["checkpoint"]["median_us"].get<double>(), 0.0) << s["stage_us"];
  EXPECT_EQ(s["stage_us"]["checkpoint"]["count"].get<int>(), 3) << "trials 40, 50, 60 after resume";
}

TEST(Checkpoint, KilledInProcessRunResumesBitIdentical) {
  const fs::path dir = FreshDir("ckpt_inproc");
  const fs::path cfg = WriteExperimentConfig(dir, "rvor.yaml", {});
  const OrchestratorRun ref = RunOrchestrator(cfg, dir / "ref", {"--seed", "1"});
  ASSERT_TRUE(ref.status.ok()) << ref.log;
  RunAndKillAfterTrial30(cfg, dir / "run", {"--in-process"}, "orchestrator");
  const OrchestratorRun r = ResumeOrchestrator(dir / "run", {});
  ASSERT_TRUE(r.status.ok()) << r.log;
  ExpectSameResults(dir / "ref", dir / "run");
  EXPECT_EQ(ReadJson(dir / "run/summary.json")["participants"][0]["launcher"], "in-process");
}

TEST(Checkpoint, KilledBrainServerRunResumesBitIdentical) {
  const fs::path dir = FreshDir("ckpt_brain");
  const fs::path cfg = WriteExperimentConfig(dir, "rvor.yaml", {});
  const OrchestratorRun ref = RunOrchestrator(cfg, dir / "ref", {"--seed", "1", "--in-process"});
  ASSERT_TRUE(ref.status.ok()) << ref.log;
  RunAndKillAfterTrial30(cfg, dir / "run", {}, "brain_server");
  EXPECT_EQ(ReadJson(dir / "run/summary.json")["status"], "aborted");
  const OrchestratorRun r = ResumeOrchestrator(dir / "run", {"--checkpoint", "trial-30"});
  ASSERT_TRUE(r.status.ok()) << r.log;
  ExpectSameResults(dir / "ref", dir / "run");
}

TEST(Checkpoint, UnusableCheckpointsAreRefusedNamingFileAndMismatch) {
  const fs::path dir = FreshDir("ckpt_refuse");
  const fs::path cfg = WriteExperimentConfig(dir, "rvor.yaml", {{"trials", "2"}});
  const fs::path out = dir / "run";
  const OrchestratorRun run =
      RunOrchestrator(cfg, out, {"--in-process", "--checkpoint-every", "1"});
  ASSERT_TRUE(run.status.ok()) << run.log;
  const fs::path ck = out / "checkpoints/trial-1";
  ASSERT_TRUE(fs::exists(ck / "brain.state"));
  const auto expect_refused = [&](const std::string& what, const std::string& needle) {
    const OrchestratorRun r = ResumeOrchestrator(out, {"--checkpoint", "trial-1"}, 120s);
    EXPECT_FALSE(r.status.ok()) << what;
    EXPECT_FALSE(r.status.signaled) << what << ": crashed\n" << r.log;
    EXPECT_NE(r.log.find(needle), std::string::npos) << what << ":\n" << r.log;
  };
  const std::string brain = ReadFile(ck / "brain.state");
  const auto write = [](const fs::path& p, const std::string& bytes) {
    std::ofstream(p, std::ios::binary) << bytes;
  };
  // A flipped payload byte: the CRC names the file.
  std::string flipped = brain;
  flipped[flipped.size() / 2] = static_cast<char>(flipped[flipped.size() / 2] ^ 0x40);
  write(ck / "brain.state", flipped);
  expect_refused("corrupted", (ck / "brain.state").string() + ": CRC mismatch");
  // Cut off.
  write(ck / "brain.state", brain.substr(0, brain.size() - 1000));
  expect_refused("truncated", (ck / "brain.state").string() + ": truncated");
  // A missing state file, and a manifest without the participant.
  fs::remove(ck / "brain.state");
  expect_refused("missing file", (ck / "brain.state").string() + ": cannot open the state file");
  write(ck / "brain.state", brain);
  const std::string manifest_text = ReadFile(ck / "manifest.json");
  auto m = nlohmann::json::parse(manifest_text);
  auto& parts = m["parts"];
  for (auto it = parts.begin(); it != parts.end(); ++it)
    if ((*it)["name"] == "brain") {
      parts.erase(it);
      break;
    }
  write(ck / "manifest.json", m.dump(2));
  expect_refused("missing participant", "no state for participant 'brain'");
  write(ck / "manifest.json", manifest_text);
  // Another software version.
  std::string manifest = ReadFile(ck / "manifest.json");
  const std::string good_manifest = manifest;
  manifest.replace(manifest.find("\"software_version\": \"vorloop "),
                   std::string("\"software_version\": \"vorloop ").size(),
                   "\"software_version\": \"vorloop 9.");
  write(ck / "manifest.json", manifest);
  expect_refused("version", "written by vorloop 9.");
  write(ck / "manifest.json", good_manifest);
  // The experiment config changed since the checkpoint.
  std::ofstream(cfg, std::ios::app) << "# edited\n";
  expect_refused("config", "the experiment config, seed or trial count changed");
}

TEST(Experiments, SineTrackingRunsOnTheSameLoopWithoutABrain) {
  const fs::path dir = FreshDir("tracking");
  const fs::path cfg =
      WriteExperimentConfig(dir, "tracking.yaml", {{"trials", "3"}}, "sine_tracking.yaml");
  const OrchestratorRun dds = RunOrchestrator(cfg, dir / "dds", {});
  ASSERT_TRUE(dds.status.ok()) << dds.log;
  const OrchestratorRun local = RunOrchestrator(cfg, dir / "local", {"--in-process"});
  ASSERT_TRUE(local.status.ok()) << local.log;
  const auto s = ReadJson(dir / "dds/summary.json");
  EXPECT_EQ(s["status"], "completed");
  EXPECT_EQ(s["kind"], "tracking");
  EXPECT_EQ(s["trials"], 3);
  EXPECT_EQ(s["participants"].size(), 1u);
  EXPECT_FALSE(s.contains("spike_raster_sha256"));
  EXPECT_EQ(CsvRows(dir / "dds/tracking.csv"), 3);
  EXPECT_EQ(ReadFile(dir / "dds/tracking.csv"), ReadFile(dir / "local/tracking.csv"));
  // The servo follows the head's sine: the error is a small part of the velocity swing.
  for (int t = 1; t < 3; ++t) {
    const double rms = s["tracking_rms_error_rad_s_per_trial"][t];
    const double vmax = s["tracking_max_abs_velocity_rad_s_per_trial"][t];
    EXPECT_GT(vmax, 1.0);
    EXPECT_LT(rms, 0.25 * vmax) << "trial " << t + 1;
  }
}

TEST(Experiments, OneVersionStringEverywhere) {
  const fs::path dir = FreshDir("version");
  std::string first;
  for (const char* exe : {"orchestrator", "brain_server", "body_server"}) {
    transport::ChildSpec spec;
    spec.executable = BinDir() / exe;
    spec.args = {"--version"};
    spec.stdout_file = dir / (std::string(exe) + ".out");
    transport::ChildProcess p(spec);
    const auto st = p.WaitFor(30s);
    ASSERT_TRUE(st && st->ok()) << exe;
    const std::string v = ReadFile(dir / (std::string(exe) + ".out"));
    EXPECT_EQ(v.rfind("vorloop ", 0), 0u) << exe << ": " << v;
    if (first.empty()) first = v;
    EXPECT_EQ(v, first) << exe;
  }
  // summary.json carries the same version (checked on a one-trial tracking run).
  const fs::path cfg =
      WriteExperimentConfig(dir, "t.yaml", {{"trials", "1"}}, "sine_tracking.yaml");
  const OrchestratorRun r = RunOrchestrator(cfg, dir / "run", {"--in-process"});
  ASSERT_TRUE(r.status.ok()) << r.log;
  EXPECT_EQ("vorloop " +
                ReadJson(dir / "run/summary.json")["versions"]["vorloop"].get<std::string>() + "\n",
            first);
}

}  // namespace
}  // namespace vorloop::e2e
