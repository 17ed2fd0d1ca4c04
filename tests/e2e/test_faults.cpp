// Faults of a running closed loop (issue 11, defects 3, 5, 6, and the fault matrix): the real
// orchestrator with its real servers over Fast DDS shared memory, disturbed from outside as a
// user or the system would: SIGSTOP (a frozen peer), kill -9 (a dead server), SIGINT (Ctrl-C, to
// the whole foreground process group), SIGTERM (to the orchestrator only), a full file system (a
// small tmpfs the test mounts) and other runs on the same DDS domain.
//
// Every run here has its own /dev/shm (the runs of one concurrent case share theirs): the
// orchestrator is started through `unshare --mount` with a directory of the test bind-mounted on
// /dev/shm, so "no shared memory left behind" is checked exactly (other processes of the machine
// cannot add or remove files there).
#include <gtest/gtest.h>

#include <signal.h>
#include <sys/mount.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <map>
#include <random>
#include <thread>

#include "common/transport/shm_cleanup.h"
#include "tests/e2e/e2e_util.h"

namespace vorloop::e2e {
namespace {

using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

double Since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

/// An orchestrator run in a private mount namespace whose /dev/shm is `shm`, as the leader of
/// its own process group (so that kill(-pid) reaches it like a terminal's Ctrl-C would). Its
/// stderr goes to `logs`.log (outside `out`, which may be on a full file system).
struct IsolatedRun {
  std::unique_ptr<transport::ChildProcess> orch;
  fs::path out, shm, logs;
  std::string Log() const { return ReadFile(logs.string() + ".log"); }
};

/// `shm` empty: a fresh directory `out`.shm of its own; otherwise that directory, shared with the
/// other runs given the same one. `logs` empty: `out`.
IsolatedRun StartIsolated(const fs::path& config, const fs::path& out,
                          const std::vector<std::string>& extra, const fs::path& shm = {},
                          const fs::path& logs = {}) {
  IsolatedRun r;
  r.out = out;
  r.logs = logs.empty() ? out : logs;
  r.shm = shm;
  if (r.shm.empty()) {
    r.shm = out.string() + ".shm";
    fs::remove_all(r.shm);
  }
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
  spec.stdout_file = r.logs.string() + ".stdout.log";
  spec.stderr_file = r.logs.string() + ".log";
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
/// cycles.csv has only whole rows (each ends in a newline and has the header's number of fields)
/// and trials.csv one row per trial of cycles.csv. Normally cycles.csv has exactly
/// summary.windows rows and summary.trials is trials.csv's count; after a failed write
/// (`cut_back`) the recorder has cut both files back to the last whole trial, at most
/// summary.windows.
void ExpectCompleteFiles(const fs::path& out, const nlohmann::json& summary,
                         bool cut_back = false) {
  // The short summary written at an abort, when the full one did not fit on a full disk, has
  // the window of the abort only.
  const int64_t windows = summary.contains("windows") ? summary.at("windows").get<int64_t>()
                                                      : summary.at("aborted_window").get<int64_t>();
  const std::string cycles = ReadFile(out / "cycles.csv");
  ASSERT_FALSE(cycles.empty());
  EXPECT_EQ(cycles.back(), '\n') << "cycles.csv ends mid-row";
  const int rows = CsvRows(out / "cycles.csv");
  std::istringstream lines(cycles);
  std::string line;
  std::getline(lines, line);
  const auto fields = std::count(line.begin(), line.end(), ',');
  int bad = 0;
  while (std::getline(lines, line)) bad += std::count(line.begin(), line.end(), ',') != fields;
  EXPECT_EQ(bad, 0) << "rows of cycles.csv with a wrong number of fields";
  const std::string trials = ReadFile(out / "trials.csv");
  EXPECT_TRUE(trials.empty() || trials.back() == '\n') << "trials.csv ends mid-row";
  if (cut_back) {
    EXPECT_LE(rows, windows);
    EXPECT_EQ(rows % 100, 0) << "cycles.csv not cut back to whole trials";
  } else {
    EXPECT_EQ(rows, windows);
    EXPECT_EQ(summary.at("trials"), windows / 100);
  }
  EXPECT_EQ(CsvRows(out / "trials.csv"), rows / 100);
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
// The clean-up after a kill -9 removes only what the run's own processes owned (shm_cleanup.h):
// a run on another domain, sharing the same /dev/shm and under way while the killed run cleans
// up, keeps every file it owns and completes.

TEST(Faults, KillNineCleanUpLeavesARunOnAnotherDomainAlone) {
  const fs::path dir = FreshDir("faults_cleanup_other_run");
  const fs::path shm = dir / "shared.shm";
  const int domain = 1 + static_cast<int>(::getpid() % 101);
  // Run b must still be in its loop when run a has cleaned up: 40 trials (8 were over by then on
  // a quiet machine, and b's own clean exit had removed its files).
  const fs::path cfg_b = WriteExperimentConfig(dir, "b.yaml", {{"trials", "40"}});
  const fs::path cfg_a =
      WriteExperimentConfig(dir, "a.yaml", {{"trials", "12"}, {"barrier_timeout_ms", "2000"}});
  IsolatedRun b = StartIsolated(
      cfg_b, dir / "b", {"--seed", "7", "--domain", std::to_string(domain + 101), "--quiet"}, shm);
  ASSERT_TRUE(WaitRows(b, 50)) << b.Log();
  IsolatedRun a = StartIsolated(
      cfg_a, dir / "a", {"--seed", "3", "--domain", std::to_string(domain), "--quiet"}, shm);
  ASSERT_TRUE(WaitRows(a, 50)) << a.Log();
  const pid_t brain_a = ServerPid(a, "brain");
  ASSERT_GT(brain_a, 0);
  // What run b's three processes own in the shared /dev/shm now.
  std::vector<transport::ShmFile> owned_b = transport::OwnedShmFiles(b.orch->pid(), shm);
  for (const char* s : {"brain", "body"}) {
    const std::vector<transport::ShmFile> f = transport::OwnedShmFiles(ServerPid(b, s), shm);
    owned_b.insert(owned_b.end(), f.begin(), f.end());
  }
  ASSERT_GE(owned_b.size(), 3u) << "run b owns no segment or port: " << Join(ShmFiles(shm));

  ASSERT_EQ(::kill(brain_a, SIGKILL), 0);
  const auto st_a = a.orch->WaitFor(30s);
  ASSERT_TRUE(st_a.has_value()) << a.Log();
  EXPECT_EQ(st_a->code, 1) << a.Log();
  EXPECT_NE(a.Log().find("server 'brain' (pid " + std::to_string(brain_a) + ") died"),
            std::string::npos)
      << a.Log();
  ASSERT_FALSE(b.orch->Poll().has_value()) << "run b ended before run a's clean-up: no proof";
  ASSERT_LT(CsvRows(b.out / "cycles.csv"), 4000) << "run b's loop ended before run a's clean-up";
  for (const transport::ShmFile& f : owned_b) {
    struct stat now {};
    EXPECT_TRUE(::stat((shm / f.name).c_str(), &now) == 0 && now.st_ino == f.ino)
        << "run a's clean-up removed run b's " << f.name;
  }
  const auto st_b = b.orch->WaitFor(120s);
  ASSERT_TRUE(st_b.has_value()) << b.Log();
  EXPECT_TRUE(st_b->ok()) << st_b->Describe() << "\n" << b.Log();
  EXPECT_EQ(ReadJson(b.out / "summary.json")["status"], "completed");
  EXPECT_TRUE(ShmFiles(shm).empty()) << "left in /dev/shm: " << Join(ShmFiles(shm));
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
};

// gtest prints the case by its name (instead of its bytes).
void PrintTo(const Case& c, std::ostream* os) { *os << c.name; }

uint64_t MatrixSeed() {
  const char* s = std::getenv("VL_FAULT_SEED");
  return s != nullptr ? std::strtoull(s, nullptr, 10) : 20261217;
}

/// What a case expects at the end of a run.
struct Expected {
  int code = 1;
  std::string status = "aborted";
  std::string cause;         // in the log and in summary.error; empty: no error at all
  std::string clean_server;  // a server whose log must end with its clean shutdown line
  bool both_clean = false;   // both servers shut down cleanly (and weights.json was written)
  bool cut_back = false;     // files cut back to whole trials after a write error
};

/// The checks every case ends with; `brain`/`body` are the run's server pids.
void ExpectEnd(const IsolatedRun& r, const transport::ExitStatus& st, const Expected& e,
               pid_t brain, pid_t body) {
  const std::string log = r.Log();
  EXPECT_EQ(st.code, e.code) << st.Describe() << "\n" << log;
  if (!e.cause.empty()) {
    EXPECT_NE(log.find(e.cause), std::string::npos) << log;
  }
  const auto summary = ReadJson(r.out / "summary.json");
  EXPECT_EQ(summary["status"], e.status) << summary.dump(2);
  const std::string error = summary.value("error", "");
  if (e.cause.empty()) {
    EXPECT_EQ(error, "");
  } else {
    EXPECT_NE(error.find(e.cause), std::string::npos) << error;
  }
  const auto last_line = [&](const std::string& s) {
    return LastLine(r.out / (s + "_server.log"));
  };
  if (!e.clean_server.empty()) {  // the faulty server is named, and only it
    EXPECT_EQ(error.find("'" + e.clean_server + "'"), std::string::npos) << error;
    EXPECT_NE(last_line(e.clean_server).find("shutdown after"), std::string::npos)
        << e.clean_server << ": " << last_line(e.clean_server);
  }
  if (e.both_clean) {
    for (const char* s : {"brain", "body"})
      EXPECT_NE(last_line(s).find("shutdown after"), std::string::npos)
          << s << ": " << last_line(s);
    EXPECT_TRUE(fs::exists(r.out / "weights.json"));
  }
  ExpectCompleteFiles(r.out, summary, e.cut_back);
  EXPECT_FALSE(Alive(brain)) << "orphan brain_server";
  EXPECT_FALSE(Alive(body)) << "orphan body_server";
}

/// A tmpfs of `kib` KiB mounted on a fresh directory under /tmp for the life of the object
/// (unmounted lazily, so that a failed test leaves no mount behind). `error` is set if the mount
/// failed (not root, no CAP_SYS_ADMIN).
struct SmallTmpfs {
  fs::path dir;
  std::string error;
  explicit SmallTmpfs(int kib) {
    char tmpl[] = "/tmp/vl_faults_disk.XXXXXX";
    if (::mkdtemp(tmpl) == nullptr) {
      error = std::string("mkdtemp: ") + std::strerror(errno);
      return;
    }
    dir = tmpl;
    const std::string opts = "size=" + std::to_string(kib) + "k";
    if (::mount("tmpfs", dir.c_str(), "tmpfs", 0, opts.c_str()) != 0)
      error = "mount -t tmpfs -o " + opts + " on " + dir.string() + ": " + std::strerror(errno);
  }
  ~SmallTmpfs() {
    if (dir.empty()) return;
    if (error.empty()) ::umount2(dir.c_str(), MNT_DETACH);
    ::rmdir(dir.c_str());
  }
};

class FaultMatrix : public ::testing::TestWithParam<Case> {};

// A fault of one run: a signal to a server or to the orchestrator at the window, or a file system
// that fills up (its size is what makes the window random).
void RunSingleFault(const Case& c, int at_window, const fs::path& dir) {
  const fs::path cfg =
      WriteExperimentConfig(dir, "rvor.yaml", {{"trials", "12"}, {"barrier_timeout_ms", "2000"}});
  std::unique_ptr<SmallTmpfs> disk;
  fs::path out = dir / "run";
  if (c.fault == Fault::kFullDisk) {
    // spikes.bin grows by about 0.8 MB per trial: full within the first 4 trials.
    const int kib = 1024 + 32 * (at_window % 64);
    disk = std::make_unique<SmallTmpfs>(kib);
    if (!disk->error.empty())
      GTEST_SKIP() << "full disk needs a tmpfs of its own, and mounting one failed (the test must "
                      "run as root): "
                   << disk->error;
    std::cout << "full disk: run directory on a " << kib << " KiB tmpfs\n";
    out = disk->dir / "run";
  }
  // /dev/shm and the logs off the (possibly full) disk.
  IsolatedRun r = StartIsolated(cfg, out, {"--seed", "3"}, dir / "run.shm", dir / "run");
  // A full disk may end the run before the first trial is flushed: only the servers are awaited.
  if (c.fault != Fault::kFullDisk) {
    ASSERT_TRUE(WaitRows(r, at_window)) << r.Log();
  }
  pid_t brain = -1, body = -1;
  for (auto until = Clock::now() + 90s; Clock::now() < until && (brain < 0 || body < 0);) {
    brain = ServerPid(r, "brain");
    body = ServerPid(r, "body");
    std::this_thread::sleep_for(2ms);
  }
  ASSERT_GT(brain, 0);
  ASSERT_GT(body, 0);
  const pid_t target = std::string(c.target) == "brain" ? brain : body;
  const std::string other = std::string(c.target) == "brain" ? "body" : "brain";
  const auto t0 = Clock::now();
  Expected e;
  switch (c.fault) {
    case Fault::kKill9:
      ASSERT_EQ(::kill(target, SIGKILL), 0);
      e.cause = std::string("server '") + c.target + "' (pid " + std::to_string(target) +
                ") died during window";
      e.clean_server = other;  // only the faulty server is named; the other was stopped cleanly
      break;
    case Fault::kStopLongerThanTimeout:
      ASSERT_EQ(::kill(target, SIGSTOP), 0);
      e.cause = std::string("server '") + c.target + "' (pid " + std::to_string(target) +
                ") did not complete window";
      e.clean_server = other;
      break;
    case Fault::kSigint:  // Ctrl-C: the terminal signals the whole foreground process group
      ASSERT_EQ(::kill(-r.orch->pid(), SIGINT), 0);
      e = {130, "interrupted", "interrupted by SIGINT", "", true, false};
      break;
    case Fault::kSigterm:
      ASSERT_EQ(::kill(r.orch->pid(), SIGTERM), 0);
      e = {143, "interrupted", "interrupted by SIGTERM", "", true, false};
      break;
    case Fault::kFullDisk:
      // The servers' logs and final weights are on the full disk too: no clean line to expect.
      e.cause = "No space left on device";
      e.cut_back = true;
      break;
    case Fault::kConcurrentRuns:
      FAIL() << "not a single-run fault";
  }
  // The cause is reported within 1 s of a death (the pidfd), after the barrier timeout (2 s) for
  // a stall, at the next barrier for a signal.
  const bool aborted = e.status == "aborted";
  const double reported = WaitLog(r, aborted ? "run aborted at window" : e.cause,
                                  c.fault == Fault::kFullDisk ? 120s : 20s);
  const auto st = r.orch->WaitFor(30s);
  if (c.fault == Fault::kStopLongerThanTimeout) ::kill(target, SIGCONT);
  ASSERT_TRUE(st.has_value()) << "the orchestrator hung\n" << r.Log();
  const double exited = Since(t0);
  EXPECT_GE(reported, 0) << r.Log();
  if (c.fault == Fault::kKill9) {
    EXPECT_LT(reported, 1.0) << r.Log();
  }
  // The timeout (2 s) plus a loaded machine's scheduling.
  if (c.fault == Fault::kStopLongerThanTimeout) {
    EXPECT_LT(reported, 4.5) << r.Log();
  }
  if (c.fault != Fault::kFullDisk) {
    EXPECT_LT(exited, 15.0) << r.Log();
  }
  ExpectEnd(r, *st, e, brain, body);
  EXPECT_TRUE(ShmFiles(r.shm).empty()) << "left in /dev/shm: " << Join(ShmFiles(r.shm));
}

// A run that fails at start-up after a server link exists: the brain is launched locally, the
// body is to be attached and no lobby serves it on this domain, so the join times out while the
// brain's link holds DDS readers. Those must be deleted before the orchestrator's participant:
// on 24 Dec the constructor's unwinding deleted the participant first and the orchestrator
// segfaulted in Fast DDS's delete_datareader (3 of 3 runs with a 100 ms start-up timeout, and
// one run of the concurrent case) instead of saying why the run did not start.
TEST(Faults, AStartUpFailureAfterTheFirstLinkIsReportedAndLeavesNothingBehind) {
  const fs::path dir = FreshDir("faults_startup_failure");
  const std::string domain = std::to_string(1 + ::getpid() % 101);
  const fs::path cfg =
      WriteExperimentConfig(dir, "rvor.yaml", {{"trials", "1"}, {"startup_timeout_ms", "1500"}});
  std::string text = ReadFile(cfg);
  const std::size_t at = text.find("launcher: local}", text.find("{name: body,"));
  ASSERT_NE(at, std::string::npos) << text;
  text.replace(at, std::string("launcher: local}").size(), "launcher: attach}");
  std::ofstream(cfg) << text;
  IsolatedRun r = StartIsolated(cfg, dir / "run", {"--domain", domain, "--quiet"});
  pid_t brain = -1;
  for (auto until = Clock::now() + 20s; Clock::now() < until && brain < 0 && !r.orch->Poll();) {
    brain = ServerPid(r, "brain");
    std::this_thread::sleep_for(2ms);
  }
  const auto st = r.orch->WaitFor(60s);
  ASSERT_TRUE(st.has_value()) << "the orchestrator hung\n" << r.Log();
  EXPECT_FALSE(st->signaled) << st->Describe() << "\n" << r.Log();
  EXPECT_EQ(st->code, 1) << st->Describe() << "\n" << r.Log();
  EXPECT_NE(r.Log().find("participant 'body'"), std::string::npos) << r.Log();
  EXPECT_GT(brain, 0) << "the brain server was never launched, so no link existed: " << r.Log();
  EXPECT_FALSE(Alive(brain)) << "orphan brain_server";
  EXPECT_TRUE(ShmFiles(r.shm).empty()) << "left in /dev/shm: " << Join(ShmFiles(r.shm));
}

// Issue 11 defect 4: four runs on one domain at once (two pairs with the same seed) each complete
// with the spike hash of the same run alone. The first run is under way (at the matrix's window)
// when the other three start, so their discovery and first windows overlap its steps. All four
// share one /dev/shm, so the shared-memory transport is in play between them, and it must be
// empty once they are done.
void RunConcurrent(int at_window, const fs::path& dir) {
  const fs::path cfg = WriteExperimentConfig(dir, "rvor.yaml", {{"trials", "3"}});
  const std::string domain = std::to_string(1 + ::getpid() % 101);
  const std::vector<std::string> seeds = {"21", "22", "21", "22"};
  const auto args = [&](const std::string& seed) {
    return std::vector<std::string>{"--seed", seed, "--domain", domain, "--quiet"};
  };
  std::map<std::string, std::string> solo_hash;
  for (const std::string seed : {"21", "22"}) {
    IsolatedRun solo = StartIsolated(cfg, dir / ("solo" + seed), args(seed));
    const auto st = solo.orch->WaitFor(120s);
    ASSERT_TRUE(st.has_value() && st->ok()) << solo.Log();
    solo_hash[seed] = ReadJson(solo.out / "summary.json")["spike_raster_sha256"];
  }
  EXPECT_NE(solo_hash["21"], solo_hash["22"]);
  const fs::path shm = dir / "shared.shm";
  std::vector<IsolatedRun> runs;
  runs.push_back(StartIsolated(cfg, dir / "run0", args(seeds[0]), shm));
  ASSERT_TRUE(WaitRows(runs[0], at_window % 250)) << runs[0].Log();
  for (std::size_t i = 1; i < seeds.size(); ++i)
    runs.push_back(StartIsolated(cfg, dir / ("run" + std::to_string(i)), args(seeds[i]), shm));
  // The servers of each run, while they live (checked for orphans at the end).
  std::vector<std::pair<pid_t, pid_t>> servers(runs.size(), {-1, -1});
  for (int tries = 0; tries < 2000; ++tries) {
    bool all = true;
    for (std::size_t i = 0; i < runs.size(); ++i) {
      if (servers[i].first < 0) servers[i].first = ServerPid(runs[i], "brain");
      if (servers[i].second < 0) servers[i].second = ServerPid(runs[i], "body");
      all = all && servers[i].first > 0 && servers[i].second > 0;
    }
    if (all) break;
    std::this_thread::sleep_for(5ms);
  }
  for (std::size_t i = 0; i < runs.size(); ++i) {
    SCOPED_TRACE("run " + std::to_string(i) + " seed " + seeds[i]);
    const auto st = runs[i].orch->WaitFor(180s);
    ASSERT_TRUE(st.has_value()) << "the orchestrator hung\n" << runs[i].Log();
    ExpectEnd(runs[i], *st, {0, "completed", "", "", true, false}, servers[i].first,
              servers[i].second);
    const auto s = ReadJson(runs[i].out / "summary.json");
    EXPECT_EQ(s["dds"]["domain_id"], std::stoi(domain));
    EXPECT_EQ(s["spike_raster_sha256"], solo_hash[seeds[i]]);
  }
  EXPECT_TRUE(ShmFiles(shm).empty()) << "left in /dev/shm: " << Join(ShmFiles(shm));
}

TEST_P(FaultMatrix, EndsWithTheRightStatusCauseAndNothingLeftBehind) {
  const Case& c = GetParam();
  std::mt19937_64 rng(MatrixSeed() ^ std::hash<std::string>{}(c.name));
  const int at_window = 30 + static_cast<int>(rng() % 300);  // within the first 4 trials
  std::cout << "fault " << c.name << " at window " << at_window << " (VL_FAULT_SEED "
            << MatrixSeed() << ")\n";
  const fs::path dir = FreshDir(std::string("faults_") + c.name);
  if (c.fault == Fault::kConcurrentRuns) {
    RunConcurrent(at_window, dir);
  } else {
    RunSingleFault(c, at_window, dir);
  }
}

INSTANTIATE_TEST_SUITE_P(
    Faults, FaultMatrix,
    ::testing::Values(Case{"kill9_brain", Fault::kKill9, "brain"},
                      Case{"kill9_body", Fault::kKill9, "body"},
                      Case{"sigstop_brain", Fault::kStopLongerThanTimeout, "brain"},
                      Case{"sigstop_body", Fault::kStopLongerThanTimeout, "body"},
                      Case{"sigint", Fault::kSigint, ""}, Case{"sigterm", Fault::kSigterm, ""},
                      Case{"full_disk", Fault::kFullDisk, ""},
                      Case{"concurrent_runs", Fault::kConcurrentRuns, ""}),
    [](const ::testing::TestParamInfo<Case>& i) { return std::string(i.param.name); });

}  // namespace
}  // namespace vorloop::e2e
