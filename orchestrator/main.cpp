// orchestrator: runs an experiment (three processes over Fast DDS by default) and writes its
// results.
#include <charconv>
#include <filesystem>
#include <iostream>
#include <optional>
#include <string>
#include <vector>

#include "common/config.h"
#include "orchestrator/closed_loop.h"
#include "orchestrator/experiment_config.h"
#include "transfer_functions/host/plugin_host.h"

namespace {

namespace fs = std::filesystem;

constexpr const char* kUsage =
    "usage: orchestrator run CONFIG [--out DIR] [--seed N] [--trials N] [--in-process]\n"
    "                           [--no-figures] [--quiet]\n"
    "  Runs the experiment CONFIG (e.g. configs/experiments/rvor.yaml): starts brain_server and\n"
    "  body_server, advances them in 10 ms windows, evaluates the TF plugins at every barrier and\n"
    "  writes DIR (default runs/<name>-seed<N>): summary.json, trials.csv, cycles.csv, "
    "spikes.bin,\n"
    "  final weights, server logs and figures/ (docs/run_outputs.md).\n"
    "  --in-process  run brain and body inside this process (no DDS), for debugging\n";

template <class T>
bool ParseNumber(const std::string& s, T* v) {
  auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), *v);
  return ec == std::errc() && p == s.data() + s.size();
}

}  // namespace

int main(int argc, char** argv) {
  const std::vector<std::string> args(argv + 1, argv + argc);
  if (args.size() < 2 || args[0] != "run") {
    std::cerr << kUsage;
    return 2;
  }
  const fs::path exe = fs::canonical("/proc/self/exe");
  const fs::path bin_dir = exe.parent_path();
  fs::path out_dir;
  std::optional<uint64_t> seed;
  std::optional<int> trials;
  bool in_process = false, figures = true, quiet = false;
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
      out_dir = *v;
    } else if (a == "--seed") {
      const std::string* v = value("a non-negative integer");
      if (!v) return 2;
      uint64_t s = 0;
      if (!ParseNumber(*v, &s)) {
        std::cerr << "error: --seed needs a non-negative integer\n";
        return 2;
      }
      seed = s;
    } else if (a == "--trials") {
      const std::string* v = value("a positive integer");
      if (!v) return 2;
      int t = 0;
      if (!ParseNumber(*v, &t) || t < 1) {
        std::cerr << "error: --trials needs a positive integer\n";
        return 2;
      }
      trials = t;
    } else if (a == "--in-process") {
      in_process = true;
    } else if (a == "--no-figures") {
      figures = false;
    } else if (a == "--quiet") {
      quiet = true;
    } else {
      std::cerr << "error: unknown argument '" << a << "'\n" << kUsage;
      return 2;
    }
  }

  vorloop::orchestrator::ExperimentConfig config;
  try {
    config = vorloop::orchestrator::LoadExperimentConfig(args[1], bin_dir.parent_path() / "lib");
  } catch (const vorloop::ConfigError& e) {
    std::cerr << "error: " << e.what() << "\n";
    return 2;
  }
  if (seed) config.seed = *seed;
  if (trials) config.trials = *trials;
  if (in_process) config.transport = "in-process";
  if (!figures) config.draw_figures = false;
  if (out_dir.empty())
    out_dir = fs::path("runs") / (config.name + "-seed" + std::to_string(config.seed));

  vorloop::orchestrator::RunOptions options;
  options.out_dir = fs::absolute(out_dir);
  options.bin_dir = bin_dir;
  options.plot_tool = fs::path(VL_SOURCE_DIR) / "tools" / "plot_run.py";
  options.progress = !quiet;
  std::cerr << "orchestrator: " << config.name << ", seed " << config.seed << ", " << config.trials
            << " trials, transport " << config.transport << ", output " << options.out_dir.string()
            << "\n";
  vorloop::orchestrator::RunOutcome outcome;
  try {
    outcome = vorloop::orchestrator::RunExperiment(config, options, std::cerr);
  } catch (const std::exception& e) {  // e.g. the run directory cannot be created
    std::cerr << "orchestrator: " << e.what() << "\n";
    return 1;
  }
  std::cerr << "orchestrator: " << (outcome.completed ? "completed" : "ABORTED") << "; results in "
            << options.out_dir.string() << " (summary.json, trials.csv, figures/)\n";
  return outcome.completed ? 0 : 1;
}
