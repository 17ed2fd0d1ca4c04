// The requester's subcommands of the orchestrator binary: ps, control, swap (docs/control.md).
#include "orchestrator/control_cli.h"

#include <charconv>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <sstream>

#include "orchestrator/control.h"

namespace vorloop::orchestrator {

namespace {

namespace fs = std::filesystem;

constexpr const char* kControlUsage =
    "       orchestrator ps [--listen MS]\n"
    "       orchestrator control RUN pause|resume|stop|step N [--timeout MS]\n"
    "       orchestrator swap RUN --tf NAME --plugin PATH [--params YAML] [--timeout MS]\n"
    "  ps       Lists the runs announced on the control domain ($VORLOOP_CONTROL_DOMAIN, default\n"
    "           0): run id, name, status, window, host, pid, directory.\n"
    "  control  pause holds RUN before its next window; resume continues; step N runs N windows\n"
    "           and pauses again; stop ends the run cleanly (summary status \"stopped\").\n"
    "  swap     Replaces the plugin of transfer function NAME by PATH (a path on the run's host)\n"
    "           between two windows, keeping its state; refused with the reason if PATH is\n"
    "           not a working plugin with the same ports. RUN: run id, run name or run directory.\n"
    "  Options of all three: --profiles XML (Fast DDS profiles, default configs/dds/\n"
    "           vorloop_profiles.xml), --participant-profile shm|udp_loopback (default shm).\n";

struct Common {
  ControlTransport transport;
  std::chrono::milliseconds timeout{std::chrono::milliseconds(5000)};
  std::chrono::milliseconds listen{std::chrono::milliseconds(1500)};
};

bool ParseMs(const std::string& s, std::chrono::milliseconds* out) {
  int64_t v = 0;
  auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc() || p != s.data() + s.size() || v < 1) return false;
  *out = std::chrono::milliseconds(v);
  return true;
}

/// Takes the options every control subcommand has out of `args`; false (message printed) on a
/// bad one.
bool TakeCommon(std::vector<std::string>* args, Common* c) {
  fs::path profiles = fs::path(VL_SOURCE_DIR) / "configs" / "dds" / "vorloop_profiles.xml";
  std::string participant = "shm";
  std::vector<std::string> rest;
  for (std::size_t i = 0; i < args->size(); ++i) {
    const std::string& a = (*args)[i];
    const bool has_value = i + 1 < args->size();
    if ((a == "--profiles" || a == "--participant-profile" || a == "--timeout" ||
         a == "--listen") &&
        !has_value) {
      std::cerr << "error: " << a << " needs a value\n";
      return false;
    }
    if (a == "--profiles") {
      profiles = (*args)[++i];
    } else if (a == "--participant-profile") {
      participant = (*args)[++i];
    } else if (a == "--timeout" || a == "--listen") {
      if (!ParseMs((*args)[++i], a == "--timeout" ? &c->timeout : &c->listen)) {
        std::cerr << "error: " << a << " needs a positive number of milliseconds, got '"
                  << (*args)[i] << "'\n";
        return false;
      }
    } else {
      rest.push_back(a);
    }
  }
  if (!fs::is_regular_file(profiles)) {
    std::cerr << "error: --profiles: " << profiles.string() << " does not exist\n";
    return false;
  }
  try {
    c->transport = DefaultControlTransport(profiles, participant);
  } catch (const std::exception& e) {
    std::cerr << "error: " << e.what() << "\n";
    return false;
  }
  *args = std::move(rest);
  return true;
}

/// A run directory given as RUN is sent as its absolute path (what the run announces).
std::string RunArgument(const std::string& run) {
  std::error_code ec;
  if (fs::is_directory(run, ec)) return fs::absolute(run).lexically_normal().string();
  return run;
}

int Report(const ControlCommand& cmd, const ControlResult& r, std::chrono::milliseconds timeout) {
  if (!r.answered) {
    std::cerr << "error: no run '" << cmd.run << "' answered " << cmd.command << " within "
              << timeout.count() << " ms (see `orchestrator ps`)\n";
    return 3;
  }
  std::cout << cmd.command << " " << (r.ok ? "done" : "REFUSED") << " at window " << r.window
            << " (run " << r.run_id << ", now " << r.status << ", reply after " << std::fixed
            << std::setprecision(1) << r.reply_ms << " ms)"
            << (r.detail.empty() ? "" : ": " + r.detail) << "\n";
  return r.ok ? 0 : 1;
}

int Ps(std::vector<std::string> args) {
  Common c;
  if (!TakeCommon(&args, &c)) return 2;
  if (args.size() != 1) {
    std::cerr << "error: unexpected argument '" << args[1] << "'\n" << kControlUsage;
    return 2;
  }
  const std::vector<RunInfo> runs = ListRuns(c.transport, c.listen);
  std::cout << std::left << std::setw(21) << "RUN_ID" << std::setw(28) << "NAME" << std::setw(10)
            << "STATUS" << std::setw(16) << "WINDOW" << std::setw(16) << "HOST" << std::setw(9)
            << "PID"
            << "DIR\n";
  for (const RunInfo& r : runs)
    std::cout << std::left << std::setw(21) << r.run_id << std::setw(28) << r.run_name
              << std::setw(10) << r.status << std::setw(16)
              << (std::to_string(r.window) + "/" + std::to_string(r.windows)) << std::setw(16)
              << r.host << std::setw(9) << r.pid << r.run_dir << "\n";
  return 0;
}

int Control(std::vector<std::string> args) {
  Common c;
  if (!TakeCommon(&args, &c)) return 2;
  ControlCommand cmd;
  if (args.size() < 3) {
    std::cerr << kControlUsage;
    return 2;
  }
  cmd.run = RunArgument(args[1]);
  cmd.command = args[2];
  std::size_t expected = 3;
  if (cmd.command == "step") {
    uint64_t n = 0;
    const std::string v = args.size() > 3 ? args[3] : "";
    auto [p, ec] = std::from_chars(v.data(), v.data() + v.size(), n);
    if (v.empty() || ec != std::errc() || p != v.data() + v.size() || n < 1) {
      std::cerr << "error: step needs a positive number of windows, got '" << v << "'\n";
      return 2;
    }
    cmd.steps = n;
    expected = 4;
  } else if (cmd.command != "pause" && cmd.command != "resume" && cmd.command != "stop") {
    std::cerr << "error: unknown control command '" << cmd.command
              << "' (expected pause, resume, step N or stop)\n";
    return 2;
  }
  if (args.size() != expected) {
    std::cerr << "error: unexpected argument '" << args[expected] << "'\n";
    return 2;
  }
  return Report(cmd, SendControl(c.transport, cmd, c.timeout), c.timeout);
}

int Swap(std::vector<std::string> args) {
  Common c;
  if (!TakeCommon(&args, &c)) return 2;
  if (args.size() < 2) {
    std::cerr << kControlUsage;
    return 2;
  }
  ControlCommand cmd;
  cmd.run = RunArgument(args[1]);
  cmd.command = "swap";
  for (std::size_t i = 2; i < args.size(); ++i) {
    const std::string& a = args[i];
    if ((a == "--tf" || a == "--plugin" || a == "--params") && i + 1 >= args.size()) {
      std::cerr << "error: " << a << " needs a value\n";
      return 2;
    }
    if (a == "--tf") {
      cmd.tf = args[++i];
    } else if (a == "--plugin") {
      cmd.plugin = fs::absolute(args[++i]).lexically_normal().string();
    } else if (a == "--params") {
      cmd.params_yaml = args[++i];
    } else {
      std::cerr << "error: unknown argument '" << a << "'\n" << kControlUsage;
      return 2;
    }
  }
  if (cmd.tf.empty() || cmd.plugin.empty()) {
    std::cerr << "error: swap needs --tf NAME and --plugin PATH\n";
    return 2;
  }
  return Report(cmd, SendControl(c.transport, cmd, c.timeout), c.timeout);
}

}  // namespace

const char* ControlUsage() { return kControlUsage; }

bool IsControlCommand(const std::string& arg) {
  return arg == "ps" || arg == "control" || arg == "swap";
}

int ControlMain(const std::vector<std::string>& args) {
  try {
    if (args[0] == "ps") return Ps(args);
    if (args[0] == "control") return Control(args);
    return Swap(args);
  } catch (const std::exception& e) {
    std::cerr << "error: " << e.what() << "\n";
    return 1;
  }
}

}  // namespace vorloop::orchestrator
