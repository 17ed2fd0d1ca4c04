// Per-trial metrics of the r-VOR experiment (docs/model.md §8.2), accumulated window by window.
//
// A trial is one period of the 1 Hz head rotation: trial k (1-based) covers windows 100(k-1) ...
// 100k-1. Velocities are those seen by the transfer functions of each window (rad/s); t_s is the TF
// time argument T_n = n * window (the start of the window that has just been simulated,
// docs/model.md §1.2).
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "common/state/state_io.h"

namespace vorloop::orchestrator {

/// A named range [begin, end) of one population whose rate is reported per trial (e.g. "PC_ag").
struct RateGroup {
  std::string name;
  int population = 0;  // index in the brain's population order
  int32_t begin = 0, end = 0;
};

/// The metrics of one finished trial.
struct TrialMetrics {
  int trial = 0;                 // 1-based
  double mae_rad_s = 0;          // (1/N) Σ |v_h + v_e|
  double vor_gain = 0;           // |V̂(−v_e)| / |V̂(v_h)| at the stimulus frequency
  double vor_phase_deg = 0;      // arg V̂(−v_e) − arg V̂(v_h), wrapped to (−180, 180]
  std::vector<double> rates_hz;  // one per RateGroup: spikes / (group size · trial duration)
};

/// Accumulates windows into trials. Not thread-safe; called once per window from the barrier
/// thread. Allocation happens only when a trial completes (rates vector of the finished trial).
class TrialAccumulator {
 public:
  /// `windows_per_trial` windows of `window_s` seconds each; the stimulus has frequency
  /// `stimulus_hz`.
  TrialAccumulator(std::vector<RateGroup> groups, int windows_per_trial, double window_s,
                   double stimulus_hz);

  /// Adds window n (0-based, consecutive). `spike_counts[g]` = spikes of group g emitted in the
  /// window. Returns true if this window completed a trial; its metrics are then in last().
  bool AddWindow(int64_t window, double v_head_rad_s, double v_eye_rad_s,
                 std::span<const int64_t> spike_counts);

  const TrialMetrics& last() const { return last_; }
  /// Everything accumulated so far (running sums and finished trials), for checkpoints.
  void SaveState(state::StateWriter& w) const;
  /// Throws state::StateError if the state has another number of rate groups.
  void LoadState(state::StateReader& r);
  const std::vector<TrialMetrics>& trials() const { return trials_; }
  const std::vector<RateGroup>& groups() const { return groups_; }

 private:
  std::vector<RateGroup> groups_;
  int windows_per_trial_;
  double window_s_, stimulus_hz_;
  // Running sums of the current trial.
  int n_ = 0;
  double abs_sum_ = 0, h_sin_ = 0, h_cos_ = 0, e_sin_ = 0, e_cos_ = 0;
  std::vector<int64_t> counts_;
  TrialMetrics last_;
  std::vector<TrialMetrics> trials_;
};

}  // namespace vorloop::orchestrator
