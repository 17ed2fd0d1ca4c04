// Observers: what an experiment records and reports, kept out of the loop. The loop (closed_loop
// .cpp) knows windows, trials, participants and transfer functions; an experiment registers
// observers (orchestrator/experiments/) that are called at window end, trial end and run end and
// read the participants' messages through the links. Observers may add requests to the next
// inputs (e.g. the r-VOR asks the brain for weight statistics at trial ends) but never alter what
// the TFs computed.
//
// State: an observer's accumulators and file positions are part of the orchestrator's state in a
// checkpoint (SaveState/LoadState, called only at trial ends).
//
// Threads: the orchestrator's loop thread.
#pragma once

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <ostream>
#include <span>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "orchestrator/experiment_config.h"
#include "orchestrator/participants.h"

namespace vorloop::orchestrator {

/// What every observer may use. Lives for the whole run.
struct RunContext {
  const ExperimentConfig& config;
  const LinkSet& links;
  std::filesystem::path out_dir;
  std::ostream& progress;
  bool show_progress{true};
  std::filesystem::path plot_tool;  // tools/plot_run.py ("" = no figures)
  std::chrono::steady_clock::time_point loop_start{};
  uint64_t first_window{0};  // 0, or the window a resumed run starts at
};

/// How the run ended, for AtRunEnd.
struct RunEnd {
  bool completed{false};
  int64_t windows_done{0};
};

class RunObserver {
 public:
  virtual ~RunObserver() = default;
  virtual const char* name() const = 0;
  /// Before window k is sent: may add requests to the participants' inputs.
  virtual void BeforeWindow(uint64_t /*k*/) {}
  /// After window k's transfer functions: the links hold window k's outputs and window k+1's
  /// inputs. Inside a trial it runs while window k+1 is computed by the servers, after
  /// BeforeWindow(k+1) (RunWindows); at a trial's last window before AfterTrial.
  virtual void AfterWindow(uint64_t k) = 0;
  /// After the last window of trial `trial` (1-based).
  virtual void AfterTrial(int /*trial*/) {}
  /// Once at the end, also of an aborted run: flush, add summary fields, draw figures.
  virtual void AtRunEnd(const RunEnd& /*end*/, nlohmann::json* /*summary*/) {}
  /// After summary.json was written (e.g. a plot tool that reads it).
  virtual void AfterSummary() {}
  virtual std::vector<uint8_t> SaveState() const { return {}; }
  virtual void LoadState(std::span<const uint8_t> /*bytes*/) {}
};

}  // namespace vorloop::orchestrator
