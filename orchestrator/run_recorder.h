// Writes a run directory while the run goes on (format: docs/run_outputs.md):
//   spikes.bin   every spike of every population, appended window by window
//   cycles.csv   one row per window: the loop's signals as the TFs saw them (docs/model.md §8.4)
//   trials.csv   one row per completed trial (docs/model.md §8.2 metrics)
// (summary.json is written by RunExperiment at the end, also for an aborted run.)
// Everything written so far is flushed at every trial end and by Flush(), so an aborted run keeps
// all windows before the failure. Every write, flush and close is checked: a failure (full disk)
// throws vorloop::WriteError naming the file, after the three files have been cut back to their
// sizes at the last good flush (a whole number of trials: the files stay valid, and the space the
// partial writes took is free again for summary.json); the recorder then writes nothing more.
//
// Threads: the orchestrator's loop thread. AddWindow allocates only when a trial completes.
#pragma once

#include <algorithm>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include "common/sha256.h"
#include "common/state/state_io.h"
#include "orchestrator/trial_metrics.h"
#include "vorloop/vorloop_msgs.h"

namespace vorloop::orchestrator {

/// The scalar signals of one window (docs/model.md §8.4), as the TFs of that window saw / produced
/// them.
struct CycleSignals {
  double t_s{0}, p_h{0}, v_h{0}, p_e{0}, v_e{0};
  double cmd_head{0}, cmd_eye{0};  // commands produced in this window (act in the next)
  double r_ag{0}, r_an{0};         // read-outs at the end of the window
  double e{0};                     // gaze error (docs/model.md §6.3)
};

class RunRecorder {
 public:
  /// Opens the files in `dir` (created if needed). The rates of the devices `mf_device` and
  /// `cf_device` go into cycles.csv (columns mf_i, cf_i).
  /// With `resume`, the files are opened by LoadState (which cuts them back to the checkpoint).
  RunRecorder(const std::filesystem::path& dir, int windows_per_trial, double window_s,
              double stimulus_hz, bool write_spikes, std::string mf_device, std::string cf_device,
              bool resume = false);

  /// Window k's outputs. `rates` are the rates the TFs of window k produced (for window k+1).
  /// Returns true when the window completed a trial (metrics in trials().back()).
  bool AddWindow(uint64_t window, const CycleSignals& s, const msg::BrainOutput& brain,
                 const msg::BrainInput& rates);

  const std::vector<TrialMetrics>& trials() const;
  const std::vector<RateGroup>& groups() const;
  /// Names of the brain's weight statistics (trials.csv columns) and their values per trial
  /// (empty for a trial whose last window had no report).
  const std::vector<std::string>& weight_stat_names() const { return stat_names_; }
  const std::vector<std::vector<double>>& weight_stats() const { return weight_stats_; }
  /// SHA-256 over every spike record (absolute tick, index, pop, multiplicity) in window order.
  std::string RasterSha256();
  void Flush();

  /// Everything needed to continue the files after a checkpoint (call after Flush, at a trial
  /// end): file sizes, the raster hash in progress, groups, accumulators.
  void SaveState(state::StateWriter& w);
  /// Cuts cycles.csv, trials.csv and spikes.bin back to the saved sizes and continues them.
  /// Throws state::StateError (bad state) or std::runtime_error (a file shorter than saved).
  void LoadState(state::StateReader& r);

 private:
  void OpenFiles(std::ios::openmode mode);
  bool WriteWindow(uint64_t window, const CycleSignals& s, const msg::BrainOutput& brain,
                   const msg::BrainInput& rates);
  void FlushFiles();
  /// After a failed write: closes the files and cuts them back to the last good flush.
  void Abandon() noexcept;
  void Begin(const msg::BrainOutput& first, const msg::BrainInput& rates);

  std::filesystem::path dir_;
  int windows_per_trial_;
  double window_s_, stimulus_hz_;
  int steps_per_window_{0};  // from BrainOutput.steps of window 0
  bool write_spikes_;
  std::string mf_name_, cf_name_;
  std::vector<std::string> stat_names_;
  std::vector<std::vector<double>> weight_stats_;
  bool begun_{false};
  bool failed_{false};  // a write failed: the files are closed and cut back
  // Sizes of cycles.csv, trials.csv, spikes.bin after the last flush that succeeded.
  uintmax_t good_cycles_{0}, good_trials_{0}, good_spikes_{0};
  std::ofstream spikes_, cycles_, trials_;
  std::unique_ptr<TrialAccumulator> acc_;
  std::vector<int64_t> counts_;
  std::vector<std::vector<int>> groups_of_pop_;  // pop -> indices of groups over that population
  struct Record {
    uint32_t tick;
    uint32_t index;
    uint16_t pop;
    uint16_t multiplicity;
  };
  static_assert(sizeof(Record) == 12);
  std::vector<Record> records_;
  std::string line_;  // the CSV line being formatted (capacity kept between windows)
  Sha256 raster_;
  std::string raster_hex_;
  int mf_device_{-1}, cf_device_{-1};
};

}  // namespace vorloop::orchestrator
