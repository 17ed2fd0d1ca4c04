// orchestrator: runs an experiment (three processes over Fast DDS by default) and writes its
// results; resumes a run from a checkpoint.
#include <fcntl.h>
#include <signal.h>
#include <sys/file.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <charconv>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/checked_io.h"
#include "common/config.h"
#include "common/heap.h"
#include "common/transport/cpu_placement.h"
#include "common/transport/transport_config.h"
#include "orchestrator/checkpoint.h"
#include "orchestrator/closed_loop.h"
#include "orchestrator/control_cli.h"
#include "orchestrator/experiment_config.h"
#include "orchestrator/recording/run_recording.h"
#include "orchestrator/recording/tools.h"
#include "orchestrator/replay.h"
#include "orchestrator/teardown_watchdog.h"
#include "transfer_functions/host/plugin_host.h"
#include "vorloop/version.h"

namespace {

namespace fs = std::filesystem;

std::string g_command_line;  // for the recording's provenance

constexpr const char* kUsage =
    "usage: orchestrator run CONFIG [--out DIR] [--seed N] [--trials N] [--in-process]\n"
    "                           [--checkpoint-every N] [--secure DIR] [--domain N]\n"
    "                           [--no-figures] [--no-record] [--watch-plugins] [--no-control]\n"
    "                           [--cpus NAME=LIST]... [--paused] [--quiet] [--force]\n"
    "       orchestrator resume DIR [--checkpoint trial-K] [--quiet]\n"
    "       orchestrator inspect REC [--json] | export REC --topic T [--csv] | recover REC [--out "
    "F]\n"
    "       orchestrator replay REC --as body|brain|tfs [--out DIR] [--from K] [--to K] [--rate "
    "X]\n"
    "                           [--config FILE] [--plugin-path DIR]... [--topic T]...\n"
    "                           [--in-process] [--quiet]\n"
    "       orchestrator replay REC --publish [--rate X] [--domain N] [--profile "
    "udp_loopback|shm]\n"
    "                           [--profiles XML] [--topic T]... [--from K] [--to K] [--wait-ms "
    "M]\n"
    "       orchestrator --version\n"
    "  run     Runs the experiment CONFIG (e.g. configs/experiments/rvor.yaml): launches its\n"
    "          participants (brain_server, body_server), advances them in 10 ms windows, "
    "evaluates\n"
    "          the TF plugins at every barrier and writes DIR (default runs/<name>-seed<N>):\n"
    "          summary.json, trials.csv, cycles.csv, spikes.bin, final weights, server logs and\n"
    "          figures/ (docs/run_outputs.md).\n"
    "          --in-process        every participant inside this process (no DDS)\n"
    "          --checkpoint-every N  the complete state every N trials, in "
    "DIR/checkpoints/trial-K\n"
    "          --secure DIR        DDS-Security (authentication, access control, encryption) with\n"
    "                              the material of scripts/make_security.sh DIR "
    "(docs/security.md)\n"
    "          --domain N          DDS domain 0..232 (default: the config's, else 1 + pid % 101)\n"
    "          --no-record         no DIR/recording.mcap (docs/recording.md)\n"
    "          --watch-plugins     swap in a TF's .so when it is rebuilt (docs/control.md)\n"
    "          --no-control        do not announce the run nor take control requests\n"
    "          --paused            hold before the first window until `control RUN resume` or\n"
    "                              `step N` (e.g. to attach tools first)\n"
    "          --force             DIR may hold an earlier run: its files are removed first\n"
    "          --cpus NAME=LIST    pin the orchestrator (NAME orchestrator) or a launcher-local\n"
    "                              participant to the CPUs LIST (e.g. brain=1, body=0-1);\n"
    "                              overrides the config's placement: (docs/transport.md)\n"
    "          DIR is locked for the run (DIR/.lock); a DIR that is not empty is refused without\n"
    "          --force; without --out, a taken default gets a suffix (-2, -3, ...).\n"
    "  resume  Continues the run in DIR from its newest checkpoint (or --checkpoint trial-K) with\n"
    "          the same config, seed and options, into the same directory, and finishes it.\n"
    "  inspect / export / recover  a run's recording.mcap (docs/recording.md)\n"
    "  replay  Runs the recording's experiment with one side (a participant, or the TFs) replaced\n"
    "          by the recording and compares every live message with the recorded one\n"
    "          (exit 0: no mismatches, 3: mismatches; summary.json \"replay\"). Recorded hot\n"
    "          swaps are applied at their windows, the plugin found by its SHA-256 at the\n"
    "          recorded path or in a --plugin-path DIR. --topic T (exact or glob, repeatable):\n"
    "          compare (or publish) only those recorded topics. --publish plays the recording\n"
    "          onto DDS domain N (default 0) with the live run's topic and type names, paced\n"
    "          by log time (--rate X, default 1; 0: as fast as possible).\n";

// SIGINT/SIGTERM: the first asks the loop to stop at the next barrier (then everything is
// flushed, summary.json says "interrupted" and the servers are shut down cleanly); a second one
// ends the process at once (the kernel then kills the servers: PR_SET_PDEATHSIG).
std::atomic<int> g_stop_signal{0};

void WriteStderr(const char* text) {
  std::size_t n = 0;
  while (text[n] != '\0') ++n;
  [[maybe_unused]] const ssize_t w = ::write(STDERR_FILENO, text, n);
}

extern "C" void OnStopSignal(int sig) {  // async-signal-safe only
  int expected = 0;
  if (g_stop_signal.compare_exchange_strong(expected, sig)) {
    WriteStderr(sig == SIGINT
                    ? "orchestrator: SIGINT: stopping at the next barrier (again to force)\n"
                    : "orchestrator: SIGTERM: stopping at the next barrier (again to force)\n");
    return;
  }
  WriteStderr("orchestrator: second signal: forced exit, the run directory is incomplete\n");
  ::_exit(128 + sig);
}

void InstallStopHandlers() {
  static_assert(std::atomic<int>::is_always_lock_free, "the handler needs a lock-free atomic");
  struct sigaction sa {};
  sa.sa_handler = OnStopSignal;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = SA_RESTART;
  ::sigaction(SIGINT, &sa, nullptr);
  ::sigaction(SIGTERM, &sa, nullptr);
}

template <class T>
bool ParseNumber(const std::string& s, T* v) {
  auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), *v);
  return ec == std::errc() && p == s.data() + s.size();
}

/// What `orchestrator run` was asked, kept in DIR/run.json so that `resume` repeats it.
struct Invocation {
  fs::path config;
  std::optional<uint64_t> seed;
  std::optional<int> trials;
  std::optional<int> domain;
  bool in_process{false}, figures{true}, quiet{false}, record{true}, force{false};
  bool watch_plugins{false}, control{true};  // docs/control.md
  bool paused{false};                        // run --paused (not repeated by resume)
  int checkpoint_every{0};
  fs::path out_dir;
  fs::path secure_dir;     // DDS-Security material ("" = the config's transport.security)
  std::string checkpoint;  // resume only
  std::map<std::string, std::string> cpus;  // --cpus NAME=LIST: overrides the config's placement
};

nlohmann::json ToJson(const Invocation& v) {
  nlohmann::json j = {{"config", v.config.string()},
                      {"in_process", v.in_process},
                      {"figures", v.figures},
                      {"checkpoint_every", v.checkpoint_every},
                      {"record", v.record}};
  if (v.seed) j["seed"] = *v.seed;
  if (v.trials) j["trials"] = *v.trials;
  if (!v.secure_dir.empty()) j["secure"] = v.secure_dir.string();
  if (v.domain) j["domain"] = *v.domain;
  if (!v.cpus.empty()) j["cpus"] = v.cpus;
  return j;
}

// What a run writes into its directory (docs/run_outputs.md): --force removes these, and only
// these, so that nothing of an earlier run survives next to the new one.
bool IsRunOutput(const fs::path& entry) {
  const std::string name = entry.filename().string();
  static const char* const kNames[] = {"run.json",   "summary.json", "trials.csv",   "cycles.csv",
                                       "spikes.bin", "tracking.csv", "checkpoints",  "figures",
                                       "plot.log",   "plot.err.log", "weights.json", "recording"};
  for (const char* n : kNames)
    if (name == n) return true;
  const auto ends_with = [&](const char* tail) {
    const std::string t = tail;
    return name.size() >= t.size() && name.compare(name.size() - t.size(), t.size(), t) == 0;
  };
  return ends_with(".log") || (name.rfind("weights_", 0) == 0 && ends_with(".bin")) ||
         ends_with(".mcap");
}

// Locks `dir` for this process (flock on DIR/.lock, held until exit; the kernel releases it
// when the process ends, however it ends). Returns an error message, or "" on success.
std::string LockRunDirectory(const fs::path& dir) {
  const fs::path lock = dir / ".lock";
  const int fd = ::open(lock.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd < 0) return lock.string() + ": cannot create the lock file (" + std::strerror(errno) + ")";
  if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
    const int err = errno;
    ::close(fd);
    if (err == EWOULDBLOCK)
      return dir.string() + ": another run is writing into this directory (" + lock.string() +
             " is locked); wait for it or choose another --out";
    return lock.string() + ": cannot lock (" + std::strerror(err) + ")";
  }
  return "";  // fd stays open (and the lock held) until the process exits
}

// Claims the run directory before anything is written (issue 11, defect 2). `explicit_dir`: the
// user named it with --out. Without --out, concurrent runs of one config and seed must not share
// a directory: the first free one of DIR, DIR-2, DIR-3, ... is taken (an empty unlocked DIR is
// free). With --out, a locked DIR is refused, and a non-empty one unless `force`, which removes
// what an earlier run wrote. On success `dir` is the directory, locked; else an error message.
std::string ClaimRunDirectory(fs::path* dir, bool explicit_dir, bool force) {
  const fs::path base = *dir;
  for (int attempt = 1; attempt <= 1000; ++attempt) {
    fs::path candidate = base;
    if (attempt > 1) candidate += "-" + std::to_string(attempt);
    std::error_code ec;
    fs::create_directories(candidate, ec);
    if (ec || !fs::is_directory(candidate))
      return candidate.string() + ": cannot create the run directory" +
             (ec ? " (" + ec.message() + ")" : " (a file of that name exists)");
    const std::string lock_error = LockRunDirectory(candidate);
    if (!lock_error.empty()) {
      if (explicit_dir) return lock_error;
      continue;  // another run holds it: try the next name
    }
    std::vector<fs::path> earlier;
    for (const auto& e : fs::directory_iterator(candidate, ec))
      if (e.path().filename() != ".lock") earlier.push_back(e.path());
    if (ec) return candidate.string() + ": cannot list (" + ec.message() + ")";
    if (earlier.empty()) {
      *dir = candidate;
      return "";
    }
    if (!explicit_dir && !force) continue;  // an earlier run's directory: keep it, take the next
    if (!force) {
      std::string names;
      for (std::size_t i = 0; i < earlier.size() && i < 4; ++i)
        names += (i ? ", " : "") + earlier[i].filename().string();
      if (earlier.size() > 4) names += ", ...";
      return candidate.string() + ": not empty (" + names +
             "); give --force to replace the earlier run, or another --out";
    }
    for (const fs::path& p : earlier) {
      if (!IsRunOutput(p)) continue;  // not ours: left alone
      fs::remove_all(p, ec);
      if (ec) return p.string() + ": cannot remove (" + ec.message() + ")";
    }
    *dir = candidate;
    return "";
  }
  return base.string() + ": no free run directory among " + base.string() + "-2 ... -1000";
}

// The CPU placement of the run (docs/transport.md "CPU placement"): --cpus over the config's
// placement section, checked against the CPUs this process may use; then the orchestrator's own
// (this thread, before any other thread of the run exists, so that all inherit it). Returns an
// error message or "".
std::string ApplyPlacement(const Invocation& inv, vorloop::orchestrator::ExperimentConfig* config) {
  namespace vt = vorloop::transport;
  for (const auto& [name, text] : inv.cpus) {
    std::vector<int> cpus;
    if (const std::string e = vt::ParseCpuList(text, &cpus); !e.empty())
      return "--cpus " + name + "=" + text + ": " + e;
    if (name == "orchestrator") {
      config->orchestrator_cpus = cpus;
      continue;
    }
    auto it = std::find_if(config->participants.begin(), config->participants.end(),
                           [&](const auto& p) { return p.name == name; });
    if (it == config->participants.end())
      return "--cpus " + name + "=" + text +
             ": names no participant (expected orchestrator or a participant of " +
             config->file.string() + ")";
    it->cpus = cpus;
  }
  const std::vector<int> allowed = vt::AllowedCpus();
  for (auto& p : config->participants) {
    if (p.cpus.empty()) continue;
    if (p.launcher != "local") {
      // --in-process (or a --cpus for a remote participant): nothing of ours runs there.
      std::cerr << "orchestrator: placement of '" << p.name << "' ignored: launcher " << p.launcher
                << "\n";
      p.cpus.clear();
      continue;
    }
    if (const std::string e = vt::CheckCpusAllowed(p.cpus, allowed); !e.empty())
      return p.where + ": placement of '" + p.name + "': " + e;
  }
  if (config->orchestrator_cpus.empty()) return "";
  if (const std::string e = vt::CheckCpusAllowed(config->orchestrator_cpus, allowed); !e.empty())
    return "placement of the orchestrator: " + e;
  return vt::PinCallingThread(config->orchestrator_cpus);
}

int Run(const Invocation& inv, bool resume) {
  const fs::path exe = fs::canonical("/proc/self/exe");
  const fs::path bin_dir = exe.parent_path();
  vorloop::orchestrator::ExperimentConfig config;
  try {
    config = vorloop::orchestrator::LoadExperimentConfig(inv.config, bin_dir.parent_path() / "lib");
  } catch (const vorloop::ConfigError& e) {
    std::cerr << "error: " << e.what() << "\n";
    return 2;
  }
  if (inv.seed) config.seed = *inv.seed;
  if (inv.trials) config.trials = *inv.trials;
  if (inv.in_process)
    for (auto& p : config.participants) p.launcher = p.link = "in-process";
  if (!inv.figures) config.draw_figures = false;
  if (!inv.secure_dir.empty()) {
    if (!fs::is_directory(inv.secure_dir)) {
      std::cerr << "error: --secure " << inv.secure_dir.string()
                << ": not a directory (make it with scripts/make_security.sh DIR)\n";
      return 2;
    }
    config.dds_security_dir = fs::absolute(inv.secure_dir);
  }
  // The domain is fixed here so that the start-up line can name it (tools join it).
  if (inv.domain) config.domain_id = *inv.domain;
  const bool any_dds = std::any_of(config.participants.begin(), config.participants.end(),
                                   [](const auto& p) { return p.link == "dds"; });
  for (const auto& p : config.participants) {
    if (p.launcher == "attach" && config.domain_id < 0) {
      std::cerr << "error: " << p.where << ": participant '" << p.name
                << "' (launcher attach): the servers wait on the DDS domain they were started "
                   "with; name it with transport.domain_id or --domain\n";
      return 2;
    }
  }
  if (any_dds && config.domain_id < 0) config.domain_id = vorloop::transport::DomainIdFromPid();
  if (const std::string error = ApplyPlacement(inv, &config); !error.empty()) {
    std::cerr << "error: " << error << "\n";
    return 2;
  }
  fs::path out_dir = inv.out_dir;
  const bool explicit_dir = !out_dir.empty();
  if (out_dir.empty())
    out_dir = fs::path("runs") / (config.name + "-seed" + std::to_string(config.seed));
  out_dir = fs::absolute(out_dir);
  const std::string claim_error =
      resume ? LockRunDirectory(out_dir) : ClaimRunDirectory(&out_dir, explicit_dir, inv.force);
  if (!claim_error.empty()) {
    std::cerr << "error: " << claim_error << "\n";
    return 2;
  }

  vorloop::orchestrator::RunOptions options;
  options.out_dir = out_dir;
  options.bin_dir = bin_dir;
  options.plot_tool = fs::path(VL_SOURCE_DIR) / "tools" / "plot_run.py";
  options.progress = !inv.quiet;
  options.checkpoint_every = inv.checkpoint_every;
  options.stop_signal = &g_stop_signal;
  options.record = inv.record;
  options.command_line = g_command_line;
  options.git_revision = vorloop::orchestrator::recording::GitRevision(VL_SOURCE_DIR);
  options.control_topic = inv.control;
  options.start_paused = inv.paused;
  options.watch_plugins = inv.watch_plugins;
  if (resume) {
    options.resume_from =
        inv.checkpoint.empty()
            ? vorloop::orchestrator::LatestCheckpoint(options.out_dir / "checkpoints")
            : inv.checkpoint;
    if (options.resume_from.empty()) {
      std::cerr << "error: " << (options.out_dir / "checkpoints").string()
                << ": no checkpoint to resume from (run with --checkpoint-every N)\n";
      return 2;
    }
  } else {
    try {
      vorloop::WriteFileChecked(options.out_dir / "run.json", ToJson(inv).dump(2) + "\n");
    } catch (const vorloop::WriteError& e) {
      std::cerr << "error: " << e.what() << "\n";
      return 1;
    }
  }
  std::cerr << "orchestrator: " << config.name << ", seed " << config.seed << ", " << config.trials
            << " trials, participants";
  for (const auto& p : config.participants) {
    std::cerr << " " << p.name << " (" << p.launcher;
    if (!p.cpus.empty()) std::cerr << ", cpus " << vorloop::transport::FormatCpuList(p.cpus);
    std::cerr << ")";
  }
  if (!config.orchestrator_cpus.empty())
    std::cerr << ", orchestrator on cpus "
              << vorloop::transport::FormatCpuList(config.orchestrator_cpus);
  if (any_dds)
    std::cerr << ", DDS domain " << config.domain_id << " profile " << config.dds_profile;
  std::cerr << ", output " << options.out_dir.string() << "\n";
  InstallStopHandlers();
  vorloop::orchestrator::RunOutcome outcome;
  vorloop::orchestrator::TeardownWatchdog teardown_watchdog;
  options.teardown_watchdog = &teardown_watchdog;
  try {
    outcome = vorloop::orchestrator::RunExperiment(config, options, std::cerr);
  } catch (const std::exception& e) {  // e.g. the run directory cannot be created
    std::cerr << "orchestrator: " << e.what() << "\n";
    return 1;
  }
  teardown_watchdog.Disarm();  // RunExperiment's teardown has finished
  std::cerr << "orchestrator: "
            << (outcome.completed     ? "completed"
                : outcome.stopped     ? "stopped"
                : outcome.signal != 0 ? "INTERRUPTED"
                                      : "ABORTED")
            << "; results in " << options.out_dir.string() << " (summary.json, trials.csv"
            << (config.draw_figures ? ", figures/" : "") << ")\n";
  return vorloop::orchestrator::ExitCode(outcome);
}

/// orchestrator inspect|export|recover REC ... (docs/recording.md); -1 if args are not one.
int RecordingTool(const std::vector<std::string>& args) {
  const std::string& cmd = args[0];
  if (cmd != "inspect" && cmd != "export" && cmd != "recover") return -1;
  const fs::path rec = args[1];
  bool json = false;
  std::string topic;
  fs::path out;
  for (std::size_t i = 2; i < args.size(); ++i) {
    if (cmd == "inspect" && args[i] == "--json") {
      json = true;
    } else if (cmd == "export" && args[i] == "--csv") {  // the only format
    } else if (cmd == "export" && args[i] == "--topic" && i + 1 < args.size()) {
      topic = args[++i];
    } else if (cmd == "recover" && args[i] == "--out" && i + 1 < args.size()) {
      out = args[++i];
    } else {
      std::cerr << "error: " << cmd << ": unknown argument '" << args[i] << "'\n" << kUsage;
      return 2;
    }
  }
  namespace rec_tools = vorloop::orchestrator::recording;
  if (cmd == "inspect") return rec_tools::InspectMain(rec, json, std::cout, std::cerr);
  if (cmd == "recover") return rec_tools::RecoverMain(rec, out, std::cout, std::cerr);
  if (topic.empty()) {
    std::cerr << "error: export needs --topic T (see orchestrator inspect " << rec.string()
              << ")\n";
    return 2;
  }
  return rec_tools::ExportMain(rec, topic, std::cout, std::cerr);
}

int Replay(const std::vector<std::string>& args) {
  vorloop::orchestrator::ReplayArgs a;
  vorloop::orchestrator::PublishArgs pub;
  a.recording = pub.recording = args[1];
  pub.profiles_xml = fs::path(VL_SOURCE_DIR) / "configs" / "dds" / "vorloop_profiles.xml";
  bool publish = false, rate_given = false;
  std::vector<std::string> replay_only, publish_only;  // options given, for conflicts
  for (std::size_t i = 2; i < args.size(); ++i) {
    const std::string& k = args[i];
    const bool has = i + 1 < args.size();
    if (k == "--publish") {
      publish = true;
    } else if (k == "--as" && has) {
      a.as = args[++i];
      replay_only.push_back(k);
    } else if (k == "--out" && has) {
      a.out_dir = args[++i];
      replay_only.push_back(k);
    } else if (k == "--config" && has) {
      a.config = fs::absolute(args[++i]);
      replay_only.push_back(k);
    } else if ((k == "--from" || k == "--to") && has) {
      int64_t v = 0;
      if (!ParseNumber(args[++i], &v) || v < 0) {
        std::cerr << "error: " << k << " needs a window index >= 0\n";
        return 2;
      }
      (k == "--from" ? a.from : a.to) = v;
      (k == "--from" ? pub.from : pub.to) = v;
    } else if (k == "--rate" && has) {
      double r = -1;
      try {
        r = std::stod(args[++i]);
      } catch (const std::exception&) {
        r = -1;
      }
      if (!(r >= 0)) {
        std::cerr << "error: --rate needs a factor of real time >= 0 (0: as fast as possible)\n";
        return 2;
      }
      a.rate = pub.rate = r;
      rate_given = true;
    } else if (k == "--topic" && has) {
      a.topics.push_back(args[++i]);
      pub.topics.push_back(a.topics.back());
    } else if (k == "--domain" && has) {
      if (!ParseNumber(args[++i], &pub.domain_id) || pub.domain_id < 0 || pub.domain_id > 232) {
        std::cerr << "error: --domain needs a DDS domain id 0..232\n";
        return 2;
      }
      publish_only.push_back(k);
    } else if (k == "--profile" && has) {
      pub.participant_profile = args[++i];
      publish_only.push_back(k);
    } else if (k == "--profiles" && has) {
      pub.profiles_xml = fs::absolute(args[++i]);
      publish_only.push_back(k);
    } else if (k == "--wait-ms" && has) {
      if (!ParseNumber(args[++i], &pub.wait_ms) || pub.wait_ms < 0) {
        std::cerr << "error: --wait-ms needs a number of milliseconds >= 0\n";
        return 2;
      }
      publish_only.push_back(k);
    } else if (k == "--plugin-path" && has) {
      a.plugin_paths.push_back(fs::absolute(args[++i]));
      if (!fs::is_directory(a.plugin_paths.back())) {
        std::cerr << "error: --plugin-path " << a.plugin_paths.back().string()
                  << ": not a directory\n";
        return 2;
      }
      replay_only.push_back(k);
    } else if (k == "--in-process") {
      a.in_process = true;
      replay_only.push_back(k);
    } else if (k == "--quiet") {
      a.quiet = pub.quiet = true;
    } else {
      std::cerr << "error: replay: unknown argument '" << k << "'\n" << kUsage;
      return 2;
    }
  }
  if (publish) {
    if (!replay_only.empty()) {
      std::cerr << "error: replay --publish: " << replay_only.front()
                << " is an option of replay --as (a publisher runs no participant)\n";
      return 2;
    }
    if (!fs::is_regular_file(pub.profiles_xml)) {
      std::cerr << "error: --profiles " << pub.profiles_xml.string() << ": no such file\n";
      return 2;
    }
    return vorloop::orchestrator::PublishMain(pub, std::cerr);
  }
  if (!publish_only.empty()) {
    std::cerr << "error: replay: " << publish_only.front() << " is an option of replay --publish\n";
    return 2;
  }
  if (a.as.empty()) {
    std::cerr << "error: replay needs --as body|brain|tfs or --publish\n";
    return 2;
  }
  if (rate_given && !(a.rate > 0)) {
    std::cerr << "error: replay --as: --rate needs a positive factor of real time\n";
    return 2;
  }
  const fs::path bin_dir = fs::canonical("/proc/self/exe").parent_path();
  return vorloop::orchestrator::ReplayMain(
      a, bin_dir, fs::path(VL_SOURCE_DIR) / "tools" / "plot_run.py", std::cerr);
}

int Resume(const std::vector<std::string>& args) {
  Invocation inv;
  inv.out_dir = args[1];
  for (std::size_t i = 2; i < args.size(); ++i) {
    if (args[i] == "--checkpoint" && i + 1 < args.size()) {
      inv.checkpoint = args[++i];
    } else if (args[i] == "--quiet") {
      inv.quiet = true;
    } else {
      std::cerr << "error: unknown argument '" << args[i] << "'\n" << kUsage;
      return 2;
    }
  }
  const fs::path run_json = inv.out_dir / "run.json";
  std::ifstream is(run_json);
  if (!is) {
    std::cerr << "error: " << run_json.string() << ": missing (not a run directory)\n";
    return 2;
  }
  try {
    const auto j = nlohmann::json::parse(is);
    inv.config = j.at("config").get<std::string>();
    if (j.contains("seed")) inv.seed = j["seed"].get<uint64_t>();
    if (j.contains("trials")) inv.trials = j["trials"].get<int>();
    if (j.contains("secure")) inv.secure_dir = j["secure"].get<std::string>();
    if (j.contains("domain")) inv.domain = j["domain"].get<int>();
    if (j.contains("cpus")) inv.cpus = j["cpus"].get<std::map<std::string, std::string>>();
    inv.in_process = j.at("in_process").get<bool>();
    inv.figures = j.at("figures").get<bool>();
    inv.checkpoint_every = j.at("checkpoint_every").get<int>();
    inv.record = j.value("record", true);
  } catch (const std::exception& e) {
    std::cerr << "error: " << run_json.string() << ": " << e.what() << "\n";
    return 2;
  }
  return Run(inv, true);
}

}  // namespace

int main(int argc, char** argv) {
  vorloop::KeepFreedMemory();
  const std::vector<std::string> args(argv + 1, argv + argc);
  for (int i = 0; i < argc; ++i) {
    if (i > 0) g_command_line.push_back(' ');
    g_command_line.append(argv[i]);
  }
  if (args.size() == 1 && args[0] == "--version") {
    std::cout << VL_SOFTWARE_VERSION << "\n";
    return 0;
  }
  if (args.size() == 1 && (args[0] == "--help" || args[0] == "-h")) {
    std::cout << kUsage;
    return 0;
  }
  if (args.size() >= 2 && args[0] == "resume") return Resume(args);
  if (args.size() >= 2 && args[0] == "replay") return Replay(args);
  if (args.size() >= 2)
    if (const int rc = RecordingTool(args); rc >= 0) return rc;
  if (!args.empty() && vorloop::orchestrator::IsControlCommand(args[0]))
    return vorloop::orchestrator::ControlMain(args);
  if (args.size() < 2 || args[0] != "run") {
    std::cerr << kUsage << vorloop::orchestrator::ControlUsage();
    return 2;
  }
  Invocation inv;
  inv.config = fs::absolute(args[1]);
  for (std::size_t i = 2; i < args.size(); ++i) {
    const std::string& a = args[i];
    auto value = [&](const char* what) -> const std::string* {
      if (i + 1 >= args.size()) {
        std::cerr << "error: " << a << " needs " << what << "\n" << kUsage;
        return nullptr;
      }
      return &args[++i];
    };
    if (a == "--out") {
      const std::string* v = value("a directory");
      if (!v) return 2;
      if (v->empty()) {
        std::cerr << "error: --out needs a non-empty directory\n";
        return 2;
      }
      inv.out_dir = *v;
    } else if (a == "--seed") {
      const std::string* v = value("a non-negative integer");
      if (!v) return 2;
      uint64_t s = 0;
      if (!ParseNumber(*v, &s)) {
        std::cerr << "error: --seed needs a non-negative integer\n";
        return 2;
      }
      inv.seed = s;
    } else if (a == "--trials") {
      const std::string* v = value("a positive integer");
      if (!v) return 2;
      int t = 0;
      if (!ParseNumber(*v, &t) || t < 1 || t > 100000) {
        // 100000: the limit of experiment.trials (experiment_config.cpp), which --trials replaces
        std::cerr << "error: --trials '" << *v << "': expected an integer in [1, 100000]\n";
        return 2;
      }
      inv.trials = t;
    } else if (a == "--checkpoint-every") {
      const std::string* v = value("a positive number of trials");
      if (!v) return 2;
      int t = 0;
      if (!ParseNumber(*v, &t) || t < 1) {
        std::cerr << "error: --checkpoint-every needs a positive number of trials\n";
        return 2;
      }
      inv.checkpoint_every = t;
    } else if (a == "--secure") {
      const std::string* v = value("a directory made by scripts/make_security.sh");
      if (!v) return 2;
      if (v->empty()) {
        std::cerr << "error: --secure needs a non-empty directory\n";
        return 2;
      }
      inv.secure_dir = fs::absolute(*v);
    } else if (a == "--domain") {
      const std::string* v = value("a DDS domain id 0..232");
      if (!v) return 2;
      int d = 0;
      if (!ParseNumber(*v, &d) || d < 0 || d > 232) {
        std::cerr << "error: --domain needs a DDS domain id 0..232 (ROS 2 advises <= 101), got '"
                  << *v << "'\n";
        return 2;
      }
      inv.domain = d;
    } else if (a == "--in-process") {
      inv.in_process = true;
    } else if (a == "--no-record") {
      inv.record = false;
    } else if (a == "--no-figures") {
      inv.figures = false;
    } else if (a == "--quiet") {
      inv.quiet = true;
    } else if (a == "--watch-plugins") {
      inv.watch_plugins = true;
    } else if (a == "--no-control") {
      inv.control = false;
    } else if (a == "--paused") {
      inv.paused = true;
    } else if (a == "--force") {
      inv.force = true;
    } else if (a == "--cpus") {
      const std::string* v = value("NAME=LIST, e.g. brain=1");
      if (!v) return 2;
      const std::size_t eq = v->find('=');
      if (eq == std::string::npos || eq == 0) {
        std::cerr << "error: --cpus '" << *v
                  << "': expected NAME=LIST (orchestrator or a participant's name, a CPU list "
                     "such as 1, 0,2 or 0-3)\n";
        return 2;
      }
      inv.cpus[v->substr(0, eq)] = v->substr(eq + 1);
    } else {
      std::cerr << "error: unknown argument '" << a << "'\n" << kUsage;
      return 2;
    }
  }
  if (inv.paused && !inv.control) {
    std::cerr << "error: --paused needs the control topic (nothing could resume the run with "
                 "--no-control)\n";
    return 2;
  }
  return Run(inv, false);
}
