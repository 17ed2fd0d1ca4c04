// Issue 9, tests 1 and 4 on real separate network stacks: three Linux network namespaces on a
// bridge (tests/common/netns_hosts.h), brain_server attached in h1, body_server in h2, the
// orchestrator in h3, UDP only (no shared memory between them). Each server namespace also gets a
// host name of its own (unshare --uts), which the config requires (`host:`).
//   1. the result equals the local shared-memory run bit for bit (VL_NETNS_TRIALS trials,
//      default 10; ctest runs 60 under label slow);
//   4. h1's link cut mid-run: the report names the participant and its host within the barrier
//      timeout, the orchestrator exits, the recording is readable; the servers survive, and after
//      the link is back `orchestrator resume` completes the run with the uninterrupted bits.
// Needs root and `ip netns`; skips with the reason otherwise.
#include <gtest/gtest.h>

#include <signal.h>

#include <thread>

#include "tests/common/netns_hosts.h"
#include "tests/e2e/e2e_util.h"

namespace vorloop::e2e {
namespace {

using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;
using vorloop::testing::NetnsHosts;

int Trials() {
  const char* v = std::getenv("VL_NETNS_TRIALS");
  return v != nullptr ? std::max(1, std::atoi(v)) : 10;
}

fs::path UnshareTool() {
  for (const char* p : {"/usr/bin/unshare", "/bin/unshare"})
    if (fs::exists(p)) return p;
  return {};
}

class NetnsAttach : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = FreshDir("netns_attach_" +
                    std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
    if (UnshareTool().empty()) GTEST_SKIP() << "needs unshare (util-linux) for the host names";
    const std::string why = net_.Create(dir_, 3);
    if (!why.empty()) GTEST_SKIP() << why;
    for (size_t i = 0; i < net_.size(); ++i)
      profiles_.push_back(
          net_.WriteUdpProfiles(i, SourceDir() / "configs/dds/vorloop_profiles.xml"));
    domain_ = 30 + static_cast<int>(::getpid() % 60);
  }

  void TearDown() override {
    procs_.clear();  // SIGTERM, then SIGKILL; reaps
    const std::string err = net_.Destroy();
    if (!err.empty()) ADD_FAILURE() << err;
  }

  // A server with `--attach` in host i's namespace, with host name vl-h<i+1>.
  transport::ChildProcess* StartServer(size_t i, const std::string& role) {
    std::string cmd = "hostname vl-h" + std::to_string(i + 1) + " && exec " +
                      (BinDir() / (role + "_server")).string() + " --serve --attach --name " +
                      role + " --domain " + std::to_string(domain_) + " --profiles " +
                      profiles_[i].string() + " --participant-profile udp_ns";
    transport::ChildSpec spec = net_.InHost(i, UnshareTool(), {"--uts", "/bin/sh", "-c", cmd});
    spec.stdout_file = dir_ / (role + "_attached.stdout.log");
    spec.stderr_file = dir_ / (role + "_attached.log");
    procs_.push_back(std::make_unique<transport::ChildProcess>(spec));
    return procs_.back().get();
  }

  // The attach config for the orchestrator in h3: UDP profile of h3, hosts named.
  fs::path AttachConfig(const std::string& name, int trials,
                        std::vector<std::pair<std::string, std::string>> more = {}) {
    more.insert(more.end(), {{"trials", std::to_string(trials)},
                             {"domain_id", std::to_string(domain_)},
                             {"participant_profile", "udp_ns"},
                             {"profiles_xml", profiles_[2].string()},
                             {"startup_timeout_ms", "15000"}});
    const fs::path p = WriteExperimentConfig(dir_, name, more);
    std::string text = ReadFile(p);
    const auto set = [&](const std::string& from, const std::string& to) {
      const std::size_t at = text.find(from);
      ASSERT_NE(at, std::string::npos) << from;
      text.replace(at, from.size(), to);
    };
    set("config: " + (SourceDir() / "configs/brain/cerebellum.yaml").string() +
            ", launcher: local}",
        "config: " + (SourceDir() / "configs/brain/cerebellum.yaml").string() +
            ", launcher: attach, host: vl-h1}");
    set("config: " + (SourceDir() / "configs/body/icub_vor_head.yaml").string() +
            ", launcher: local}",
        "config: " + (SourceDir() / "configs/body/icub_vor_head.yaml").string() +
            ", launcher: attach, host: vl-h2}");
    std::ofstream(p) << text;
    return p;
  }

  // `orchestrator args...` in h3 (stderr into log), bounded by `timeout`.
  OrchestratorRun RunInH3(const std::vector<std::string>& args, const fs::path& log,
                          std::chrono::seconds timeout) {
    transport::ChildSpec spec = net_.InHost(2, BinDir() / "orchestrator", args);
    spec.stdout_file = log.string() + ".stdout";
    spec.stderr_file = log;
    transport::ChildProcess p(spec);
    OrchestratorRun r;
    const auto st = p.WaitFor(timeout);
    r.status = st ? *st : p.Stop(1s);
    r.log = ReadFile(log);
    return r;
  }

  std::string ServerLogs() {
    return "\nbrain:\n" + ReadFile(dir_ / "brain_attached.log") + "\nbody:\n" +
           ReadFile(dir_ / "body_attached.log");
  }

  fs::path dir_;
  NetnsHosts net_;
  std::vector<fs::path> profiles_;
  std::vector<std::unique_ptr<transport::ChildProcess>> procs_;
  int domain_{0};
};

TEST_F(NetnsAttach, UdpAcrossThreeHostsEqualsTheLocalShmRun) {
  const int trials = Trials();
  const fs::path local =
      WriteExperimentConfig(dir_, "local.yaml", {{"trials", std::to_string(trials)}});
  const OrchestratorRun ref = RunOrchestrator(local, dir_ / "local", {"--seed", "2"});
  ASSERT_TRUE(ref.status.ok()) << ref.log;
  StartServer(0, "brain");
  StartServer(1, "body");
  const fs::path cfg = AttachConfig("attach.yaml", trials);
  const auto t0 = Clock::now();
  const OrchestratorRun r = RunInH3(
      {"run", cfg.string(), "--out", (dir_ / "attach").string(), "--no-figures", "--seed", "2"},
      dir_ / "attach.log", std::chrono::seconds(60 + 10 * trials));
  const double wall = std::chrono::duration<double>(Clock::now() - t0).count();
  ASSERT_TRUE(r.status.ok()) << r.status.Describe() << "\n" << r.log << ServerLogs();
  const auto sa = ReadJson(dir_ / "local/summary.json");
  const auto sb = ReadJson(dir_ / "attach/summary.json");
  EXPECT_EQ(sb["status"], "completed");
  EXPECT_EQ(sb["participant_profile"], "udp_ns");
  EXPECT_EQ(sa["spike_raster_sha256"], sb["spike_raster_sha256"]);
  EXPECT_EQ(ReadFile(dir_ / "local/cycles.csv"), ReadFile(dir_ / "attach/cycles.csv"));
  EXPECT_EQ(ReadFile(dir_ / "local/trials.csv"), ReadFile(dir_ / "attach/trials.csv"));
  EXPECT_EQ(ReadFile(dir_ / "local/weights.json"), ReadFile(dir_ / "attach/weights.json"));
  EXPECT_NE(sb["participants"][0]["where"].get<std::string>().find("host vl-h1"), std::string::npos)
      << sb["participants"].dump();
  EXPECT_NE(sb["participants"][1]["where"].get<std::string>().find("host vl-h2"), std::string::npos)
      << sb["participants"].dump();
  std::cout << "[netns attach] " << trials << " trials over UDP across 3 namespaces: " << wall
            << " s wall (orchestrator start to exit); barrier: " << sb["barrier"].dump() << "\n";
}

TEST_F(NetnsAttach, LinkCutMidRunIsReportedWithHostAndResumeCompletesTheRun) {
  // Long enough that the cut, 300 ms after the first checkpoint (end of trial 1), falls inside
  // the run: 4 trials at 9-13x real time ended before it once (25 Dec).
  const int trials = 20;
  const fs::path local =
      WriteExperimentConfig(dir_, "local.yaml", {{"trials", std::to_string(trials)}});
  const OrchestratorRun ref = RunOrchestrator(local, dir_ / "local", {"--seed", "5"});
  ASSERT_TRUE(ref.status.ok()) << ref.log;
  StartServer(0, "brain");
  StartServer(1, "body");
  const fs::path cfg = AttachConfig("cut.yaml", trials, {{"barrier_timeout_ms", "2000"}});
  const fs::path out = dir_ / "cut";
  transport::ChildSpec spec =
      net_.InHost(2, BinDir() / "orchestrator",
                  {"run", cfg.string(), "--out", out.string(), "--no-figures", "--seed", "5",
                   "--checkpoint-every", "1"});
  spec.stderr_file = dir_ / "cut.log";
  spec.stdout_file = dir_ / "cut.stdout.log";
  auto orch = std::make_unique<transport::ChildProcess>(spec);
  // Cut h1 (the brain) once the first checkpoint exists.
  const auto deadline = Clock::now() + 60s;
  while (!fs::exists(out / "checkpoints") || fs::is_empty(out / "checkpoints")) {
    ASSERT_LT(Clock::now(), deadline) << ReadFile(dir_ / "cut.log") << ServerLogs();
    ASSERT_FALSE(orch->WaitFor(0ms).has_value()) << ReadFile(dir_ / "cut.log") << ServerLogs();
    std::this_thread::sleep_for(20ms);
  }
  std::this_thread::sleep_for(300ms);
  ASSERT_EQ(net_.SetLink(0, false), "");
  const auto cut_at = Clock::now();
  // The failure is reported (a line naming the participant's host) and the orchestrator ends.
  double reported_s = -1;
  std::optional<transport::ExitStatus> st;
  while (!(st = orch->WaitFor(20ms)) && Clock::now() - cut_at < 30s) {
    if (reported_s < 0 && ReadFile(dir_ / "cut.log").find("host vl-h1") != std::string::npos)
      reported_s = std::chrono::duration<double>(Clock::now() - cut_at).count();
  }
  const double ended_s = std::chrono::duration<double>(Clock::now() - cut_at).count();
  ASSERT_TRUE(st.has_value()) << "the orchestrator did not end within 30 s of the cut\n"
                              << ReadFile(dir_ / "cut.log");
  EXPECT_EQ(st->code, 1) << st->Describe();
  const std::string log = ReadFile(dir_ / "cut.log");
  EXPECT_NE(log.find("participant 'brain' on host vl-h1"), std::string::npos) << log;
  if (reported_s < 0) reported_s = ended_s;
  // Barrier timeout 2 s; the line appears when the loop stops, before the shutdown of the rest.
  EXPECT_LT(reported_s, 2.0 + 2.5) << log;
  EXPECT_LT(ended_s, 20.0) << log;
  std::cout << "[netns attach] link cut: reported after " << reported_s
            << " s, orchestrator ended after " << ended_s << " s\n";
  // Nothing is left running in the orchestrator's namespace.
  const fs::path pids = dir_ / "h3_pids.txt";
  ASSERT_EQ(
      vorloop::testing::RunTool(vorloop::testing::IpTool(), {"netns", "pids", net_.ns(2)}, pids),
      "");
  EXPECT_EQ(ReadFile(pids), "") << "processes left in h3";
  const auto s = ReadJson(out / "summary.json");
  EXPECT_EQ(s["status"], "aborted");
  // The recording is readable.
  transport::ChildSpec inspect;
  inspect.executable = BinDir() / "orchestrator";
  inspect.args = {"inspect", (out / "recording.mcap").string(), "--json"};
  inspect.stdout_file = dir_ / "inspect.json";
  inspect.stderr_file = dir_ / "inspect.err";
  transport::ChildProcess ip(inspect);
  const auto ist = ip.WaitFor(30s);
  ASSERT_TRUE(ist && ist->ok()) << ReadFile(dir_ / "inspect.err");
  EXPECT_GT(ReadJson(dir_ / "inspect.json")["message_count"].get<uint64_t>(), 100u);

  // The link is back; the servers are still serving (back in their lobbies): resume completes.
  ASSERT_EQ(net_.SetLink(0, true), "");
  for (const auto& p : procs_) ASSERT_FALSE(p->WaitFor(0ms).has_value()) << ServerLogs();
  const OrchestratorRun resumed = RunInH3({"resume", out.string()}, dir_ / "resume.log", 120s);
  ASSERT_TRUE(resumed.status.ok()) << resumed.log << ServerLogs();
  EXPECT_EQ(ReadJson(out / "summary.json")["status"], "completed");
  EXPECT_EQ(ReadFile(dir_ / "local/cycles.csv"), ReadFile(out / "cycles.csv"));
  EXPECT_EQ(ReadJson(dir_ / "local/summary.json")["spike_raster_sha256"],
            ReadJson(out / "summary.json")["spike_raster_sha256"]);
}

}  // namespace
}  // namespace vorloop::e2e
