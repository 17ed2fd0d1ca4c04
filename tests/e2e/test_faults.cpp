// Faults of a running closed loop (issue 11, defects 3, 5, 6, and the fault matrix): the real
// orchestrator with its real servers over Fast DDS shared memory, disturbed from outside as a
// user or the system would: SIGSTOP (a frozen peer), kill -9 (a dead server), SIGINT (Ctrl-C, to
// the whole foreground process group) and SIGTERM (to the orchestrator only).
//
// Every run here has its own /dev/shm: the orchestrator is started through `unshare --mount` with
// a directory of the test bind-mounted on /dev/shm, so "no shared memory left behind" is checked
// exactly (other processes of the machine cannot add or remove files there).
#include <gtest/gtest.h>

#include <signal.h>

#include <cerrno>
#include <cstdlib>
#include <random>
#include <thread>

#include "tests/e2e/e2e_util.h"

namespace vorloop::e2e {
namespace {

using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

double Since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

/// An orchestrator run in a private mount namespace whose /dev/shm is `shm`, as the leader of
/// its own process group (so that kill(-pid) reaches it like a terminal's Ctrl-C would).
struct IsolatedRun {
  std::unique_ptr<transport::ChildProcess> orch;
  fs::path out, shm;
  std::string Log() const { return ReadFile(out.string() + ".log"); }
};

IsolatedRun StartIsolated(const fs::path& config, const fs::path& out,
                          const std::vector<std::string>& extra) {
  IsolatedRun r;
  r.out = out;
  r.shm = out.string() + ".shm";
  fs::remove_all(r.shm);
  fs::create_directories(r.shm);
  transport::ChildSpec spec;
  spec.executable = "/usr/bin/unshare";
  // unshare and sh exec (same pid); setsid does not fork either (the child is no group leader).
  spec.args = {"--mount",      "--propagation",
               "private",      "/bin/sh",
               "-c",           "mount --bind \"$0\" /dev/shm && exec /usr/bin/setsid \"$@\"",
               r.shm.string(), (BinDir() / "orchestrator").string(),
               "run",          config.string(),
               "--out",        out.string(),
               "--no-figures"};
  spec.args.insert(spec.args.end(), extra.begin(), extra.end());
  spec.stdout_file = out.string() + ".stdout.log";
  spec.stderr_file = out.string() + ".log";
  r.orch = std::make_unique<transport::ChildProcess>(spec);
  return r;
}

/// Files left in a run's /dev/shm.
std::vector<std::string> ShmFiles(const fs::path& shm) {
  std::vector<std::string> names;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(shm, ec)) names.push_back(e.path().filename());
  return names;
}

std::string Join(const std::vector<std::string>& v) {
  std::string s;
  for (const auto& x : v) s += (s.empty() ? "" : " ") + x;
  return s;
}

/// Whether `pid` is a live (non-zombie) process.
bool Alive(pid_t pid) {
  const std::string stat = ReadFile(fs::path("/proc") / std::to_string(pid) / "stat");
  if (stat.empty()) return false;
  const std::size_t close = stat.rfind(')');
  return close != std::string::npos && close + 2 < stat.size() && stat[close + 2] != 'Z';
}

/// Waits until the run's cycles.csv has at least `rows` rows (false on timeout or exit).
bool WaitRows(IsolatedRun& r, int rows, std::chrono::seconds timeout = 90s) {
  const auto deadline = Clock::now() + timeout;
  while (Clock::now() < deadline) {
    if (CsvRows(r.out / "cycles.csv") >= rows) return true;
    if (r.orch->Poll()) return false;
    std::this_thread::sleep_for(5ms);
  }
  return false;
}

pid_t ServerPid(const IsolatedRun& r, const std::string& role) {
  const std::vector<pid_t> p = ChildrenNamed(r.orch->pid(), role + "_server");
  return p.size() == 1 ? p[0] : -1;
}

/// Waits (up to `timeout`) until the orchestrator's log contains `text`; the seconds it took,
/// or -1.
double WaitLog(const IsolatedRun& r, const std::string& text, std::chrono::seconds timeout) {
  const auto t0 = Clock::now();
  while (Clock::now() < t0 + timeout) {
    if (r.Log().find(text) != std::string::npos) return Since(t0);
    std::this_thread::sleep_for(2ms);
  }
  return -1;
}

std::string LastLine(const fs::path& p) {
  std::string text = ReadFile(p);
  while (!text.empty() && text.back() == '\n') text.pop_back();
  const std::size_t nl = text.rfind('\n');
  return nl == std::string::npos ? text : text.substr(nl + 1);
}

/// The files of a run directory that say they are complete are complete: summary.json parses,
/// cycles.csv has exactly summary.windows whole rows (each ends in a newline and has the header's
/// number of fields), trials.csv one row per finished trial.
void ExpectCompleteFiles(const fs::path& out, const nlohmann::json& summary) {
  const int64_t windows = summary.at("windows");
  const std::string cycles = ReadFile(out / "cycles.csv");
  ASSERT_FALSE(cycles.empty());
  EXPECT_EQ(cycles.back(), '\n') << "cycles.csv ends mid-row";
  EXPECT_EQ(CsvRows(out / "cycles.csv"), windows);
  std::istringstream lines(cycles);
  std::string line;
  std::getline(lines, line);
  const auto fields = std::count(line.begin(), line.end(), ',');
  int bad = 0;
  while (std::getline(lines, line)) bad += std::count(line.begin(), line.end(), ',') != fields;
  EXPECT_EQ(bad, 0) << "rows of cycles.csv with a wrong number of fields";
  EXPECT_EQ(CsvRows(out / "trials.csv"), windows / 100);
  EXPECT_EQ(summary.at("trials"), windows / 100);
}

// ---------------------------------------------------------------------------------------------
// Defect 3: a peer frozen for less than barrier_timeout_ms is waited for, and the run is the
// undisturbed run to the last bit; the orchestrator frozen for longer than the timeout is its own
// stall (servers wait for it, and nobody is blamed).

TEST(Faults, FrozenPeersShorterThanTheBarrierTimeoutAreWaitedForBitIdentically) {
  const fs::path dir = FreshDir("faults_frozen");
  const fs::path cfg =
      WriteExperimentConfig(dir, "rvor.yaml", {{"trials", "5"}, {"barrier_timeout_ms", "2500"}});
  const OrchestratorRun ref = RunOrchestrator(cfg, dir / "ref", {"--seed", "5"}, 120s);
  ASSERT_TRUE(ref.status.ok()) << ref.log;

  IsolatedRun r = StartIsolated(cfg, dir / "run", {"--seed", "5"});
  // 1.8 s of the brain and of the body (liveliness lease was 1 s); 3.5 s of the orchestrator.
  const std::vector<std::pair<std::string, std::chrono::milliseconds>> freezes = {
      {"brain", 1800ms}, {"body", 1800ms}, {"orchestrator", 3500ms}};
  int rows = 100;
  for (const auto& [who, how_long] : freezes) {
    ASSERT_TRUE(WaitRows(r, rows)) << r.Log();
    const pid_t pid = who == "orchestrator" ? r.orch->pid() : ServerPid(r, who);
    ASSERT_GT(pid, 0) << who;
    ASSERT_EQ(::kill(pid, SIGSTOP), 0);
    std::this_thread::sleep_for(how_long);
    ASSERT_EQ(::kill(pid, SIGCONT), 0);
    rows += 100;
  }
  const auto st = r.orch->WaitFor(120s);
  ASSERT_TRUE(st.has_value());
  EXPECT_TRUE(st->ok()) << st->Describe() << "\n" << r.Log();
  const auto summary = ReadJson(r.out / "summary.json");
  EXPECT_EQ(summary["status"], "completed") << summary.dump(2);
  EXPECT_TRUE(ReadFile(r.out / "cycles.csv") == ReadFile(ref.out / "cycles.csv"))
      << "cycles.csv differs from the undisturbed run";
  EXPECT_EQ(summary["spike_raster_sha256"],
            ReadJson(ref.out / "summary.json")["spike_raster_sha256"]);
  EXPECT_TRUE(ShmFiles(r.shm).empty()) << Join(ShmFiles(r.shm));
}

// ---------------------------------------------------------------------------------------------
// Defect 5: a second Ctrl-C does not wait for the clean stop.

TEST(Faults, SecondCtrlCForcesTheOrchestratorOutAndLeavesNoServer) {
  const fs::path dir = FreshDir("faults_force");
  const fs::path cfg = WriteExperimentConfig(dir, "rvor.yaml", {{"trials", "20"}});
  IsolatedRun r = StartIsolated(cfg, dir / "run", {"--seed", "2"});
  ASSERT_TRUE(WaitRows(r, 150)) << r.Log();
  const pid_t brain = ServerPid(r, "brain"), body = ServerPid(r, "body");
  // The brain frozen: the clean stop cannot finish, only the forced one can.
  ASSERT_EQ(::kill(brain, SIGSTOP), 0);
  ASSERT_EQ(::kill(-r.orch->pid(), SIGINT), 0);
  std::this_thread::sleep_for(300ms);
  const auto t0 = Clock::now();
  ASSERT_EQ(::kill(-r.orch->pid(), SIGINT), 0);
  const auto st = r.orch->WaitFor(10s);
  ASSERT_TRUE(st.has_value()) << r.Log();
  EXPECT_LT(Since(t0), 1.0);
  EXPECT_EQ(st->code, 130) << st->Describe() << "\n" << r.Log();
  EXPECT_NE(r.Log().find("forced"), std::string::npos) << r.Log();
  std::this_thread::sleep_for(200ms);  // PR_SET_PDEATHSIG: the kernel kills the servers
  EXPECT_FALSE(Alive(brain));
  EXPECT_FALSE(Alive(body));
  ::kill(brain, SIGCONT);
}

// ---------------------------------------------------------------------------------------------
// The fault matrix ("Keep it true"): each fault at a random window (seeded: VL_FAULT_SEED, else a
// fixed seed; the window is printed), then the same checks: exit code, summary status, the named
// cause, no orphan process, nothing left in /dev/shm, complete files.

enum class Fault { kKill9, kStopLongerThanTimeout, kSigint, kSigterm, kFullDisk, kConcurrentRuns };

struct Case {
  const char* name;
  Fault fault;
  const char* target;  // "brain", "body" or "" (the orchestrator)
  const char* skip;    // non-null: covered elsewhere (see the text)
};

// gtest prints the case by its name (instead of its bytes).
void PrintTo(const Case& c, std::ostream* os) { *os << c.name; }

uint64_t MatrixSeed() {
  const char* s = std::getenv("VL_FAULT_SEED");
  return s != nullptr ? std::strtoull(s, nullptr, 10) : 20261217;
}

class FaultMatrix : public ::testing::TestWithParam<Case> {};

TEST_P(FaultMatrix, EndsWithTheRightStatusCauseAndNothingLeftBehind) {
  const Case& c = GetParam();
  if (c.skip != nullptr) GTEST_SKIP() << c.skip;
  std::mt19937_64 rng(MatrixSeed() ^ std::hash<std::string>{}(c.name));
  const int at_window = 30 + static_cast<int>(rng() % 300);  // within the first 4 trials
  std::cout << "fault " << c.name << " at window " << at_window << " (VL_FAULT_SEED "
            << MatrixSeed() << ")\n";

  const fs::path dir = FreshDir(std::string("faults_") + c.name);
  const fs::path cfg =
      WriteExperimentConfig(dir, "rvor.yaml", {{"trials", "12"}, {"barrier_timeout_ms", "2000"}});
  IsolatedRun r = StartIsolated(cfg, dir / "run", {"--seed", "3"});
  ASSERT_TRUE(WaitRows(r, at_window)) << r.Log();
  const pid_t brain = ServerPid(r, "brain"), body = ServerPid(r, "body");
  ASSERT_GT(brain, 0);
  ASSERT_GT(body, 0);
  const pid_t target = std::string(c.target) == "brain" ? brain : body;
  const auto t0 = Clock::now();
  int expected_code = 1;
  std::string status = "aborted", cause;
  switch (c.fault) {
    case Fault::kKill9:
      ASSERT_EQ(::kill(target, SIGKILL), 0);
      cause = std::string("server '") + c.target + "' (pid " + std::to_string(target) +
              ") died during window";
      break;
    case Fault::kStopLongerThanTimeout:
      ASSERT_EQ(::kill(target, SIGSTOP), 0);
      cause = std::string("server '") + c.target + "' (pid " + std::to_string(target) +
              ") did not complete window";
      break;
    case Fault::kSigint:  // Ctrl-C: the terminal signals the whole foreground process group
      ASSERT_EQ(::kill(-r.orch->pid(), SIGINT), 0);
      expected_code = 130;
      status = "interrupted";
      cause = "interrupted by SIGINT";
      break;
    case Fault::kSigterm:
      ASSERT_EQ(::kill(r.orch->pid(), SIGTERM), 0);
      expected_code = 143;
      status = "interrupted";
      cause = "interrupted by SIGTERM";
      break;
    case Fault::kFullDisk:
    case Fault::kConcurrentRuns:
      FAIL() << "not run here";
  }
  // The cause is reported within 1 s of a death (the pidfd), after the barrier timeout (2 s) for
  // a stall, at the next barrier for a signal.
  const double reported = WaitLog(r, status == "aborted" ? "run aborted at window" : cause, 20s);
  const auto st = r.orch->WaitFor(30s);
  if (c.fault == Fault::kStopLongerThanTimeout) ::kill(target, SIGCONT);
  ASSERT_TRUE(st.has_value()) << "the orchestrator hung\n" << r.Log();
  const double exited = Since(t0);
  const std::string log = r.Log();
  EXPECT_GE(reported, 0) << log;
  if (c.fault == Fault::kKill9) {
    EXPECT_LT(reported, 1.0) << log;
  }
  if (c.fault == Fault::kStopLongerThanTimeout) {
    EXPECT_LT(reported, 4.5) << log;  // the timeout (2 s) plus a loaded machine's scheduling
  }
  EXPECT_LT(exited, 15.0) << log;
  EXPECT_EQ(st->code, expected_code) << st->Describe() << "\n" << log;
  EXPECT_NE(log.find(cause), std::string::npos) << log;

  const auto summary = ReadJson(r.out / "summary.json");
  EXPECT_EQ(summary["status"], status) << summary.dump(2);
  const std::string error = summary.value("error", "");
  EXPECT_NE(error.find(cause), std::string::npos) << error;
  if (status == "aborted") {
    // Only the faulty server is named as the cause; the other one was stopped cleanly.
    const std::string other = std::string(c.target) == "brain" ? "body" : "brain";
    EXPECT_EQ(error.find("'" + other + "'"), std::string::npos) << error;
    EXPECT_NE(LastLine(r.out / (other + "_server.log")).find("shutdown after"), std::string::npos)
        << LastLine(r.out / (other + "_server.log"));
  } else {
    // Both servers were shut down cleanly: final log line and the brain's final weights.
    for (const char* s : {"brain", "body"})
      EXPECT_NE(LastLine(r.out / (std::string(s) + "_server.log")).find("shutdown after"),
                std::string::npos)
          << s << ": " << LastLine(r.out / (std::string(s) + "_server.log"));
    EXPECT_TRUE(fs::exists(r.out / "weights.json"));
  }
  ExpectCompleteFiles(r.out, summary);
  EXPECT_FALSE(Alive(brain)) << "orphan brain_server";
  EXPECT_FALSE(Alive(body)) << "orphan body_server";
  EXPECT_TRUE(ShmFiles(r.shm).empty()) << "left in /dev/shm: " << Join(ShmFiles(r.shm));
}

INSTANTIATE_TEST_SUITE_P(
    Faults, FaultMatrix,
    ::testing::Values(
        Case{"kill9_brain", Fault::kKill9, "brain", nullptr},
        Case{"kill9_body", Fault::kKill9, "body", nullptr},
        Case{"sigstop_brain", Fault::kStopLongerThanTimeout, "brain", nullptr},
        Case{"sigstop_body", Fault::kStopLongerThanTimeout, "body", nullptr},
        Case{"sigint", Fault::kSigint, "", nullptr}, Case{"sigterm", Fault::kSigterm, "", nullptr},
        // Place kept for the faults whose fixes other changes own (issue 11 defects 1 and 4):
        Case{"full_disk", Fault::kFullDisk, "",
             "full disk (defect 1): not in this matrix yet; add it with the write-error fix"},
        Case{"concurrent_runs", Fault::kConcurrentRuns, "",
             "concurrent runs on one domain (defect 4): not in this matrix yet; add it with the "
             "per-run partition fix"}),
    [](const ::testing::TestParamInfo<Case>& i) { return std::string(i.param.name); });

}  // namespace
}  // namespace vorloop::e2e
