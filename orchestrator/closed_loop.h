// Runs one experiment: the lockstep loop of docs/model.md §1.2 over windows k = 0 .. N-1, or from
// a checkpoint on.
#pragma once

#include <atomic>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <ostream>
#include <stdexcept>
#include <string>
#include <vector>

#include "common/transport/histogram.h"

#include "orchestrator/experiment_config.h"

namespace vorloop::orchestrator {

class Link;
class LoopControl;
class StepTap;
class TfChain;

class TeardownWatchdog;

struct RunOptions {
  std::filesystem::path out_dir;    // the run directory (created)
  std::filesystem::path bin_dir;    // brain_server, body_server
  std::filesystem::path plot_tool;  // tools/plot_run.py ("" = no figures)
  bool progress{true};              // a line per trial on the progress stream
  int checkpoint_every{0};          // trials between checkpoints (0 = none)
  // Armed once everything the run writes is complete, for the teardown that follows (not
  // owned; nullptr = none). The caller disarms it after RunExperiment returned.
  TeardownWatchdog* teardown_watchdog{nullptr};
  std::string resume_from;  // a checkpoint in out_dir/checkpoints ("" = a new run)
  /// Set (by a signal handler, any thread) to the signal that asks the run to stop; read between
  /// windows. nullptr = never stopped.
  const std::atomic<int>* stop_signal{nullptr};
  bool record{true};         // out_dir/recording.mcap (docs/recording.md)
  std::string command_line;  // for the recording's provenance
  std::string git_revision;  // "" = unknown
  // Replay (orchestrator/replay.h): participants replaced by the recording, the TFs replaced by
  // the recorded inputs (called instead of TfChain::Run after window k), a tap that compares,
  // and a JSON object text for summary.json's "replay" field (called at the end).
  std::function<std::unique_ptr<Link>(const ParticipantSpec&)> replace_participant;
  std::function<bool(uint64_t)> replace_tfs;  // false: run the TFs (past the recording)
  StepTap* tap{nullptr};
  std::function<std::string()> summary_replay;
  // Control (docs/control.md): announce the run and take requests on the control topics;
  // swap in a loaded TF's .so when it is rebuilt.
  bool control_topic{false};
  /// The loop holds before its first window as if paused (`run --paused`), until a resume or step
  /// arrives on the control topic (needs control_topic).
  bool start_paused{false};
  bool watch_plugins{false};
  // Replay of the recorded hot swaps (orchestrator/replay.cpp): called once the TF chain exists;
  // the LoopControl it returns is asked before and after every window. Only used when neither
  // control_topic nor watch_plugins is set (a replay takes no control requests).
  std::function<std::unique_ptr<LoopControl>(TfChain&)> loop_control;
};

struct RunOutcome {
  bool completed{false};
  int64_t windows_done{0};  // the last window + 1 (counted from 0, also for a resumed run)
  std::string error;        // complete message if !completed
  int signal{0};            // the signal that interrupted the run (summary status "interrupted")
  bool stopped{false};      // ended early by a stop request (a clean end, not an error)
};

/// The exit status of `orchestrator run` for `o`: 0 completed or stopped, 128 + signal when
/// interrupted, else 1.
inline int ExitCode(const RunOutcome& o) {
  if (o.signal != 0) return 128 + o.signal;  // the shell's convention for a signal
  return o.completed || o.stopped ? 0 : 1;
}

/// Thrown by RunWindows when a stop request ends the run before window `window`.
class RunStopped : public std::runtime_error {
 public:
  explicit RunStopped(uint64_t window)
      : std::runtime_error("stopped by request before window " + std::to_string(window)) {}
};

/// Thrown by RunWindows when a stop was requested before window `window`.
class RunInterrupted : public std::runtime_error {
 public:
  RunInterrupted(int signal, uint64_t window);
  int signal() const { return signal_; }

 private:
  int signal_;
};

class Link;
class LinkSet;
class StepTap;
class TfChain;
class RunObserver;
class LoopControl;

/// The windows [first, last) of a run, top to bottom (see closed_loop.cpp): observers before,
/// all links stepped, TFs, observers after, trial ends. The observers' AfterWindow(k) of a window
/// inside a trial runs during window k+1's Step, while the servers compute (LinkSet::Step's
/// `meanwhile`; the links then still hold window k's outputs and window k+1's inputs); at a
/// trial's or the run's last window it runs at once, before AfterTrial.
/// `at_trial_end(trial, next_window)` runs after the observers' AfterTrial (the checkpoint).
/// Throws std::runtime_error naming the participant or plugin and the window on the first
/// failure; *next_window is then the window that failed. If `*stop` becomes non-zero, the loop
/// ends before the next window by throwing RunInterrupted. However the loop ends, the windows
/// before the one it ends at are complete: their observers have run. `control` (may be null) is
/// asked before every window whether to go on (it may hold the loop while paused, or apply a
/// swap); a stop throws RunStopped.
struct LoopTimings {
  transport::LogHistogram tf, overhead, round_trip;
};
void RunWindows(LinkSet& links, TfChain& tfs, const std::vector<std::unique_ptr<RunObserver>>& obs,
                uint64_t run_id, uint64_t first, uint64_t last, int windows_per_trial,
                int64_t window_ns, const std::function<void(int, uint64_t)>& at_trial_end,
                LoopTimings* timings, int64_t* next_window, const std::atomic<int>* stop = nullptr,
                const std::function<bool(uint64_t)>& replace_tfs = {},
                LoopControl* control = nullptr);

/// The hash a checkpoint must match to be resumed by `config`: the experiment config's text,
/// the seed and the trial count (launchers may differ: results do not depend on them).
std::string RunSha256(const ExperimentConfig& config);

/// Runs `config` and writes the run directory (docs/run_outputs.md), including summary.json with
/// "status": "aborted" and the failing window if a participant or a plugin fails. Never hangs:
/// every wait is bounded by the config's timeouts. Progress lines go to `progress`. With
/// options.resume_from, the participants' states come from that checkpoint and the run
/// continues its files. Throws std::runtime_error (before any window) for an unusable
/// checkpoint, naming the file and the mismatch.
RunOutcome RunExperiment(const ExperimentConfig& config, const RunOptions& options,
                         std::ostream& progress);

}  // namespace vorloop::orchestrator
