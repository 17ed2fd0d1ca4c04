// Controlling a running r-VOR run over DDS with the real CLI (docs/control.md): hot swap of
// head_twist with another correction gain and back, broken plugins refused, pause / step /
// resume invisible in the results, stop ending the run cleanly.
//
// head_twist is the TF swapped because its output is non-zero from the first window (eye_twist's
// read-outs are still 0 in a few-trial run): row k of cycles.csv holds cmd_head computed by the
// TF step of window k from that row's t_s and p_h, so from the swap window on every row must
// follow the new gain exactly.
#include <gtest/gtest.h>

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <regex>
#include <thread>

#include "common/sha256.h"
#include "common/transport/shm_cleanup.h"
#include "tests/e2e/e2e_util.h"
#include "transfer_functions/vor_tfs.h"

namespace vorloop::e2e {
namespace {

using namespace std::chrono_literals;

/// The window of "... done at window N" in a CLI reply, or -1.
int64_t ReplyWindow(const Cli& c) {
  std::smatch m;
  if (!std::regex_search(c.out, m, std::regex(R"(at window (\d+))"))) return -1;
  return std::stoll(m[1]);
}

struct Rows {
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;
  std::size_t Col(const std::string& name) const {
    for (std::size_t i = 0; i < header.size(); ++i)
      if (header[i] == name) return i;
    ADD_FAILURE() << "no column " << name;
    return 0;
  }
};

Rows ReadCsv(const fs::path& p) {
  Rows r;
  std::ifstream in(p);
  std::string line;
  bool first = true;
  while (std::getline(in, line)) {
    std::vector<std::string> cells;
    std::stringstream s(line);
    for (std::string c; std::getline(s, c, ',');) cells.push_back(c);
    if (first)
      r.header = cells;
    else
      r.rows.push_back(cells);
    first = false;
  }
  return r;
}

class Control : public OwnControlDomain {};

TEST_F(Control, SwapsHeadTwistMidRunAtTheRepliedWindowRefusesBrokenPluginsAndSwapsBack) {
  const fs::path dir = FreshDir("control_swap");
  const fs::path out = dir / "run";
  const std::string lib = (BinDir().parent_path() / "lib").string();
  // Started paused and stepped 50 windows, so that the pause below lands early in the run
  // however fast it is (a pause sent right after the start can arrive hundreds of windows later).
  auto run = StartOrchestrator(SourceDir() / "configs/experiments/rvor.yaml", out,
                               {"--trials", "5", "--quiet", "--paused"});
  const std::string run_arg = out.string();
  ASSERT_EQ(RunCli("control " + run_arg + " step 50 --timeout 20000").code, 0);

  const Cli pause = RunCli("control " + run_arg + " pause --timeout 20000");
  ASSERT_EQ(pause.code, 0) << pause.out;
  const int64_t p = ReplyWindow(pause);
  ASSERT_GE(p, 0) << pause.out;
  const Cli ps = RunCli("ps");
  EXPECT_NE(ps.out.find("paused"), std::string::npos) << ps.out;
  EXPECT_NE(ps.out.find(out.string()), std::string::npos) << ps.out;

  // A swap sent to a paused run is answered at once (its trial step runs on the inputs of the
  // last window) and takes effect at the window the run is paused at. Without --params a swap
  // keeps the running instance's params, so the swap back passes the config's: none.
  const auto swap_paused = [&](const std::string& params) {
    return RunCli("swap " + run_arg + " --tf head_twist --plugin " + lib +
                  "/libvl_tf_head_twist.so --params " + params + " --timeout 20000");
  };
  const Cli swap = swap_paused("'{correction_gain: 5.0}'");
  ASSERT_EQ(swap.code, 0) << swap.out;
  const int64_t s = ReplyWindow(swap);
  EXPECT_EQ(s, p) << "not at the paused window: " << swap.out;
  EXPECT_NE(swap.out.find("now paused"), std::string::npos) << swap.out;

  // step 40 runs windows s .. s+39 with the new plugin, then the run holds at s+40.
  const Cli step = RunCli("control " + run_arg + " step 40");
  EXPECT_EQ(ReplyWindow(step), s) << step.out;
  const std::string held_at = std::to_string(s + 40) + "/500";
  Cli ps40;
  for (int i = 0; i < 20; ++i) {
    ps40 = RunCli("ps --listen 500");
    if (ps40.out.find(held_at) != std::string::npos && ps40.out.find("paused") != std::string::npos)
      break;
  }
  ASSERT_NE(ps40.out.find(held_at), std::string::npos) << "not paused 40 windows later:\n"
                                                       << ps40.out;
  // Broken plugins (refused at the request or by the trial step, while paused; not while the
  // accepted swap above was pending: that one refuses a second swap of the TF).
  const Cli wrong_ports =
      RunCli("swap " + run_arg + " --tf head_twist --plugin " + std::string(VL_WRONG_PORT_PLUGIN));
  EXPECT_EQ(wrong_ports.code, 1) << wrong_ports.out;
  EXPECT_NE(wrong_ports.out.find("REFUSED"), std::string::npos) << wrong_ports.out;
  EXPECT_NE(wrong_ports.out.find("differ from those of the running plugin"), std::string::npos)
      << wrong_ports.out;
  const Cli bad_abi =
      RunCli("swap " + run_arg + " --tf head_twist --plugin " + std::string(VL_BAD_ABI_PLUGIN));
  EXPECT_EQ(bad_abi.code, 1) << bad_abi.out;
  EXPECT_NE(bad_abi.out.find("ABI version 99.0"), std::string::npos) << bad_abi.out;
  const Cli missing =
      RunCli("swap " + run_arg + " --tf head_twist --plugin " + (dir / "missing.so").string());
  EXPECT_NE(missing.out.find("no such file"), std::string::npos) << missing.out;

  const Cli back = swap_paused("'{}'");
  ASSERT_EQ(back.code, 0) << back.out;
  const int64_t b = ReplyWindow(back);
  EXPECT_EQ(b, s + 40) << back.out;
  const Cli resume = RunCli("control " + run_arg + " resume");
  EXPECT_EQ(resume.code, 0) << resume.out;

  const auto st = run->WaitFor(120s);
  ASSERT_TRUE(st.has_value()) << "the run did not end";
  EXPECT_TRUE(st->ok()) << st->Describe() << "\n" << ReadFile(out.string() + ".log");

  const auto summary = ReadJson(out / "summary.json");
  EXPECT_EQ(summary["status"], "completed");
  ASSERT_EQ(summary["swaps"].size(), 5u) << summary["swaps"].dump(1);
  EXPECT_EQ(summary["swaps"][0]["result"], "swapped");
  EXPECT_EQ(summary["swaps"][0]["window"], s);
  EXPECT_EQ(summary["swaps"][0]["tf"], "head_twist");
  EXPECT_EQ(summary["swaps"][0]["sha256"].get<std::string>().size(), 64u);
  for (int i = 1; i <= 3; ++i) EXPECT_EQ(summary["swaps"][i]["result"], "refused");
  EXPECT_EQ(summary["swaps"][4]["result"], "swapped");
  EXPECT_EQ(summary["swaps"][4]["window"], b);
  // The loop stall of a swap: budget 10 ms, typically ~2 ms here (docs/control.md); the bound
  // leaves room for the shared 2-core test machine.
  for (const auto& sw : summary["swaps"])
    EXPECT_LT(sw["prepare_ms"].get<double>() + sw["apply_ms"].get<double>(), 20.0) << sw.dump();

  // Every row follows the formula with the gain in force at its window.
  const Rows c = ReadCsv(out / "cycles.csv");
  ASSERT_EQ(c.rows.size(), 500u);
  const std::size_t ct = c.Col("t_s"), cp = c.Col("p_h"), cc = c.Col("cmd_head");
  tf::HeadTwistParams base, five;
  five.correction_gain = 5.0;
  int differs = 0;
  for (std::size_t k = 0; k < c.rows.size(); ++k) {
    const double t_s = std::stod(c.rows[k][ct]), p_h = std::stod(c.rows[k][cp]);
    const double got = std::stod(c.rows[k][cc]);
    const bool swapped = static_cast<int64_t>(k) >= s && static_cast<int64_t>(k) < b;
    const double want = tf::HeadTwistCommand(t_s, p_h, swapped ? five : base);
    const double other = tf::HeadTwistCommand(t_s, p_h, swapped ? base : five);
    EXPECT_NEAR(got, want, 1e-9 * (1.0 + std::abs(want))) << "window " << k;
    if (std::abs(want - other) > 1e-6) ++differs;
  }
  EXPECT_GT(differs, 400) << "the two gains give the same commands: the test would not see a swap";
}

TEST_F(Control, PauseAndStepsLeaveTheResultIdenticalAndStopEndsTheRunCleanly) {
  const fs::path dir = FreshDir("control_pause");
  const fs::path config = SourceDir() / "configs/experiments/rvor.yaml";
  const OrchestratorRun ref = RunOrchestrator(config, dir / "ref", {"--trials", "3", "--quiet"});
  ASSERT_TRUE(ref.status.ok()) << ref.log;

  // Started paused and stepped 50 windows (see above), then paused again mid-run.
  auto run = StartOrchestrator(config, dir / "paused", {"--trials", "3", "--quiet", "--paused"});
  const std::string run_arg = (dir / "paused").string();
  ASSERT_EQ(RunCli("control " + run_arg + " step 50 --timeout 20000").code, 0);
  const Cli pause = RunCli("control " + run_arg + " pause --timeout 20000");
  ASSERT_EQ(pause.code, 0) << pause.out;
  std::this_thread::sleep_for(2s);  // longer than nothing, shorter than the servers' idle backstop
  const Cli step = RunCli("control " + run_arg + " step 7");
  EXPECT_EQ(step.code, 0) << step.out;
  EXPECT_EQ(ReplyWindow(step), ReplyWindow(pause));
  const std::string paused_at = std::to_string(ReplyWindow(pause) + 7) + "/300";
  Cli ps;
  for (int i = 0; i < 20; ++i) {  // the 7 windows take ~70 ms; discovery of ps varies
    ps = RunCli("ps --listen 500");
    if (ps.out.find(paused_at) != std::string::npos) break;
  }
  EXPECT_NE(ps.out.find(paused_at), std::string::npos) << "not paused 7 windows later:\n" << ps.out;
  EXPECT_NE(ps.out.find("paused"), std::string::npos) << ps.out;
  const Cli resume = RunCli("control " + run_arg + " resume");
  EXPECT_EQ(resume.code, 0) << resume.out;
  const auto st = run->WaitFor(120s);
  ASSERT_TRUE(st.has_value());
  EXPECT_TRUE(st->ok()) << st->Describe();
  EXPECT_EQ(ReadJson(dir / "paused" / "summary.json")["status"], "completed");
  for (const char* f : {"cycles.csv", "trials.csv"})
    EXPECT_EQ(ReadFile(dir / "paused" / f), ReadFile(dir / "ref" / f)) << f;

  // Paused and stepped first, so that the stop cannot come after the run's end.
  auto longer =
      StartOrchestrator(config, dir / "stopped", {"--trials", "20", "--quiet", "--paused"});
  ASSERT_EQ(RunCli("control " + (dir / "stopped").string() + " step 50 --timeout 20000").code, 0);
  const Cli stop = RunCli("control " + (dir / "stopped").string() + " stop --timeout 20000");
  ASSERT_EQ(stop.code, 0) << stop.out;
  const auto st2 = longer->WaitFor(60s);
  ASSERT_TRUE(st2.has_value()) << "a stopped run did not end";
  EXPECT_TRUE(st2->ok()) << st2->Describe();
  const auto summary = ReadJson(dir / "stopped" / "summary.json");
  EXPECT_EQ(summary["status"], "stopped");
  EXPECT_EQ(summary["stopped_window"], ReplyWindow(stop));
  EXPECT_EQ(summary["windows"], ReplyWindow(stop));
  EXPECT_LT(ReplyWindow(stop), 2000);
  EXPECT_EQ(CsvRows(dir / "stopped" / "cycles.csv"), ReplyWindow(stop));

  const Cli nobody = RunCli("control no-such-run pause --timeout 500");
  EXPECT_EQ(nobody.code, 3) << nobody.out;
}

/// A config with a 1 s barrier timeout and a 4 s server idle backstop (3 trials).
fs::path ShortTimeoutConfig(const fs::path& dir) {
  return WriteExperimentConfig(dir, "rvor.yaml",
                               {{"trials", "3"},
                                {"barrier_timeout_ms", "1000"},
                                {"startup_timeout_ms", "20000\n  server_idle_timeout_s: 4"}});
}

/// True if process `pid` has exited (gone, or a zombie of a parent that does not reap it).
bool Exited(pid_t pid) {
  const std::string stat = ReadFile(fs::path("/proc") / std::to_string(pid) / "stat");
  const std::size_t paren = stat.rfind(')');
  return paren == std::string::npos || paren + 2 >= stat.size() || stat[paren + 2] == 'Z';
}

// A pause longer than the barrier timeout (6x) and than the servers' idle backstop (1.5x) ends
// nothing: the orchestrator holds the servers (vl/hold) and no barrier timeout runs. Without the
// holds the servers end after 4 s idle and the run aborts at the next window.
TEST_F(Control, APauseLongerThanTheBarrierTimeoutAndTheServersIdleBackstopChangesNothing) {
  const fs::path dir = FreshDir("control_long_pause");
  const fs::path config = ShortTimeoutConfig(dir);
  const OrchestratorRun ref = RunOrchestrator(config, dir / "ref", {"--quiet"});
  ASSERT_TRUE(ref.status.ok()) << ref.log;

  // Started paused and stepped 50 windows, so that the pause lands mid-run however fast the run
  // is (its 300 windows take about 0.15 s: a pause sent after a free start can come too late).
  auto run = StartOrchestrator(config, dir / "paused", {"--quiet", "--paused"});
  const std::string run_arg = (dir / "paused").string();
  ASSERT_EQ(RunCli("control " + run_arg + " step 50 --timeout 20000").code, 0);
  const Cli pause = RunCli("control " + run_arg + " pause --timeout 20000");
  ASSERT_EQ(pause.code, 0) << pause.out;
  std::this_thread::sleep_for(6s);
  const std::vector<pid_t> servers = ChildrenNamed(run->pid(), "brain_server");
  ASSERT_EQ(servers.size(), 1u) << "the brain server did not wait for the paused run";
  EXPECT_FALSE(Exited(servers[0])) << "the brain server ended during the pause";
  const Cli resume = RunCli("control " + run_arg + " resume");
  EXPECT_EQ(resume.code, 0) << resume.out;
  EXPECT_EQ(ReplyWindow(resume), ReplyWindow(pause)) << resume.out;
  const auto st = run->WaitFor(120s);
  ASSERT_TRUE(st.has_value());
  EXPECT_TRUE(st->ok()) << st->Describe() << "\n" << ReadFile(run_arg + ".log");
  EXPECT_EQ(ReadJson(dir / "paused" / "summary.json")["status"], "completed");
  for (const char* f : {"cycles.csv", "trials.csv"})
    EXPECT_EQ(ReadFile(dir / "paused" / f), ReadFile(dir / "ref" / f)) << f;
}

// ... but an orchestrator that stops running while paused (SIGSTOP: no holds, no DDS liveliness)
// is noticed by its servers: they end by themselves within the backstop or the peer lease.
TEST_F(Control, ServersOfAPausedRunWhoseOrchestratorStoppedRunningEndByThemselves) {
  const fs::path dir = FreshDir("control_frozen_pause");
  const fs::path config = ShortTimeoutConfig(dir);
  // Started paused and stepped, as above, so that the pause cannot come after the run's end.
  auto run = StartOrchestrator(config, dir / "frozen", {"--quiet", "--paused"});
  ASSERT_EQ(RunCli("control " + (dir / "frozen").string() + " step 50 --timeout 20000").code, 0);
  const Cli pause = RunCli("control " + (dir / "frozen").string() + " pause --timeout 20000");
  ASSERT_EQ(pause.code, 0) << pause.out;
  std::vector<pid_t> servers = ChildrenNamed(run->pid(), "brain_server");
  for (pid_t p : ChildrenNamed(run->pid(), "body_server")) servers.push_back(p);
  ASSERT_EQ(servers.size(), 2u);
  // The orchestrator is killed at the end: its shared memory goes after it (shm_cleanup.h).
  transport::ShmOwnerWatch shm;
  shm.Add(run->pid());
  run->Signal(SIGSTOP);
  const auto t0 = std::chrono::steady_clock::now();
  bool all_ended = false;
  while (!all_ended && std::chrono::steady_clock::now() - t0 < 15s) {
    std::this_thread::sleep_for(100ms);
    all_ended = std::all_of(servers.begin(), servers.end(), Exited);
  }
  const double waited =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  run->Signal(SIGKILL);
  static_cast<void>(run->WaitFor(10s));
  shm.RemoveDead();
  // Its ports that the servers' and the control clients' writers re-created before they ended:
  // on the run's domain and on this test's control domain, both this test's (shm_cleanup.h).
  const int domain = LoggedDomain(ReadFile((dir / "frozen").string() + ".log"));
  EXPECT_GE(domain, 0) << "no 'DDS domain N' in the run's log";
  if (domain >= 0) transport::RemoveDeadDomainPorts(domain);
  transport::RemoveDeadDomainPorts(std::stoi(std::getenv("VORLOOP_CONTROL_DOMAIN")));
  EXPECT_TRUE(all_ended) << "the servers of a stopped orchestrator still run after 15 s";
  // The backstop is 4 s, the peer lease 3 s: neither fires before 2.5 s.
  EXPECT_GT(waited, 2.5);
  std::cout << "servers ended " << waited << " s after the orchestrator stopped\n";
}

// --watch-plugins: the loaded eye_twist .so is replaced (1) by a rebuild written elsewhere and
// renamed over it, (2) by the original written in place slowly (half of it, then the rest). Each
// complete file is swapped in at a logged window; the half-written one is refused, never loaded.
TEST_F(Control, WatchPluginsSwapsInACompleteRebuildAndNeverAHalfWrittenOne) {
  const fs::path dir = FreshDir("control_watch");
  const fs::path plugins = dir / "plugins";
  fs::create_directories(plugins);
  const fs::path so = plugins / "libvl_tf_eye_twist.so";
  const fs::path original = BinDir().parent_path() / "lib" / "libvl_tf_eye_twist.so";
  fs::copy_file(original, so);
  // 60 trials: the three file changes below are each noticed and answered some hundred windows
  // later (about 700 apart on 25 Dec, 0.5 s), and a 20-trial run, 1.3 s at 15x real time, ended
  // before the third one.
  fs::path config = WriteExperimentConfig(dir, "rvor.yaml", {{"trials", "60"}});
  {
    std::string text = ReadFile(config);
    const std::string at = "plugin: eye_twist";
    const std::size_t pos = text.find(at);
    ASSERT_NE(pos, std::string::npos);
    text.insert(pos + at.size(), "\n    library: " + so.string());
    std::ofstream(config) << text;
  }
  const std::string rebuild = ReadFile(VL_EYE_TWIST_REBUILD);
  const std::string first = ReadFile(original);
  ASSERT_NE(rebuild, first) << "the rebuild must differ from the original";
  const fs::path out = dir / "run";
  auto run = StartOrchestrator(config, out, {"--quiet", "--watch-plugins"});
  for (int i = 0; i < 200 && CsvRows(out / "cycles.csv") < 20; ++i)
    std::this_thread::sleep_for(50ms);
  ASSERT_GE(CsvRows(out / "cycles.csv"), 20) << ReadFile(out.string() + ".log");

  const auto write = [](const fs::path& p, const std::string& bytes) {
    std::ofstream f(p, std::ios::binary | std::ios::trunc);
    f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  };
  const auto swaps_logged = [&](std::size_t n) {
    const std::regex line(R"(control: window \d+: swap \(watch\))");
    const std::string log = ReadFile(out.string() + ".log");
    return static_cast<std::size_t>(std::distance(
               std::sregex_iterator(log.begin(), log.end(), line), std::sregex_iterator())) >= n;
  };
  write(dir / "tmp.so", rebuild);  // (1) written elsewhere, then renamed over the loaded file
  fs::rename(dir / "tmp.so", so);
  for (int i = 0; i < 100 && !swaps_logged(1); ++i) std::this_thread::sleep_for(50ms);
  ASSERT_TRUE(swaps_logged(1)) << ReadFile(out.string() + ".log");
  write(so, first.substr(0, first.size() / 2));  // (2) in place, slowly: half of it ...
  for (int i = 0; i < 100 && !swaps_logged(2); ++i) std::this_thread::sleep_for(50ms);
  ASSERT_TRUE(swaps_logged(2)) << ReadFile(out.string() + ".log");
  write(so, first);  // ... then all of it
  for (int i = 0; i < 100 && !swaps_logged(3); ++i) std::this_thread::sleep_for(50ms);
  ASSERT_TRUE(swaps_logged(3)) << ReadFile(out.string() + ".log");

  const auto st = run->WaitFor(180s);
  ASSERT_TRUE(st.has_value()) << "the run did not end";
  EXPECT_TRUE(st->ok()) << st->Describe() << "\n" << ReadFile(out.string() + ".log");
  const auto summary = ReadJson(out / "summary.json");
  EXPECT_EQ(summary["status"], "completed");
  ASSERT_EQ(summary["swaps"].size(), 3u) << summary["swaps"].dump(1);
  const std::string log = ReadFile(out.string() + ".log");
  const auto& sw = summary["swaps"];
  EXPECT_EQ(sw[0]["result"], "swapped") << sw.dump(1);
  EXPECT_EQ(sw[0]["tf"], "eye_twist");
  EXPECT_EQ(sw[0]["sha256"], Sha256OfString(rebuild));
  EXPECT_EQ(sw[1]["result"], "refused") << sw.dump(1);
  EXPECT_NE(sw[1]["detail"].get<std::string>().find("still being written"), std::string::npos);
  EXPECT_EQ(sw[1]["sha256"], "") << "the half-written file was read as a plugin";
  EXPECT_EQ(sw[2]["result"], "swapped") << sw.dump(1);
  EXPECT_EQ(sw[2]["sha256"], Sha256OfString(first));
  for (std::size_t i = 0; i < 3; ++i) {
    const std::string at = "control: window " + std::to_string(sw[i]["window"].get<int64_t>()) +
                           ": swap (watch) " + (i == 1 ? "refused" : "done");
    EXPECT_NE(log.find(at), std::string::npos) << at << "\n" << log;
  }
  EXPECT_LT(sw[0]["window"].get<int64_t>(), sw[2]["window"].get<int64_t>());
  EXPECT_EQ(CsvRows(out / "cycles.csv"), 6000);
}

}  // namespace
}  // namespace vorloop::e2e
