// The run recorder across a checkpoint: a recorder resumed from the state saved at a trial end
// writes the same cycles.csv, trials.csv, spikes.bin and raster hash as one that never stopped;
// the trial accumulator's state round trip.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <numbers>
#include <string>
#include <vector>

#include "common/state/state_io.h"
#include "orchestrator/run_recorder.h"
#include "orchestrator/trial_metrics.h"
#include "tests/orchestrator/temp_dir.h"

namespace vorloop::orchestrator {
namespace {

using testing::ReadFile;
using testing::TempDir;

constexpr double kPi = std::numbers::pi;
constexpr int kPerTrial = 10;
constexpr double kWindowS = 0.01;

/// A small brain: MF (6 cells), PC (4, two micro-complexes), IO (4), with a few spikes per window
/// that depend on the window, weight statistics at window 0 and at every trial's last window.
msg::BrainOutput BrainWindow(uint64_t k) {
  msg::BrainOutput b;
  b.window(k);
  b.steps(20);
  const std::vector<std::pair<std::string, uint32_t>> pops = {{"MF", 6}, {"PC", 4}, {"IO", 4}};
  for (std::size_t p = 0; p < pops.size(); ++p) {
    msg::PopulationSpikes s;
    s.population(pops[p].first);
    s.pop(static_cast<uint16_t>(p));
    s.size(pops[p].second);
    for (uint64_t j = 0; j <= (k + p) % 3; ++j) {
      s.tick().push_back(static_cast<uint32_t>((k * 7 + j * 3) % 20));
      s.index().push_back(static_cast<uint32_t>((k + j + p) % pops[p].second));
      s.multiplicity().push_back(static_cast<uint16_t>(p == 2 ? 1 + (k + j) % 2 : 1));
    }
    b.populations().push_back(s);
  }
  b.readout_names({"r_ag", "r_an"});
  b.readout_values({10.0 + static_cast<double>(k), 20.0 - 0.5 * static_cast<double>(k)});
  if (k == 0 || (k + 1) % kPerTrial == 0) {
    b.stat_names({"w_pfpc_ag_mean", "w_pfpc_an_mean"});
    b.stat_values({0.1 * static_cast<double>(k), 1.0 / (1.0 + static_cast<double>(k))});
  }
  return b;
}

/// The rates the TFs of window k produced: devices mf (6) and cf (4).
msg::BrainInput RatesWindow(uint64_t k) {
  msg::BrainInput in;
  for (const auto& [name, n] : {std::pair<const char*, int>{"mf", 6}, {"cf", 4}}) {
    msg::DeviceRates d;
    d.device(name);
    for (int i = 0; i < n; ++i) d.rates_hz().push_back(static_cast<double>(k) * 1.5 + i / 3.0);
    in.devices().push_back(d);
  }
  return in;
}

CycleSignals SignalsWindow(uint64_t k) {
  const double t = static_cast<double>(k) * kWindowS;
  CycleSignals s;
  s.t_s = t;
  s.p_h = std::sin(2 * kPi * t) * 0.8;
  s.v_h = -5.0 * std::cos(2 * kPi * t);
  s.p_e = -0.4 * std::sin(2 * kPi * t + 0.1);
  s.v_e = 2.0 * std::cos(2 * kPi * t + 0.1) + 1e-3 * static_cast<double>(k);
  s.cmd_head = 0.1 * static_cast<double>(k);
  s.cmd_eye = -0.2 * static_cast<double>(k);
  s.r_ag = 1.0 / 3.0;
  s.r_an = 2.0 / 3.0;
  s.e = s.p_h + s.p_e;
  return s;
}

RunRecorder MakeRecorder(const std::filesystem::path& dir, bool spikes, bool resume = false) {
  return RunRecorder(dir, kPerTrial, kWindowS, 1.0, spikes, "mf", "cf", resume);
}

void Feed(RunRecorder& r, uint64_t from, uint64_t to) {
  for (uint64_t k = from; k < to; ++k) {
    const bool trial_end = r.AddWindow(k, SignalsWindow(k), BrainWindow(k), RatesWindow(k));
    EXPECT_EQ(trial_end, (k + 1) % kPerTrial == 0) << "window " << k;
  }
}

struct Files {
  std::string cycles, trials, spikes, raster;
  std::vector<TrialMetrics> metrics;
  std::vector<std::vector<double>> stats;
};

Files Uninterrupted(const std::filesystem::path& dir, bool spikes) {
  Files f;
  {
    RunRecorder r = MakeRecorder(dir, spikes);
    Feed(r, 0, 2 * kPerTrial);
    r.Flush();
    f.raster = r.RasterSha256();
    f.metrics = r.trials();
    f.stats = r.weight_stats();
  }
  f.cycles = ReadFile(dir / "cycles.csv");
  f.trials = ReadFile(dir / "trials.csv");
  if (spikes) f.spikes = ReadFile(dir / "spikes.bin");
  return f;
}

/// Trial 1, the state at its end, then trial 2 partly or entirely (the run goes on past the
/// checkpoint and is stopped), then a new recorder from the state writes trial 2 again.
Files Resumed(const std::filesystem::path& dir, bool spikes, uint64_t stop_at) {
  std::vector<uint8_t> saved;
  {
    RunRecorder r = MakeRecorder(dir, spikes);
    Feed(r, 0, kPerTrial);
    state::StateWriter w;
    r.SaveState(w);
    saved = w.Take();
    Feed(r, kPerTrial, stop_at);
  }  // the files now hold windows after the checkpoint: the resumed recorder cuts them
  Files f;
  {
    RunRecorder r = MakeRecorder(dir, spikes, /*resume=*/true);
    state::StateReader reader(saved, "recorder state");
    r.LoadState(reader);
    reader.ExpectEnd();
    EXPECT_EQ(r.trials().size(), 1u);
    Feed(r, kPerTrial, 2 * kPerTrial);
    r.Flush();
    f.raster = r.RasterSha256();
    f.metrics = r.trials();
    f.stats = r.weight_stats();
  }
  f.cycles = ReadFile(dir / "cycles.csv");
  f.trials = ReadFile(dir / "trials.csv");
  if (spikes) f.spikes = ReadFile(dir / "spikes.bin");
  return f;
}

void ExpectSame(const Files& a, const Files& b) {
  EXPECT_EQ(a.cycles, b.cycles);
  EXPECT_EQ(a.trials, b.trials);
  EXPECT_EQ(a.spikes, b.spikes);
  EXPECT_EQ(a.raster, b.raster);
  ASSERT_EQ(a.metrics.size(), b.metrics.size());
  for (std::size_t t = 0; t < a.metrics.size(); ++t) {
    EXPECT_EQ(a.metrics[t].trial, b.metrics[t].trial);
    EXPECT_EQ(a.metrics[t].mae_rad_s, b.metrics[t].mae_rad_s);
    EXPECT_EQ(a.metrics[t].vor_gain, b.metrics[t].vor_gain);
    EXPECT_EQ(a.metrics[t].vor_phase_deg, b.metrics[t].vor_phase_deg);
    EXPECT_EQ(a.metrics[t].rates_hz, b.metrics[t].rates_hz);
  }
  EXPECT_EQ(a.stats, b.stats);
}

TEST(RunRecorder, ResumedFromATrialEndWritesTheSameFilesAsAnUninterruptedRecorder) {
  TempDir a, b;
  const Files ref = Uninterrupted(a.path(), true);
  ASSERT_EQ(ref.metrics.size(), 2u);
  // Sanity of the reference: header + 20 rows, header + 2 rows, spikes after the header.
  EXPECT_EQ(std::count(ref.cycles.begin(), ref.cycles.end(), '\n'), 21);
  EXPECT_EQ(std::count(ref.trials.begin(), ref.trials.end(), '\n'), 3);
  EXPECT_EQ(ref.spikes.rfind("VLSPIKE1", 0), 0u);
  EXPECT_NE(ref.trials.find("w_pfpc_ag_mean"), std::string::npos);

  ExpectSame(ref, Resumed(b.path(), true, kPerTrial + 5));  // stopped mid-trial 2
}

TEST(RunRecorder, ResumedAfterTheWholeRunWasWrittenCutsItBackAndRewritesIt) {
  TempDir a, b;
  ExpectSame(Uninterrupted(a.path(), true), Resumed(b.path(), true, 2 * kPerTrial));
}

TEST(RunRecorder, ResumesWithoutSpikesBin) {
  TempDir a, b;
  const Files ref = Uninterrupted(a.path(), false);
  EXPECT_FALSE(std::filesystem::exists(a / "spikes.bin"));
  ExpectSame(ref, Resumed(b.path(), false, kPerTrial + 3));
}

TEST(RunRecorder, LoadStateRefusesAFileShorterThanTheCheckpointNamingIt) {
  TempDir d;
  std::vector<uint8_t> saved;
  {
    RunRecorder r = MakeRecorder(d.path(), true);
    Feed(r, 0, kPerTrial);
    state::StateWriter w;
    r.SaveState(w);
    saved = w.Take();
  }
  std::filesystem::resize_file(d / "trials.csv", 5);
  RunRecorder r = MakeRecorder(d.path(), true, true);
  state::StateReader reader(saved, "recorder state");
  try {
    r.LoadState(reader);
    FAIL() << "a cut trials.csv was accepted";
  } catch (const std::runtime_error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("trials.csv"), std::string::npos) << m;
    EXPECT_NE(m.find("has 5 bytes"), std::string::npos) << m;
  }
}

// --- TrialAccumulator ---------------------------------------------------------------------------

void FeedAccumulator(TrialAccumulator& acc, int64_t from, int64_t to) {
  for (int64_t n = from; n < to; ++n) {
    const double t = static_cast<double>(n) * 0.01;
    const std::vector<int64_t> counts{n % 5, (n * 3) % 7};
    acc.AddWindow(n, -5.0 * std::cos(2 * kPi * t), 3.0 * std::cos(2 * kPi * t - 0.2), counts);
  }
}

TEST(TrialAccumulator, StateRoundTripMidTrialContinuesBitIdentically) {
  const std::vector<RateGroup> groups{{"MF", 0, 0, 100}, {"CF", 5, 0, 200}};
  TrialAccumulator ref(groups, 100, 0.01, 1.0);
  FeedAccumulator(ref, 0, 300);

  TrialAccumulator first(groups, 100, 0.01, 1.0);
  FeedAccumulator(first, 0, 150);  // 1.5 trials: running sums of trial 2 in the state
  state::StateWriter w;
  first.SaveState(w);
  TrialAccumulator second(groups, 100, 0.01, 1.0);
  state::StateReader r(w.bytes(), "accumulator");
  second.LoadState(r);
  r.ExpectEnd();
  ASSERT_EQ(second.trials().size(), 1u);
  EXPECT_EQ(second.last().trial, 1);
  FeedAccumulator(second, 150, 300);

  ASSERT_EQ(second.trials().size(), 3u);
  for (std::size_t t = 0; t < 3; ++t) {
    EXPECT_EQ(second.trials()[t].trial, ref.trials()[t].trial);
    EXPECT_EQ(second.trials()[t].mae_rad_s, ref.trials()[t].mae_rad_s);
    EXPECT_EQ(second.trials()[t].vor_gain, ref.trials()[t].vor_gain);
    EXPECT_EQ(second.trials()[t].vor_phase_deg, ref.trials()[t].vor_phase_deg);
    EXPECT_EQ(second.trials()[t].rates_hz, ref.trials()[t].rates_hz);
  }
}

TEST(TrialAccumulator, LoadStateRefusesAStateWithAnotherNumberOfGroups) {
  TrialAccumulator two({{"MF", 0, 0, 100}, {"CF", 5, 0, 200}}, 100, 0.01, 1.0);
  FeedAccumulator(two, 0, 10);
  state::StateWriter w;
  two.SaveState(w);
  TrialAccumulator one({{"MF", 0, 0, 100}}, 100, 0.01, 1.0);
  state::StateReader r(w.bytes(), "accumulator");
  try {
    one.LoadState(r);
    FAIL() << "a 2-group state loaded into 1 group";
  } catch (const state::StateError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("'counts'"), std::string::npos) << m;
    EXPECT_NE(m.find("expected 1 elements, found 2 elements"), std::string::npos) << m;
  }
}

}  // namespace
}  // namespace vorloop::orchestrator
