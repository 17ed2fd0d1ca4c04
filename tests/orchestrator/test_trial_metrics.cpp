#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <vector>

#include "orchestrator/trial_metrics.h"

namespace {

using vorloop::orchestrator::RateGroup;
using vorloop::orchestrator::TrialAccumulator;

constexpr double kPi = std::numbers::pi;

// Feeds one trial of v_h = -A cos(2πt) and v_e = -g·v_h shifted by `lag_deg`.
void FeedTrial(TrialAccumulator& acc, int trial, double gain, double lag_deg, int64_t spikes) {
  for (int i = 0; i < 100; ++i) {
    const int64_t n = (trial - 1) * 100 + i;
    const double t = n * 0.01;
    const double v_h = -5.0 * std::cos(2 * kPi * t);
    const double v_e = gain * 5.0 * std::cos(2 * kPi * t - lag_deg * kPi / 180.0);
    const std::vector<int64_t> counts{spikes, 0};
    acc.AddWindow(n, v_h, v_e, counts);
  }
}

TEST(TrialMetrics, StillEyeGivesMaeOfRectifiedSine) {
  TrialAccumulator acc({{"MF", 0, 0, 100}, {"CF", 5, 0, 200}}, 100, 0.01, 1.0);
  FeedTrial(acc, 1, 0.0, 0.0, 30);
  ASSERT_EQ(acc.trials().size(), 1u);
  // Mean of |5 cos| over 100 equally spaced samples of one period = 2·5/π to O(1e-3).
  EXPECT_NEAR(acc.last().mae_rad_s, 2 * 5.0 / kPi, 2e-3);
  EXPECT_NEAR(acc.last().vor_gain, 0.0, 1e-12);
  // 30 spikes per window × 100 windows over 100 cells and 1 s = 30 Hz.
  EXPECT_NEAR(acc.last().rates_hz[0], 30.0, 1e-12);
  EXPECT_EQ(acc.last().rates_hz[1], 0.0);
}

TEST(TrialMetrics, PerfectCompensationGivesZeroMaeAndUnitGain) {
  TrialAccumulator acc({{"MF", 0, 0, 100}, {"CF", 5, 0, 200}}, 100, 0.01, 1.0);
  FeedTrial(acc, 1, 1.0, 0.0, 0);
  EXPECT_NEAR(acc.last().mae_rad_s, 0.0, 1e-12);
  EXPECT_NEAR(acc.last().vor_gain, 1.0, 1e-12);
  EXPECT_NEAR(acc.last().vor_phase_deg, 0.0, 1e-9);
}

TEST(TrialMetrics, GainAndPhaseOfAPartialLaggingResponse) {
  TrialAccumulator acc({{"MF", 0, 0, 100}, {"CF", 5, 0, 200}}, 100, 0.01, 1.0);
  FeedTrial(acc, 1, 0.5, 0.0, 0);
  FeedTrial(acc, 2, 0.8, 10.0, 0);
  ASSERT_EQ(acc.trials().size(), 2u);
  EXPECT_NEAR(acc.trials()[0].vor_gain, 0.5, 1e-12);
  EXPECT_NEAR(acc.trials()[1].vor_gain, 0.8, 1e-12);
  // −v_e lags v_h by 10°: the phase (arg of −v_e minus arg of v_h) is −10°.
  EXPECT_NEAR(acc.trials()[1].vor_phase_deg, -10.0, 1e-9);
  EXPECT_EQ(acc.trials()[1].trial, 2);
}

TEST(TrialMetrics, RejectsWrongGroupCount) {
  TrialAccumulator acc({{"MF", 0, 0, 100}}, 100, 0.01, 1.0);
  const std::vector<int64_t> counts{1, 2};
  EXPECT_THROW(acc.AddWindow(0, 0, 0, counts), std::invalid_argument);
}

}  // namespace
