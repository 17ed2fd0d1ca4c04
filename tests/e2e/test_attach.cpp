// End-to-end tests of launcher `attach` on one host: brain_server and body_server started by hand
// with --serve --attach (as a user would on other hosts), the real orchestrator binary joining
// them through the lobby (docs/transport.md, "Running across hosts"). Same bits as a local run,
// twice on the same servers; refusals name participant, host and mismatch.
#include <gtest/gtest.h>

#include <signal.h>

#include <thread>

#include "common/transport/lobby.h"
#include "common/transport/shm_cleanup.h"
#include "tests/e2e/e2e_util.h"

namespace vorloop::e2e {
namespace {

using namespace std::chrono_literals;

// A domain of this test process's own (the servers wait on it; tests of other processes use
// other domains).
int TestDomain() { return 120 + static_cast<int>(::getpid() % 60); }

// A server process has two participants (lobby and run). Their samples go through the SHM
// transport (intraprocess delivery is off, common/transport/dds.cpp), and a port of a deleted
// run participant can be re-created by the lobby's writers with no lock file, which nothing ties
// to a process once the server has ended. The domain is this test process's own, so its dead
// ports go after the test (shm_cleanup.h).
class RemoveDeadPortsOfTheTestDomain : public ::testing::Environment {
 public:
  void TearDown() override { transport::RemoveDeadDomainPorts(TestDomain()); }
};
[[maybe_unused]] ::testing::Environment* const kRemoveDeadPorts =
    ::testing::AddGlobalTestEnvironment(new RemoveDeadPortsOfTheTestDomain);

// rvor.yaml with `trials`, the participants attached (optionally with a `host:`), the domain and
// the start-up timeout set.
fs::path AttachConfig(const fs::path& dir, const std::string& name, int trials, int domain,
                      const std::string& brain_host = {}, int startup_timeout_ms = 8000) {
  const fs::path p =
      WriteExperimentConfig(dir, name,
                            {{"trials", std::to_string(trials)},
                             {"domain_id", std::to_string(domain)},
                             {"startup_timeout_ms", std::to_string(startup_timeout_ms)}});
  std::string text = ReadFile(p);
  const std::string from = "launcher: local}";
  for (std::size_t pos = 0; (pos = text.find(from, pos)) != std::string::npos;)
    text.replace(pos, from.size(), "launcher: attach}");
  if (!brain_host.empty()) {
    const std::string b = "{name: brain,";
    text.replace(text.find(b), b.size(), "{name: brain, host: " + brain_host + ",");
  }
  std::ofstream(p) << text;
  return p;
}

// A server in attach mode, started by hand; stderr into `log`.
std::unique_ptr<transport::ChildProcess> StartAttached(
    const std::string& role, const std::string& name, int domain, const fs::path& log,
    std::vector<std::pair<std::string, std::string>> env = {}) {
  transport::ChildSpec spec;
  spec.executable = BinDir() / (role + "_server");
  spec.args = {"--serve",
               "--attach",
               "--name",
               name,
               "--domain",
               std::to_string(domain),
               "--profiles",
               (SourceDir() / "configs/dds/vorloop_profiles.xml").string(),
               "--participant-profile",
               "shm"};
  spec.stdout_file = log.string() + ".stdout";
  spec.stderr_file = log;
  spec.env = std::move(env);
  return std::make_unique<transport::ChildProcess>(spec);
}

// The text of `log` once it contains `text`, or after 10 s whatever it holds then.
std::string WaitForLog(const fs::path& log, const std::string& text) {
  const auto deadline = std::chrono::steady_clock::now() + 10s;
  std::string now;
  while ((now = ReadFile(log)).find(text) == std::string::npos &&
         std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(50ms);
  return now;
}

// SIGTERM, then the exit status within 10 s.
transport::ExitStatus Terminate(transport::ChildProcess& p) {
  ::kill(p.pid(), SIGTERM);
  if (auto st = p.WaitFor(10s)) return *st;
  return p.Stop(1s);
}

void ExpectSameRun(const fs::path& a, const fs::path& b) {
  const auto sa = ReadJson(a / "summary.json");
  const auto sb = ReadJson(b / "summary.json");
  EXPECT_EQ(sa["status"], "completed");
  EXPECT_EQ(sb["status"], "completed");
  EXPECT_EQ(sa["spike_raster_sha256"].get<std::string>().size(), 64u);
  EXPECT_EQ(sa["spike_raster_sha256"], sb["spike_raster_sha256"]) << a << " vs " << b;
  EXPECT_EQ(sa["windows"], sb["windows"]);
  for (std::size_t i = 0; i < sa["participants"].size(); ++i)
    EXPECT_EQ(sa["participants"][i]["config_sha256"], sb["participants"][i]["config_sha256"]);
  EXPECT_EQ(ReadFile(a / "cycles.csv"), ReadFile(b / "cycles.csv"));
  EXPECT_EQ(ReadFile(a / "trials.csv"), ReadFile(b / "trials.csv"));
  // The brain's final weights: written by the local server into the run directory, sent back
  // by the attached one.
  ASSERT_TRUE(fs::exists(a / "weights.json"));
  EXPECT_EQ(ReadFile(a / "weights.json"), ReadFile(b / "weights.json"));
  for (const auto& e : fs::directory_iterator(a)) {
    const std::string n = e.path().filename().string();
    if (n.rfind("weights_", 0) == 0) {
      EXPECT_EQ(ReadFile(e.path()), ReadFile(b / n)) << n;
    }
  }
}

TEST(Attach, HandStartedServersGiveTheLocalRunBitForBitTwiceInARow) {
  const fs::path dir = FreshDir("attach_loopback");
  const int domain = TestDomain();
  const fs::path local = WriteExperimentConfig(dir, "local.yaml", {{"trials", "5"}});
  const fs::path attach = AttachConfig(dir, "attach.yaml", 5, domain);
  auto brain = StartAttached("brain", "brain", domain, dir / "brain_attached.log");
  auto body = StartAttached("body", "body", domain, dir / "body_attached.log");

  const OrchestratorRun ref = RunOrchestrator(local, dir / "local", {"--seed", "4"});
  ASSERT_TRUE(ref.status.ok()) << ref.log;
  const OrchestratorRun a1 = RunOrchestrator(attach, dir / "attach1", {"--seed", "4"}, 120s);
  ASSERT_TRUE(a1.status.ok()) << a1.log << "\nbrain:\n"
                              << ReadFile(dir / "brain_attached.log") << "\nbody:\n"
                              << ReadFile(dir / "body_attached.log");
  ExpectSameRun(dir / "local", dir / "attach1");
  // The same servers serve the next run, from a fresh state.
  const OrchestratorRun a2 = RunOrchestrator(attach, dir / "attach2", {"--seed", "4"}, 120s);
  ASSERT_TRUE(a2.status.ok()) << a2.log << "\nbrain:\n" << ReadFile(dir / "brain_attached.log");
  ExpectSameRun(dir / "local", dir / "attach2");

  // Their logs of each run came back under the local file names.
  const std::string log1 = ReadFile(dir / "attach1/brain_server.log");
  EXPECT_NE(log1.find("joined run"), std::string::npos) << log1;
  EXPECT_NE(log1.find("shutdown after 500 windows"), std::string::npos) << log1;
  EXPECT_NE(ReadFile(dir / "attach2/body_server.log").find("shutdown after 500 windows"),
            std::string::npos);
  EXPECT_TRUE(fs::exists(dir / "attach1/body_server.stdout.log"));
  // The summary says where the servers ran.
  const auto s1 = ReadJson(dir / "attach1/summary.json");
  for (const auto& p : s1["participants"])
    EXPECT_NE(p["where"].get<std::string>().find("(attached)"), std::string::npos) << p.dump();

  // Still serving after two runs; SIGTERM ends them cleanly.
  EXPECT_FALSE(brain->WaitFor(0ms).has_value());
  const transport::ExitStatus sb = Terminate(*brain);
  const transport::ExitStatus sy = Terminate(*body);
  EXPECT_TRUE(sb.ok()) << sb.Describe() << "\n" << ReadFile(dir / "brain_attached.log");
  EXPECT_TRUE(sy.ok()) << sy.Describe() << "\n" << ReadFile(dir / "body_attached.log");
  EXPECT_NE(ReadFile(dir / "brain_attached.log").find("back in the lobby after run"),
            std::string::npos);
}

// Two orchestrators on one domain: the second finds the servers busy with the first's run and
// gives up naming them and that run; the first run is not disturbed (same bits as a local run).
TEST(Attach, ASecondOrchestratorFindsTheServersBusyAndTheFirstRunIsUnchanged) {
  const fs::path dir = FreshDir("attach_busy");
  const int domain = TestDomain();
  const fs::path local = WriteExperimentConfig(dir, "local.yaml", {{"trials", "30"}});
  const fs::path attach = AttachConfig(dir, "attach.yaml", 30, domain);
  const fs::path second = AttachConfig(dir, "second.yaml", 1, domain, {}, 1500);
  auto brain = StartAttached("brain", "brain", domain, dir / "brain_attached.log");
  auto body = StartAttached("body", "body", domain, dir / "body_attached.log");
  const OrchestratorRun ref = RunOrchestrator(local, dir / "local", {"--seed", "4"});
  ASSERT_TRUE(ref.status.ok()) << ref.log;

  // The first run starts paused and steps one window: its servers are then provably busy with
  // it, and it holds until resumed, however fast it would run (30 trials take about 1.5 s, less
  // than the second orchestrator needs to give up).
  ::setenv("VORLOOP_CONTROL_DOMAIN", std::to_string(200 + ::getpid() % 30).c_str(), 1);
  auto first = StartOrchestrator(attach, dir / "first", {"--seed", "4", "--paused"});
  const std::string first_dir = (dir / "first").string();
  const Cli step = RunCli("control " + first_dir + " step 1 --timeout 20000");
  ASSERT_EQ(step.code, 0) << step.out << ReadFile(dir / "first.log");
  const OrchestratorRun r = RunOrchestrator(second, dir / "second", {}, 60s);
  const bool first_still_running = !first->WaitFor(0ms).has_value();
  const Cli resume = RunCli("control " + first_dir + " resume --timeout 20000");
  EXPECT_EQ(resume.code, 0) << resume.out;
  EXPECT_FALSE(r.status.ok()) << r.log;
  EXPECT_NE(r.log.find("no attached server"), std::string::npos) << r.log;
  EXPECT_NE(r.log.find("busy with run"), std::string::npos) << r.log;
  EXPECT_TRUE(first_still_running) << "the first run ended before the second gave up: the test "
                                      "did not see two orchestrators at once";

  const auto st = first->WaitFor(120s);
  ASSERT_TRUE(st.has_value()) << "the first run did not end";
  EXPECT_TRUE(st->ok()) << st->Describe() << "\n" << ReadFile(dir / "first.log");
  ExpectSameRun(dir / "local", dir / "first");
  EXPECT_TRUE(Terminate(*brain).ok());
  EXPECT_TRUE(Terminate(*body).ok());
}

// Ctrl-C of the orchestrator during an attached run (the servers on other hosts get no signal):
// the run ends "interrupted" with exit code 130, the servers go back to their lobby, and the
// next run on them completes as a local run does.
TEST(Attach, CtrlCOfTheOrchestratorEndsTheRunAndTheServersServeTheNextOne) {
  const fs::path dir = FreshDir("attach_sigint");
  const int domain = TestDomain();
  const fs::path local = WriteExperimentConfig(dir, "local.yaml", {{"trials", "3"}});
  const fs::path attach_long = AttachConfig(dir, "long.yaml", 30, domain);
  const fs::path attach = AttachConfig(dir, "attach.yaml", 3, domain);
  auto brain = StartAttached("brain", "brain", domain, dir / "brain_attached.log");
  auto body = StartAttached("body", "body", domain, dir / "body_attached.log");

  auto run = StartOrchestrator(attach_long, dir / "interrupted", {"--seed", "4"});
  ASSERT_TRUE(WaitForRows(dir / "interrupted/cycles.csv", 100))
      << ReadFile(dir / "interrupted.log");
  ASSERT_EQ(::kill(run->pid(), SIGINT), 0);
  const auto st = run->WaitFor(30s);
  ASSERT_TRUE(st.has_value()) << "the orchestrator did not end after SIGINT";
  EXPECT_EQ(st->code, 130) << st->Describe() << "\n" << ReadFile(dir / "interrupted.log");
  const auto s = ReadJson(dir / "interrupted/summary.json");
  EXPECT_EQ(s["status"], "interrupted") << s.dump(1);
  const int64_t k = s["interrupted_window"].get<int64_t>();
  EXPECT_GT(k, 0);
  EXPECT_LT(k, 3000);
  EXPECT_EQ(CsvRows(dir / "interrupted/cycles.csv"), k) << "a row per window run, none cut";
  // Both servers are back in their lobby, still running.
  for (const char* who : {"brain", "body"}) {
    const std::string log =
        WaitForLog(dir / (std::string(who) + "_attached.log"), "back in the lobby");
    EXPECT_NE(log.find("back in the lobby"), std::string::npos) << who << ":\n" << log;
  }
  EXPECT_FALSE(brain->WaitFor(0ms).has_value()) << "the brain server exited";
  EXPECT_FALSE(body->WaitFor(0ms).has_value()) << "the body server exited";

  const OrchestratorRun ref = RunOrchestrator(local, dir / "local", {"--seed", "4"});
  ASSERT_TRUE(ref.status.ok()) << ref.log;
  const OrchestratorRun next = RunOrchestrator(attach, dir / "next", {"--seed", "4"}, 120s);
  ASSERT_TRUE(next.status.ok()) << next.log << "\nbrain:\n" << ReadFile(dir / "brain_attached.log");
  ExpectSameRun(dir / "local", dir / "next");
  EXPECT_TRUE(Terminate(*brain).ok());
  EXPECT_TRUE(Terminate(*body).ok());
}

TEST(Attach, RefusalsNameParticipantHostAndMismatch) {
  const fs::path dir = FreshDir("attach_refusals");
  const int domain = TestDomain();
  const std::string host = transport::HostName();

  {  // nobody there: the message lists who was seen (only the body)
    auto body = StartAttached("body", "body", domain, dir / "body0.log");
    const fs::path cfg = AttachConfig(dir, "nobrain.yaml", 1, domain, {}, 3000);
    const auto t0 = std::chrono::steady_clock::now();
    const OrchestratorRun r = RunOrchestrator(cfg, dir / "nobrain", {}, 60s);
    const auto took = std::chrono::steady_clock::now() - t0;
    EXPECT_FALSE(r.status.ok());
    EXPECT_NE(r.log.find("no attached server 'brain'"), std::string::npos) << r.log;
    EXPECT_NE(r.log.find("'body' (body) on host " + host), std::string::npos) << r.log;
    EXPECT_LT(took, 20s);
    EXPECT_TRUE(Terminate(*body).ok());
  }

  auto body = StartAttached("body", "body", domain, dir / "body.log");
  {  // wrong expected host: the brain on this host is not the one the config asks for
    auto brain = StartAttached("brain", "brain", domain, dir / "brain_host.log");
    const fs::path cfg = AttachConfig(dir, "host.yaml", 1, domain, "no-such-host", 3000);
    const OrchestratorRun r = RunOrchestrator(cfg, dir / "host", {}, 60s);
    EXPECT_FALSE(r.status.ok());
    EXPECT_NE(r.log.find("no attached server 'brain' on host no-such-host"), std::string::npos)
        << r.log;
    EXPECT_NE(r.log.find("'brain' (brain) on host " + host), std::string::npos) << r.log;
    EXPECT_TRUE(Terminate(*brain).ok());
  }
  const fs::path cfg = AttachConfig(dir, "attach.yaml", 1, domain);
  struct Hook {
    std::string var, value, expected;
  };
  const std::vector<Hook> hooks = {
      {"VL_TEST_FAKE_SOFTWARE_VERSION", "vorloop 0.0.1",
       "software version vorloop 0.0.1 != orchestrator"},
      {"VL_TEST_FAKE_IDL_SHA256", "00ff", "IDL SHA-256 00ff != orchestrator"},
      {"VL_TEST_FAKE_CONFIG_SHA256", "abcd", "loaded config SHA-256 abcd != expected"}};
  int i = 0;
  for (const auto& [var, value, expected] : hooks) {
    const std::string env = var + "=" + value;
    auto brain = StartAttached("brain", "brain", domain,
                               dir / ("brain" + std::to_string(i) + ".log"), {{var, value}});
    const fs::path out = dir / ("mismatch" + std::to_string(i++));
    const OrchestratorRun r = RunOrchestrator(cfg, out, {}, 60s);
    EXPECT_FALSE(r.status.ok()) << env;
    EXPECT_NE(r.log.find("server 'brain' on host " + host + ": " + expected), std::string::npos)
        << env << "\n"
        << r.log;
    // The refused server went back to its lobby (the orchestrator sent it a Shutdown).
    const std::string log =
        WaitForLog(dir / ("brain" + std::to_string(i - 1) + ".log"), "back in the lobby");
    EXPECT_NE(log.find("back in the lobby"), std::string::npos) << log;
    EXPECT_TRUE(Terminate(*brain).ok());
  }
  // The body served none of these runs to the end, and still serves: a good run works.
  auto brain = StartAttached("brain", "brain", domain, dir / "brain_ok.log");
  const OrchestratorRun ok = RunOrchestrator(cfg, dir / "ok", {}, 120s);
  EXPECT_TRUE(ok.status.ok()) << ok.log << "\n" << ReadFile(dir / "body.log");
  EXPECT_TRUE(Terminate(*brain).ok());
  EXPECT_TRUE(Terminate(*body).ok());
}

}  // namespace
}  // namespace vorloop::e2e
