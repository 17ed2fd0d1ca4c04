// The result that must hold (docs/model.md §8.3): with the default config, for seeds 1, 2 and 3,
// the full 60-trial closed-loop run over DDS learns the VOR.
#include <gtest/gtest.h>

#include <cmath>
#include <numeric>

#include "tests/e2e/e2e_util.h"

namespace vorloop::e2e {
namespace {

double Mean(const std::vector<double>& v, std::size_t from, std::size_t to) {
  return std::accumulate(v.begin() + from, v.begin() + to, 0.0) / static_cast<double>(to - from);
}

// Coefficient of variation across trials (docs/model.md §8.3 "stationary": < 5 %). Trial 1 is
// excluded: the MF rates start at 0 Hz in window 0 (docs/model.md §1.2) and the first window's
// drive is missing.
double CoefficientOfVariation(const std::vector<double>& v) {
  const double m = Mean(v, 1, v.size());
  double ss = 0;
  for (std::size_t i = 1; i < v.size(); ++i) ss += (v[i] - m) * (v[i] - m);
  return std::sqrt(ss / static_cast<double>(v.size() - 1)) / m;
}

class RvorLearning : public ::testing::TestWithParam<int> {};

TEST_P(RvorLearning, SixtyTrialsReduceTheRetinalSlip) {
  const int seed = GetParam();
  const fs::path dir = FreshDir("learning_seed" + std::to_string(seed));
  const OrchestratorRun r =
      RunOrchestrator(SourceDir() / "configs/experiments/rvor.yaml", dir / "run",
                      {"--seed", std::to_string(seed)}, std::chrono::seconds(600));
  ASSERT_TRUE(r.status.ok()) << r.status.Describe() << "\n" << r.log;
  const auto s = ReadJson(dir / "run/summary.json");
  ASSERT_EQ(s["status"], "completed");
  ASSERT_EQ(s["trials"], 60);
  const auto mae = s["mae_per_trial"].get<std::vector<double>>();
  const auto gain = s["vor_gain_per_trial"].get<std::vector<double>>();
  const auto& rates = s["rates_hz_per_trial"];
  const auto cf = rates["CF"].get<std::vector<double>>();

  const double mae1 = mae[0];
  RecordProperty("mae_1", std::to_string(mae1));
  RecordProperty("mae_20_over_mae_1", std::to_string(mae[19] / mae1));
  RecordProperty("mae_56_60_over_mae_1", std::to_string(Mean(mae, 55, 60) / mae1));
  EXPECT_GE(mae1, 3.0);
  EXPECT_LE(mae1, 3.3);
  EXPECT_GE(mae[19] / mae1, 0.3);
  EXPECT_LE(mae[19] / mae1, 0.9);
  EXPECT_LE(Mean(mae, 55, 60), 0.2 * mae1);
  for (std::size_t t = 55; t < 60; ++t) {
    EXPECT_GE(gain[t], 0.8) << "trial " << t + 1;
    EXPECT_LE(gain[t], 1.2) << "trial " << t + 1;
  }
  EXPECT_LE(cf[59], 0.6 * cf[0]);
  // docs/model.md §8.3's suggested pass criteria, on this one seed: MAE_60 <= 0.2 MAE_1, CF in
  // trial 60
  // <= 8 Hz, and a 5-trial moving average of the MAE that never rises by 10 % of MAE_1 or more.
  EXPECT_LE(mae[59], 0.2 * mae1);
  EXPECT_LE(cf[59], 8.0);
  for (std::size_t t = 5; t + 5 <= mae.size(); ++t)
    EXPECT_LT(Mean(mae, t, t + 5) - Mean(mae, t - 1, t + 4), 0.1 * mae1) << "trial " << t + 1;
  for (const char* pop : {"MF", "GoC", "GrC"}) {
    const auto v = rates[pop].get<std::vector<double>>();
    EXPECT_LT(CoefficientOfVariation(v), 0.05) << pop << " rates are not stationary";
  }
}

INSTANTIATE_TEST_SUITE_P(Seeds, RvorLearning, ::testing::Values(1, 2, 3));

}  // namespace
}  // namespace vorloop::e2e
