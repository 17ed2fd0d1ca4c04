// Runs one experiment: the lockstep loop of spec 1.2 over windows k = 0 .. N-1.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <ostream>
#include <string>

#include "orchestrator/experiment_config.h"

namespace vorloop::orchestrator {

struct RunOptions {
  std::filesystem::path out_dir;    // the run directory (created)
  std::filesystem::path bin_dir;    // brain_server, body_server
  std::filesystem::path plot_tool;  // tools/plot_run.py ("" = no figures)
  bool progress{true};              // a line per trial on the progress stream
};

struct RunOutcome {
  bool completed{false};
  int64_t windows_done{0};
  std::string error;  // complete message if !completed
};

/// Runs `config` and writes the run directory (docs/run_outputs.md), including summary.json with
/// "status": "aborted" and the failing window if a server or a plugin fails. Never hangs: every
/// wait is bounded by the config's timeouts. Progress lines go to `progress`.
RunOutcome RunExperiment(const ExperimentConfig& config, const RunOptions& options,
                         std::ostream& progress);

}  // namespace vorloop::orchestrator
