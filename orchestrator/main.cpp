// orchestrator: runs an experiment (three processes over Fast DDS by default) and writes its
// results; resumes a run from a checkpoint.
#include <charconv>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/config.h"
#include "orchestrator/checkpoint.h"
#include "orchestrator/closed_loop.h"
#include "orchestrator/control_cli.h"
#include "orchestrator/experiment_config.h"
#include "transfer_functions/host/plugin_host.h"
#include "vorloop/version.h"

namespace {

namespace fs = std::filesystem;

constexpr const char* kUsage =
    "usage: orchestrator run CONFIG [--out DIR] [--seed N] [--trials N] [--in-process]\n"
    "                           [--checkpoint-every N] [--no-figures] [--quiet]\n"
    "                           [--watch-plugins] [--no-control]\n"
    "       orchestrator resume DIR [--checkpoint trial-K] [--quiet]\n"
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
    "          --watch-plugins     swap in a TF's .so when it is rebuilt (docs/control.md)\n"
    "          --no-control        do not announce the run nor take control requests\n"
    "  resume  Continues the run in DIR from its newest checkpoint (or --checkpoint trial-K) with\n"
    "          the same config, seed and options, into the same directory, and finishes it.\n";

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
  bool in_process{false}, figures{true}, quiet{false};
  bool watch_plugins{false}, control{true};  // docs/control.md
  int checkpoint_every{0};
  fs::path out_dir;
  std::string checkpoint;  // resume only
};

nlohmann::json ToJson(const Invocation& v) {
  nlohmann::json j = {{"config", v.config.string()},
                      {"in_process", v.in_process},
                      {"figures", v.figures},
                      {"checkpoint_every", v.checkpoint_every}};
  if (v.seed) j["seed"] = *v.seed;
  if (v.trials) j["trials"] = *v.trials;
  return j;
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
  fs::path out_dir = inv.out_dir;
  if (out_dir.empty())
    out_dir = fs::path("runs") / (config.name + "-seed" + std::to_string(config.seed));

  vorloop::orchestrator::RunOptions options;
  options.out_dir = fs::absolute(out_dir);
  options.bin_dir = bin_dir;
  options.plot_tool = fs::path(VL_SOURCE_DIR) / "tools" / "plot_run.py";
  options.progress = !inv.quiet;
  options.checkpoint_every = inv.checkpoint_every;
  options.control_topic = inv.control;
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
    std::error_code ec;
    fs::create_directories(options.out_dir, ec);
    std::ofstream os(options.out_dir / "run.json");
    os << ToJson(inv).dump(2) << "\n";
    if (!os) {
      std::cerr << "error: " << (options.out_dir / "run.json").string() << ": cannot write\n";
      return 1;
    }
  }
  std::cerr << "orchestrator: " << config.name << ", seed " << config.seed << ", " << config.trials
            << " trials, participants";
  for (const auto& p : config.participants) std::cerr << " " << p.name << " (" << p.launcher << ")";
  std::cerr << ", output " << options.out_dir.string() << "\n";
  vorloop::orchestrator::RunOutcome outcome;
  try {
    outcome = vorloop::orchestrator::RunExperiment(config, options, std::cerr);
  } catch (const std::exception& e) {  // e.g. the run directory cannot be created
    std::cerr << "orchestrator: " << e.what() << "\n";
    return 1;
  }
  std::cerr << "orchestrator: "
            << (outcome.completed ? "completed"
                : outcome.stopped ? "stopped"
                                  : "ABORTED")
            << "; results in " << options.out_dir.string()
            << " (summary.json, trials.csv, figures/)\n";
  return outcome.completed || outcome.stopped ? 0 : 1;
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
    inv.in_process = j.at("in_process").get<bool>();
    inv.figures = j.at("figures").get<bool>();
    inv.checkpoint_every = j.at("checkpoint_every").get<int>();
  } catch (const std::exception& e) {
    std::cerr << "error: " << run_json.string() << ": " << e.what() << "\n";
    return 2;
  }
  return Run(inv, true);
}

}  // namespace

int main(int argc, char** argv) {
  const std::vector<std::string> args(argv + 1, argv + argc);
  if (args.size() == 1 && args[0] == "--version") {
    std::cout << VL_SOFTWARE_VERSION << "\n";
    return 0;
  }
  if (args.size() >= 2 && args[0] == "resume") return Resume(args);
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
      if (!ParseNumber(*v, &t) || t < 1) {
        std::cerr << "error: --trials needs a positive integer\n";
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
    } else if (a == "--in-process") {
      inv.in_process = true;
    } else if (a == "--no-figures") {
      inv.figures = false;
    } else if (a == "--quiet") {
      inv.quiet = true;
    } else if (a == "--watch-plugins") {
      inv.watch_plugins = true;
    } else if (a == "--no-control") {
      inv.control = false;
    } else {
      std::cerr << "error: unknown argument '" << a << "'\n" << kUsage;
      return 2;
    }
  }
  return Run(inv, false);
}
