#include "orchestrator/trial_metrics.h"

#include <cmath>
#include <numbers>
#include <stdexcept>

namespace vorloop::orchestrator {

TrialAccumulator::TrialAccumulator(std::vector<RateGroup> groups, int windows_per_trial,
                                   double window_s, double stimulus_hz)
    : groups_(std::move(groups)),
      windows_per_trial_(windows_per_trial),
      window_s_(window_s),
      stimulus_hz_(stimulus_hz),
      counts_(groups_.size(), 0) {
  if (windows_per_trial_ < 1) throw std::invalid_argument("windows_per_trial must be >= 1");
  trials_.reserve(256);
}

bool TrialAccumulator::AddWindow(int64_t window, double v_head_rad_s, double v_eye_rad_s,
                                 std::span<const int64_t> spike_counts) {
  if (spike_counts.size() != counts_.size())
    throw std::invalid_argument("AddWindow: spike_counts has " +
                                std::to_string(spike_counts.size()) + " groups, expected " +
                                std::to_string(counts_.size()));
  // Phase of the stimulus at the TF time argument T_n = n·window (integer window index, no float
  // clock).
  const double phase =
      2.0 * std::numbers::pi * stimulus_hz_ * static_cast<double>(window) * window_s_;
  const double s = std::sin(phase), c = std::cos(phase);
  abs_sum_ += std::abs(v_head_rad_s + v_eye_rad_s);
  h_sin_ += v_head_rad_s * s;
  h_cos_ += v_head_rad_s * c;
  e_sin_ += -v_eye_rad_s * s;
  e_cos_ += -v_eye_rad_s * c;
  for (std::size_t g = 0; g < counts_.size(); ++g) counts_[g] += spike_counts[g];
  if (++n_ < windows_per_trial_) return false;

  TrialMetrics m;
  m.trial = static_cast<int>(trials_.size()) + 1;
  m.mae_rad_s = abs_sum_ / n_;
  const double amp_h = std::hypot(h_sin_, h_cos_), amp_e = std::hypot(e_sin_, e_cos_);
  m.vor_gain = amp_h > 0 ? amp_e / amp_h : 0.0;
  double phase_deg =
      (std::atan2(e_cos_, e_sin_) - std::atan2(h_cos_, h_sin_)) * 180.0 / std::numbers::pi;
  while (phase_deg > 180.0) phase_deg -= 360.0;
  while (phase_deg <= -180.0) phase_deg += 360.0;
  m.vor_phase_deg = amp_e > 0 ? phase_deg : 0.0;
  const double trial_s = n_ * window_s_;
  m.rates_hz.resize(groups_.size());
  for (std::size_t g = 0; g < groups_.size(); ++g) {
    const double size = groups_[g].end - groups_[g].begin;
    m.rates_hz[g] = size > 0 ? static_cast<double>(counts_[g]) / (size * trial_s) : 0.0;
    counts_[g] = 0;
  }
  n_ = 0;
  abs_sum_ = h_sin_ = h_cos_ = e_sin_ = e_cos_ = 0;
  trials_.push_back(m);
  last_ = std::move(m);
  return true;
}

void TrialAccumulator::SaveState(state::StateWriter& w) const {
  w.Begin("trial_accumulator", 1);
  w.Put("n", n_);
  w.PutVec("sums", std::vector<double>{abs_sum_, h_sin_, h_cos_, e_sin_, e_cos_});
  w.PutVec("counts", counts_);
  w.Put("n_trials", static_cast<uint64_t>(trials_.size()));
  for (const TrialMetrics& m : trials_) {
    w.Put("trial", m.trial);
    w.PutVec("metrics", std::vector<double>{m.mae_rad_s, m.vor_gain, m.vor_phase_deg});
    w.PutVec("rates_hz", m.rates_hz);
  }
}

void TrialAccumulator::LoadState(state::StateReader& r) {
  r.Begin("trial_accumulator", 1);
  r.Get("n", &n_);
  std::vector<double> sums(5);
  r.GetVec("sums", &sums);
  abs_sum_ = sums[0];
  h_sin_ = sums[1];
  h_cos_ = sums[2];
  e_sin_ = sums[3];
  e_cos_ = sums[4];
  r.GetVec("counts", &counts_);
  const auto n_trials = r.Get<uint64_t>("n_trials");
  if (n_trials > 10'000'000)
    r.Fail("n_trials", "a plausible trial count", std::to_string(n_trials));
  trials_.clear();
  for (uint64_t t = 0; t < n_trials; ++t) {
    TrialMetrics m;
    r.Get("trial", &m.trial);
    std::vector<double> v(3);
    r.GetVec("metrics", &v);
    m.mae_rad_s = v[0];
    m.vor_gain = v[1];
    m.vor_phase_deg = v[2];
    m.rates_hz.resize(groups_.size());
    r.GetVec("rates_hz", &m.rates_hz);
    trials_.push_back(m);
  }
  last_ = trials_.empty() ? TrialMetrics{} : trials_.back();
}

}  // namespace vorloop::orchestrator
