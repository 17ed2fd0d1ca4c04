// docs/model.md Appendix B.1 and 3.5/3.6: the engine's membrane scheme (with the sub-step count of
// configs/brain/cerebellum.yaml) against an adaptive RK45 (Dormand-Prince, tol 1e-8) reference, for
// h = 0.5, 0.25 and 0.1 ms.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <random>
#include <vector>

#include "brain_server/fast_exp.h"
#include "brain_server/network_spec.h"
#include "brain_server/neurons.h"
#include "tests/brain/reference_neuron.h"

namespace vorloop::brain {
namespace {

using testing::ReferenceNeuron;

struct Trace {
  std::vector<double> v_mV;     // V at the end of every step
  std::vector<int64_t> spikes;  // spike steps
};

/// The membrane steps per grid step of the default network: the tests check the scheme as it runs.
int DefaultSubsteps() {
  static const int substeps =
      LoadNetworkSpec(std::string(VL_SOURCE_DIR) + "/configs/brain/cerebellum.yaml").substeps;
  return substeps;
}

/// Runs one engine neuron for n_steps with `events` (channel, weight) arriving at given steps.
Trace RunEngine(NeuronModel model, const LifParams& p, double h_ms, int64_t n_steps,
                const std::vector<testing::GridEvent>& events) {
  Population pop("n", model, 1, p, h_ms, DefaultSubsteps(), 4);
  StepSpikes out;
  out.Reserve(1);
  Trace tr;
  size_t next = 0;
  for (int64_t k = 0; k < n_steps; ++k) {
    while (next < events.size() && events[next].step == k) {
      pop.input().Slot(events[next].channel, k)[0] += events[next].w_nS;
      ++next;
    }
    pop.Evolve(k, out);
    if (out.count > 0) tr.spikes.push_back(k);
    tr.v_mV.push_back(pop.v_mV()[0]);
  }
  return tr;
}

Trace RunReference(NeuronModel model, const LifParams& p, double h_ms, int64_t n_steps,
                   const std::vector<testing::GridEvent>& events) {
  ReferenceNeuron ref(model, p, h_ms);
  Trace tr;
  size_t next = 0;
  for (int64_t k = 0; k < n_steps; ++k) {
    std::array<double, 3> jump{0, 0, 0};
    while (next < events.size() && events[next].step == k) {
      jump[static_cast<size_t>(events[next].channel)] += events[next].w_nS;
      ++next;
    }
    if (ref.Step(jump)) tr.spikes.push_back(k);
    tr.v_mV.push_back(ref.v_mV());
  }
  return tr;
}

struct Peak {
  double dv_mV;
  double t_ms;  // after arrival
};

Peak PeakAfter(const Trace& tr, int64_t arrival_step, double h_ms, double e_l) {
  Peak pk{-1e9, 0.0};
  for (size_t k = static_cast<size_t>(arrival_step); k < tr.v_mV.size(); ++k) {
    if (tr.v_mV[k] - e_l > pk.dv_mV) {
      pk.dv_mV = tr.v_mV[k] - e_l;
      pk.t_ms = static_cast<double>(static_cast<int64_t>(k) - arrival_step) * h_ms;
    }
  }
  return pk;
}

LifParams AtRest(NeuronModel m) {
  LifParams p = DefaultLifParams(m);
  p.V_init_mV = p.E_L_mV;  // Appendix B.1: from V = E_L, conductances 0
  return p;
}

struct PspCase {
  NeuronModel model;
  double w_nS;
  double expected_peak_mV;
  double expected_time_ms;
};

class PspTest : public ::testing::TestWithParam<double> {};

TEST_P(PspTest, SingleEventPeaksMatchReferenceAndSpec) {
  const double h = GetParam();
  const PspCase cases[] = {
      {NeuronModel::kIafCondAlpha, 0.6, 22.7, 3.5},     // B.1.1 GrC
      {NeuronModel::kIafCondExpCs, 0.005, 0.84, 3.0},   // B.1.3 PC
      {NeuronModel::kIafCondExpCos, 0.001, 13.3, 1.5},  // B.1.5 VN
  };
  for (const PspCase& c : cases) {
    const LifParams p = AtRest(c.model);
    const auto arrival = static_cast<int64_t>(std::llround(10.0 / h)) - 1;  // jump at t = 10 ms
    const int64_t n = arrival + static_cast<int64_t>(std::llround(30.0 / h));
    const std::vector<testing::GridEvent> ev{{arrival, 0, c.w_nS}};
    const Trace eng = RunEngine(c.model, p, h, n, ev);
    const Trace ref = RunReference(c.model, p, h, n, ev);
    const Peak pe = PeakAfter(eng, arrival, h, p.E_L_mV);
    const Peak pr = PeakAfter(ref, arrival, h, p.E_L_mV);
    SCOPED_TRACE(std::string(NeuronModelName(c.model)) + " h=" + std::to_string(h));
    EXPECT_TRUE(eng.spikes.empty());
    EXPECT_NEAR(pe.dv_mV, pr.dv_mV, 0.005 * pr.dv_mV);  // docs/model.md §3.6: < 0.5 %
    EXPECT_DOUBLE_EQ(pe.t_ms, pr.t_ms);
    // The grid-sampled reference agrees with the fine-step values of docs/model.md Appendix B.1 (1
    // %, and the peak time within one grid step).
    EXPECT_NEAR(pr.dv_mV, c.expected_peak_mV, 0.01 * c.expected_peak_mV + 0.002);
    EXPECT_NEAR(pr.t_ms, c.expected_time_ms, h + 1e-9);
  }
}

TEST_P(PspTest, TwoGrcEventsOneMsApartReachThreshold) {  // B.1.2
  const double h = GetParam();
  const LifParams p = AtRest(NeuronModel::kIafCondAlpha);
  const auto a = static_cast<int64_t>(std::llround(10.0 / h)) - 1;
  const auto b = a + static_cast<int64_t>(std::llround(1.0 / h));
  const std::vector<testing::GridEvent> ev{{a, 0, 0.6}, {b, 0, 0.6}};
  const int64_t n = a + static_cast<int64_t>(std::llround(30.0 / h));
  const Trace eng = RunEngine(NeuronModel::kIafCondAlpha, p, h, n, ev);
  const Trace ref = RunReference(NeuronModel::kIafCondAlpha, p, h, n, ev);
  ASSERT_EQ(eng.spikes.size(), 1u);
  EXPECT_EQ(eng.spikes, ref.spikes);
}

TEST_P(PspTest, PoissonDrivenSpikeStepsMatchReference) {
  const double h = GetParam();
  struct Drive {
    NeuronModel model;
    double w_ex, rate_ex_hz, w_in, rate_in_hz;
  };
  // Drives that make each model fire tens of spikes per second (B.1.4 for the PC: ~1 kHz of
  // 0.005 nS PF input reaches threshold; here 3 kHz).
  const Drive drives[] = {
      {NeuronModel::kIafCondAlpha, 0.6, 300.0, 0.2, 400.0},
      {NeuronModel::kIafCondExpCs, 0.005, 3000.0, 0.0, 0.0},
      {NeuronModel::kIafCondExpCos, 0.001, 1500.0, 0.02, 20.0},
  };
  std::mt19937_64 rng(12345);
  int64_t total = 0;
  int64_t mismatched = 0;
  for (const Drive& d : drives) {
    const LifParams p = AtRest(d.model);
    const auto n = static_cast<int64_t>(std::llround(2000.0 / h));  // 2 s
    std::vector<testing::GridEvent> ev;
    std::poisson_distribution<int> ex(d.rate_ex_hz * h * 1e-3);
    std::poisson_distribution<int> in(std::max(d.rate_in_hz * h * 1e-3, 1e-12));
    for (int64_t k = 0; k < n; ++k) {
      if (const int m = ex(rng)) ev.push_back({k, 0, m * d.w_ex});
      if (d.rate_in_hz > 0) {
        if (const int m = in(rng)) ev.push_back({k, 1, m * d.w_in});
      }
    }
    const Trace eng = RunEngine(d.model, p, h, n, ev);
    const Trace ref = RunReference(d.model, p, h, n, ev);
    SCOPED_TRACE(std::string(NeuronModelName(d.model)) + " h=" + std::to_string(h));
    EXPECT_GT(ref.spikes.size(), 20u);
    // docs/model.md §3.6.4: identical spike steps, allowing +-1 step in < 1 % of spikes.
    ASSERT_EQ(eng.spikes.size(), ref.spikes.size());
    for (size_t s = 0; s < eng.spikes.size(); ++s) {
      const int64_t diff = std::llabs(eng.spikes[s] - ref.spikes[s]);
      EXPECT_LE(diff, 1);
      mismatched += diff != 0;
    }
    total += static_cast<int64_t>(eng.spikes.size());
  }
  EXPECT_LT(static_cast<double>(mismatched), 0.01 * static_cast<double>(total));
}

// The third channel (cs / ts), which carries no conductance in the default network, takes the
// four-shape kernel: Poisson drive on channels ex and 3 against the reference.
TEST_P(PspTest, ThirdChannelSpikeStepsMatchReference) {
  const double h = GetParam();
  std::mt19937_64 rng(777);
  for (NeuronModel m : {NeuronModel::kIafCondExpCs, NeuronModel::kIafCondExpCos}) {
    const LifParams p = AtRest(m);
    const double w = m == NeuronModel::kIafCondExpCs ? 0.005 : 0.001;
    const auto n = static_cast<int64_t>(std::llround(1000.0 / h));  // 1 s
    std::poisson_distribution<int> ex(1500.0 * h * 1e-3);
    std::poisson_distribution<int> third(1500.0 * h * 1e-3);
    std::vector<testing::GridEvent> ev;
    for (int64_t k = 0; k < n; ++k) {
      if (const int c = ex(rng)) ev.push_back({k, 0, c * w});
      if (const int c = third(rng)) ev.push_back({k, 2, c * w});
    }
    const Trace eng = RunEngine(m, p, h, n, ev);
    const Trace ref = RunReference(m, p, h, n, ev);
    SCOPED_TRACE(std::string(NeuronModelName(m)) + " h=" + std::to_string(h));
    EXPECT_GT(ref.spikes.size(), 10u);
    EXPECT_EQ(eng.spikes, ref.spikes);
    double worst = 0.0;
    for (size_t k = 0; k < eng.v_mV.size(); ++k)
      worst = std::max(worst, std::fabs(eng.v_mV[k] - ref.v_mV[k]));
    EXPECT_LT(worst, 0.05);  // mV; the reset clamps both to the same value after every spike
  }
}

INSTANTIATE_TEST_SUITE_P(GridSteps, PspTest, ::testing::Values(0.5, 0.25, 0.1));

TEST(Neurons, VnShuntedByOnePcSpike) {  // B.1.6
  LifParams p = DefaultLifParams(NeuronModel::kIafCondExpCos);
  p.V_init_mV = -45.0;
  const double h = 0.1;
  const std::vector<testing::GridEvent> ev{{0, 1, 0.02}};  // jump at t = 0.1 ms
  const Trace eng = RunEngine(NeuronModel::kIafCondExpCos, p, h, 40, ev);
  const Trace ref = RunReference(NeuronModel::kIafCondExpCos, p, h, 40, ev);
  // ~1.05 ms after the event V is at -79.9 mV (docs/model.md §3.7).
  const size_t k = 11;  // 1.1 ms after the jump
  EXPECT_NEAR(ref.v_mV[k], -79.9, 0.15);
  EXPECT_NEAR(eng.v_mV[k], ref.v_mV[k], 0.05);
}

TEST(Neurons, RefractoryIsiIsThreeSteps) {  // B.1.7
  for (NeuronModel m :
       {NeuronModel::kIafCondAlpha, NeuronModel::kIafCondExpCs, NeuronModel::kIafCondExpCos}) {
    LifParams p = DefaultLifParams(m);
    p.I_e_pA = 1000.0 * p.g_L_nS * (p.V_th_mV - p.E_L_mV);  // far above threshold
    const Trace eng = RunEngine(m, p, 0.5, 200, {});
    ASSERT_GT(eng.spikes.size(), 10u) << NeuronModelName(m);
    for (size_t s = 1; s < eng.spikes.size(); ++s) {
      EXPECT_EQ(eng.spikes[s] - eng.spikes[s - 1], 3) << NeuronModelName(m);
    }
    EXPECT_EQ(eng.spikes, RunReference(m, p, 0.5, 200, {}).spikes);
  }
}

TEST(Neurons, AlphaInputAfterThresholdExpInputBefore) {
  // A jump at the end of step k never changes V at that grid point (docs/model.md §3.5 note): V
  // after the step of arrival equals the V without the event.
  for (NeuronModel m : {NeuronModel::kIafCondAlpha, NeuronModel::kIafCondExpCs}) {
    const LifParams p = AtRest(m);
    const double w = m == NeuronModel::kIafCondAlpha ? 0.5 : 0.005;  // sub-threshold
    const Trace with = RunEngine(m, p, 0.5, 30, {{10, 0, w}});
    const Trace without = RunEngine(m, p, 0.5, 30, {});
    EXPECT_EQ(with.v_mV[10], without.v_mV[10]);
    EXPECT_GT(with.v_mV[11], without.v_mV[11]);
  }
}

// The membrane kernels work on blocks of 8 neighbouring neurons (a block's quiet lanes are
// integrated and then discarded, the last partial block goes through a padded copy, a block of
// neurons at rest takes only the leak step). A neuron's trajectory must not depend on that: 21
// neurons (two full blocks and a partial one of 5); the first block is driven in bursts, all at
// once, so that it rests between them; in the rest some are driven, some never, some in bursts.
// Each is bit-identical to the same neuron alone in a population of one.
TEST(Neurons, ANeuronDoesNotDependOnItsNeighboursOrItsPlaceInTheArray) {
  constexpr int kSize = 21;
  constexpr int64_t kSteps = 4000;
  for (NeuronModel m :
       {NeuronModel::kIafCondAlpha, NeuronModel::kIafCondExpCs, NeuronModel::kIafCondExpCos}) {
    SCOPED_TRACE(NeuronModelName(m));
    const LifParams p = DefaultLifParams(m);
    const double w_ex =
        m == NeuronModel::kIafCondAlpha ? 0.6 : (m == NeuronModel::kIafCondExpCs ? 0.005 : 0.001);
    const double rate_khz = m == NeuronModel::kIafCondAlpha ? 0.3 : 3.0;
    std::mt19937_64 rng(4242);
    std::vector<std::vector<testing::GridEvent>> events(kSize);
    for (int i = 0; i < kSize; ++i) {
      if (i >= 8 && i % 3 == 1) continue;  // never driven
      const bool bursts = i < 8 || i % 3 == 2;
      std::poisson_distribution<int> ex(rate_khz * 0.5);
      for (int64_t k = 0; k < kSteps; ++k) {
        if (bursts && (k / 400) % 2 == 1) continue;  // 200 ms on, 200 ms off
        if (const int n = ex(rng)) events[static_cast<size_t>(i)].push_back({k, 0, n * w_ex});
      }
    }
    Population together("all", m, kSize, p, 0.5, DefaultSubsteps(), 4);
    std::vector<Population> alone;
    for (int i = 0; i < kSize; ++i) alone.emplace_back("one", m, 1, p, 0.5, DefaultSubsteps(), 4);
    StepSpikes out_all, out_one;
    out_all.Reserve(kSize);
    out_one.Reserve(1);
    std::vector<size_t> next(kSize, 0);
    int64_t spikes = 0;
    for (int64_t k = 0; k < kSteps; ++k) {
      for (int i = 0; i < kSize; ++i) {
        const auto& ev = events[static_cast<size_t>(i)];
        size_t& e = next[static_cast<size_t>(i)];
        for (; e < ev.size() && ev[e].step == k; ++e) {
          together.input().Slot(0, k)[i] += ev[e].w_nS;
          alone[static_cast<size_t>(i)].input().Slot(0, k)[0] += ev[e].w_nS;
        }
      }
      together.Evolve(k, out_all);
      std::vector<int32_t> fired;
      for (int i = 0; i < kSize; ++i) {
        alone[static_cast<size_t>(i)].Evolve(k, out_one);
        if (out_one.count > 0) fired.push_back(i);
        ASSERT_EQ(together.v_mV()[static_cast<size_t>(i)], alone[static_cast<size_t>(i)].v_mV()[0])
            << "neuron " << i << " step " << k;
        ASSERT_EQ(together.g_nS(Channel::kEx)[static_cast<size_t>(i)],
                  alone[static_cast<size_t>(i)].g_nS(Channel::kEx)[0])
            << "neuron " << i << " step " << k;
      }
      ASSERT_EQ(std::vector<int32_t>(out_all.index.begin(), out_all.index.begin() + out_all.count),
                fired)
          << "step " << k;
      spikes += out_all.count;
    }
    EXPECT_GT(spikes, 20);  // the drive makes the driven neurons fire
  }
}

TEST(Neurons, InitialConditions) {  // docs/model.md §3.2-3.4, Q22
  EXPECT_EQ(DefaultLifParams(NeuronModel::kIafCondAlpha).V_init_mV, -65.0);
  EXPECT_EQ(DefaultLifParams(NeuronModel::kIafCondExpCs).V_init_mV, -70.0);
  EXPECT_EQ(DefaultLifParams(NeuronModel::kIafCondExpCos).V_init_mV, -70.0);
  Population grc("GrC", NeuronModel::kIafCondAlpha, 3, DefaultLifParams(NeuronModel::kIafCondAlpha),
                 0.5, 10, 4);
  for (double v : grc.v_mV()) EXPECT_EQ(v, -65.0);
}

TEST(Neurons, ParrotEmitsOneEventWithMultiplicity) {  // docs/model.md §3.1
  Population parrot("MF", NeuronModel::kParrot, 2, LifParams{}, 0.5, 10, 4);
  StepSpikes out;
  out.Reserve(2);
  parrot.input().Slot(0, 5)[1] += 3.0;
  parrot.Evolve(5, out);
  ASSERT_EQ(out.count, 1);
  EXPECT_EQ(out.index[0], 1);
  EXPECT_EQ(out.multiplicity[0], 3);
  parrot.Evolve(6, out);
  EXPECT_EQ(out.count, 0);
}

TEST(Neurons, FastExpMatchesStdExp) {
  double worst = 0.0;
  for (double x = -700.0; x <= 0.0; x += 0.0137) {
    const double rel = std::fabs(ExpNonPositive(x) - std::exp(x)) / std::exp(x);
    worst = std::max(worst, rel);
  }
  EXPECT_LT(worst, 1e-15);
  EXPECT_EQ(ExpNonPositive(0.0), 1.0);
}

TEST(Neurons, ParamsValidation) {
  LifParams p;
  EXPECT_EQ(p.Validate(), "");
  p.V_reset_mV = -30.0;
  EXPECT_NE(p.Validate().find("V_reset_mV"), std::string::npos);
  p = LifParams{};
  p.C_m_pF = 0.0;
  EXPECT_NE(p.Validate().find("C_m_pF"), std::string::npos);
}

}  // namespace
}  // namespace vorloop::brain
