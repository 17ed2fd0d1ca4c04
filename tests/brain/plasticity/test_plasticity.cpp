// docs/model.md Appendix B.2 protocols for the two plasticity rules, the docs/model.md §5.4 cut-off
// and switches, and the equality of the optimised implementation with the literal per-synapse
// algorithm (reference_rules.h).
#include <atomic>
#include <cmath>
#include <cstdlib>
#include <new>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "brain_server/plasticity/plasticity.h"
#include "tests/brain/plasticity/reference_rules.h"
#include "tests/common/alloc_counter.h"

namespace vorloop::brain {
namespace {

using testing::RefMfVn;
using testing::RefPfPc;
using vorloop::test::AllocationCount;
using vorloop::test::CountAllocations;

constexpr double kH = 0.5;  // ms per tick
int64_t Tick(double t_ms) { return std::llround(t_ms / kH); }

CsrTopology OneSynapse() { return CsrTopology{{0, 1}, {0}}; }

// Independent closed form of docs/model.md §5.1: K_PF(Δ) = F e^{−βΔ} sin^n(βΔ) for Δ > 0.
double KpfClosedForm(double delta_ms, int n = 10, double peak_ms = 100.0) {
  if (delta_ms <= 0) return 0.0;
  const double beta = std::atan(static_cast<double>(n)) / peak_ms;
  const double f = 1.0 / (std::exp(-std::atan(static_cast<double>(n))) *
                          std::pow(std::sin(std::atan(static_cast<double>(n))), n));
  return f * std::exp(-beta * delta_ms) * std::pow(std::sin(beta * delta_ms), n);
}
double KcosClosedForm(double delta_ms, double n, double tau_ms) {
  const double c = std::cos(1.5708 * delta_ms / tau_ms);
  return std::exp(-n * delta_ms / tau_ms) * c * c;
}

// ---- PF–PC
// -------------------------------------------------------------------------------------------

// B.2.1: one PF spike at t_j, a CS stamp at 1000 ms, a probe PF spike at 1500 ms. The probe applies
// the pending LTP (+A+) and the pairing LTD −A−·K_PF(1000 − t_j).
double PfPcPairingChange(double t_j_ms) {
  const PfPcParams p;
  PfPcPlasticity rule(p, OneSynapse(), 1, 0.005);
  const int64_t tj = Tick(t_j_ms), tau = Tick(1000.0), probe = Tick(1500.0);
  if (tj < tau) {
    rule.OnPreSpike(0, tj, 1);
    rule.RecordComplexSpike(0, tau);
  } else {
    rule.RecordComplexSpike(0, tau);
    rule.OnPreSpike(0, tj, 1);
  }
  const double w = rule.OnPreSpike(0, probe, 1)[0];
  EXPECT_EQ(rule.rejected_calls(), 0);
  return w - (0.005 + p.a_plus);  // the same sum the rule forms, so "no pairing term" is exactly 0
}

TEST(PfPcPlasticity, PairingKernelMatchesClosedForm) {
  const PfPcParams p;
  for (double delta = 0.5; delta <= 600.0; delta += 0.5) {
    const double expected = -p.a_minus * KpfClosedForm(delta);
    EXPECT_NEAR(PfPcPairingChange(1000.0 - delta), expected, 1e-15) << "delta " << delta;
  }
  EXPECT_NEAR(PfPcPairingChange(900.0), -p.a_minus, 1e-15);  // peak at Δ = 100 ms, value −A−
}

TEST(PfPcPlasticity, NoLtdForPfSpikesAtOrAfterTheComplexSpike) {
  for (double t_j : {1000.0, 1000.5, 1100.0, 1400.0}) EXPECT_EQ(PfPcPairingChange(t_j), 0.0) << t_j;
}

TEST(PfPcPlasticity, KernelShape) {
  const PfPcParams p;
  PfPcPlasticity rule(p, OneSynapse(), 1, 0.005);
  EXPECT_NEAR(rule.Kernel(Tick(100.0)), 1.0, 1e-12);
  EXPECT_EQ(rule.Kernel(0), 0.0);
  EXPECT_EQ(rule.Kernel(-3), 0.0);
  // Half-maximum crossings at ≈ 75.4 ms and ≈ 125.2 ms (between grid points).
  EXPECT_LT(rule.Kernel(Tick(75.0)), 0.5);
  EXPECT_GT(rule.Kernel(Tick(75.5)), 0.5);
  EXPECT_GT(rule.Kernel(Tick(125.0)), 0.5);
  EXPECT_LT(rule.Kernel(Tick(125.5)), 0.5);
  // First zero at π/β = 213.55 ms, second lobe peak 0.0432 at ≈ 313.5 ms.
  EXPECT_LT(rule.Kernel(Tick(213.5)), 1e-12);
  EXPECT_NEAR(rule.Kernel(Tick(313.5)), 0.0432, 2e-4);
  double lobe2 = 0;
  for (double d = 250; d < 400; d += 0.5) lobe2 = std::max(lobe2, rule.Kernel(Tick(d)));
  EXPECT_NEAR(lobe2, std::exp(-M_PI), 1e-3);
}

TEST(PfPcPlasticity, LtpIsNMinusOneQuanta) {
  const PfPcParams p;
  PfPcPlasticity rule(p, OneSynapse(), 1, 0.005);
  double w = 0;
  for (int i = 1; i <= 50; ++i) w = rule.OnPreSpike(0, Tick(20.0 * i), 1)[0];
  EXPECT_NEAR(w, 0.005 + 49 * p.a_plus, 1e-15);
}

TEST(PfPcPlasticity, ClipsAtBothBounds) {
  PfPcParams p;
  PfPcPlasticity up(p, OneSynapse(), 1, 0.0099);
  double w = 0;
  for (int i = 1; i <= 20; ++i) w = up.OnPreSpike(0, Tick(10.0 * i), 1)[0];
  EXPECT_EQ(w, p.w_max_nS);
  // Strong LTD: each CS at 100 ms after a PF spike removes A− = 8e-5, from 1e-4.
  p.a_plus = 0.0;
  PfPcPlasticity down(p, OneSynapse(), 1, 1e-4);
  for (int i = 0; i < 5; ++i) {
    down.OnPreSpike(0, Tick(1000.0 * i + 10.0), 1);
    down.RecordComplexSpike(0, Tick(1000.0 * i + 110.0));
  }
  EXPECT_EQ(down.OnPreSpike(0, Tick(6000.0), 1)[0], p.w_min_nS);
}

TEST(PfPcPlasticity, CutOffMakesStaleTracesExactlyZero) {
  const PfPcParams p;
  PfPcPlasticity probe(p, OneSynapse(), 1, 0.005);
  const int64_t cut = probe.cutoff_ticks();
  EXPECT_EQ(cut, 2719);  // 20/β = 1359.50 ms
  EXPECT_EQ(probe.Kernel(cut + 1), 0.0);
  EXPECT_GT(probe.Kernel(cut), 0.0);
  for (int64_t lag : {cut, cut + 1}) {
    PfPcPlasticity rule(p, OneSynapse(), 1, 0.005);
    rule.OnPreSpike(0, 100, 1);
    rule.RecordComplexSpike(0, 100 + lag);
    const double dw = rule.OnPreSpike(0, 100 + lag + 4000, 1)[0] - (0.005 + p.a_plus);
    if (lag > cut) {
      EXPECT_EQ(dw, 0.0);
    } else {
      EXPECT_LT(dw, 0.0);
    }
  }
}

TEST(PfPcPlasticity, MultiplicityCountsOnlyWhenSwitchedOn) {
  PfPcParams p;
  for (bool counts : {false, true}) {
    p.counts_multiplicity = counts;
    PfPcPlasticity rule(p, OneSynapse(), 1, 0.005);
    rule.OnPreSpike(0, Tick(900.0), 3);
    rule.RecordComplexSpike(0, Tick(1000.0));
    const double dw = rule.OnPreSpike(0, Tick(1500.0), 1)[0] - 0.005;
    const int k = counts ? 3 : 1;
    EXPECT_NEAR(dw, k * p.a_plus - k * p.a_minus, 1e-15) << counts;
  }
}

TEST(PfPcPlasticity, RejectsBadParametersWithFieldAndValue) {
  PfPcParams p;
  p.exponent = 7;
  try {
    p.Validate();
    FAIL() << "no throw";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("exponent"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("7"), std::string::npos) << e.what();
  }
  p = PfPcParams{};
  p.w_max_nS = -1;
  EXPECT_THROW(p.Validate(), std::invalid_argument);
  EXPECT_THROW(PfPcPlasticity(PfPcParams{}, CsrTopology{{0, 1}, {3}}, 2, 0.005),
               std::invalid_argument);
  EXPECT_THROW(PfPcPlasticity(PfPcParams{}, OneSynapse(), 1, 0.5), std::invalid_argument);
}

TEST(PfPcPlasticity, ContractViolationsAreCountedNotApplied) {
  PfPcPlasticity rule(PfPcParams{}, OneSynapse(), 1, 0.005);
  rule.OnPreSpike(0, 100, 1);
  rule.OnPreSpike(0, 50, 1);        // earlier than the last spike
  rule.RecordComplexSpike(3, 200);  // no such PC
  rule.RecordComplexSpike(0, 300);
  rule.RecordComplexSpike(0, 200);  // stamps must not go back
  rule.OnPreSpike(0, 250, 1);       // earlier than latest stamp − 1
  EXPECT_TRUE(rule.OnPreSpike(7, 400, 1).empty());
  EXPECT_EQ(rule.rejected_calls(), 5);
  EXPECT_EQ(rule.weights()[0], 0.005);
}

TEST(PfPcPlasticity, EmulatedLutsStayWithinTableError) {
  PfPcParams p;
  p.emulate_luts = true;
  PfPcPlasticity lut(p, OneSynapse(), 1, 0.005);
  PfPcPlasticity exact(PfPcParams{}, OneSynapse(), 1, 0.005);
  double max_rel = 0, sum_rel = 0;
  int n = 0;
  // Lags 60..150 ms (K > 0.05), away from the float cancellation of the Fourier sum near its zeros.
  for (int64_t lag = 120; lag <= 300; ++lag) {
    const double rel = (exact.Kernel(lag) - lut.Kernel(lag)) / exact.Kernel(lag);
    max_rel = std::max(max_rel, std::abs(rel));
    sum_rel += rel;
    ++n;
  }
  // The floor-quantised exp under-estimates by < 0.244 % (0.12 % on average); sin^10 adds little.
  EXPECT_LT(max_rel, 0.003);
  EXPECT_GT(sum_rel / n, 0.0005);
  EXPECT_LT(sum_rel / n, 0.002);
}

// ---- MF–VN
// -------------------------------------------------------------------------------------------

// One MF spike at t_j, one teaching stamp at 1000 ms, probe MF spike at 2000 ms; returns Δw − A+
// (the pairing term), and checks every MF spike but the last adds A+.
double MfVnPairingChange(double t_j_ms, const MfVnParams& p) {
  MfVnPlasticity rule(p, OneSynapse(), 1, 0.001);
  const int64_t tj = Tick(t_j_ms), tau = Tick(1000.0);
  if (tj < tau) {
    rule.OnPreSpike(0, tj, 1);
    rule.RecordTeaching(0, tau);
  } else {
    rule.RecordTeaching(0, tau);
    rule.OnPreSpike(0, tj, 1);
  }
  const double w = rule.OnPreSpike(0, Tick(2000.0), 1)[0];
  EXPECT_EQ(rule.rejected_calls(), 0);
  return w - (0.001 + p.a_plus);
}

TEST(MfVnPlasticity, MfBeforeTeachingKernel) {
  const MfVnParams p;
  for (double lag = 0.5; lag <= 60.0; lag += 0.5) {
    const double expected = lag <= 50.0 ? -p.a_minus * KcosClosedForm(lag, 2.0, 5.0) : 0.0;
    EXPECT_NEAR(MfVnPairingChange(1000.0 - lag, p), expected, 1e-17) << lag;
  }
  EXPECT_NEAR(MfVnPairingChange(995.0, p), 0.0, 1e-16);  // zero at 5 ms lag
}

TEST(MfVnPlasticity, TeachingBeforeMfKernel) {
  const MfVnParams p;
  for (double lag = 0.5; lag <= 120.0; lag += 0.5) {
    const double expected = lag <= 100.0 ? -p.a_minus * KcosClosedForm(lag, 2.0, 10.0) : 0.0;
    EXPECT_NEAR(MfVnPairingChange(1000.0 + lag, p), expected, 1e-17) << lag;
  }
  EXPECT_NEAR(MfVnPairingChange(1010.0, p), 0.0, 1e-16);  // zero at 10 ms lag
}

TEST(MfVnPlasticity, ZeroLagPairsAreExcluded) {
  EXPECT_EQ(MfVnPairingChange(1000.0, MfVnParams{}), 0.0);
}

TEST(MfVnPlasticity, EveryMfSpikeButTheLastAddsAPlus) {
  const MfVnParams p;
  MfVnPlasticity rule(p, OneSynapse(), 1, 0.001);
  double w = 0;
  for (int i = 1; i <= 30; ++i) w = rule.OnPreSpike(0, Tick(3.0 * i), 1)[0];
  EXPECT_NEAR(w, 0.001 + 29 * p.a_plus, 1e-16);
}

TEST(MfVnPlasticity, ClipsAtBothBounds) {
  MfVnParams p;
  p.a_plus = 1e-3;
  MfVnPlasticity up(p, OneSynapse(), 1, 0.001);
  double w = 0;
  for (int i = 1; i <= 20; ++i) w = up.OnPreSpike(0, Tick(3.0 * i), 1)[0];
  EXPECT_EQ(w, p.w_max_nS);
  p = MfVnParams{};
  p.a_minus = 1e-3;
  MfVnPlasticity down(p, OneSynapse(), 1, 0.001);
  for (int i = 0; i < 5; ++i) {
    down.OnPreSpike(0, Tick(200.0 * i + 10.0), 1);
    down.RecordTeaching(0, Tick(200.0 * i + 10.5));
  }
  EXPECT_EQ(down.OnPreSpike(0, Tick(2000.0), 1)[0], p.w_min_nS);
}

TEST(MfVnPlasticity, CutOffsAt50And100Ms) {
  MfVnPlasticity rule(MfVnParams{}, OneSynapse(), 1, 0.001);
  EXPECT_EQ(rule.cutoff_pre_ticks(), 100);   // 20·τ_s/n_s = 50 ms
  EXPECT_EQ(rule.cutoff_post_ticks(), 200);  // 20·τ_v/n_v = 100 ms
  EXPECT_EQ(rule.KernelPre(101), 0.0);
  EXPECT_GT(rule.KernelPre(100), 0.0);
  EXPECT_EQ(rule.KernelPost(201), 0.0);
  rule.RecordTeaching(0, 1000);
  EXPECT_GT(rule.TeachingTrace(0, 1200), 0.0);
  EXPECT_EQ(rule.TeachingTrace(0, 1201), 0.0);
  EXPECT_EQ(rule.TeachingTrace(0, 1000), 0.0);  // strictly earlier snapshots only
}

TEST(MfVnPlasticity, PreSideLtdSwitchOff) {
  MfVnParams p;
  p.mfvn_pre_side_ltd = false;
  EXPECT_EQ(MfVnPairingChange(999.0, p), 0.0);
  EXPECT_EQ(MfVnPairingChange(980.0, p), 0.0);
  EXPECT_NEAR(MfVnPairingChange(1002.0, p), -p.a_minus * KcosClosedForm(2.0, 2.0, 10.0), 1e-17);
}

TEST(MfVnPlasticity, MultiplicityCountsOnlyWhenSwitchedOn) {
  MfVnParams p;
  for (bool counts : {false, true}) {
    p.counts_multiplicity = counts;
    MfVnPlasticity rule(p, OneSynapse(), 1, 0.001);
    rule.OnPreSpike(0, Tick(999.0), 2);
    rule.RecordTeaching(0, Tick(1000.0));
    const double w = rule.OnPreSpike(0, Tick(2000.0), 1)[0];
    const int k = counts ? 2 : 1;
    EXPECT_NEAR(w - 0.001, k * p.a_plus - p.a_minus * k * KcosClosedForm(1.0, 2.0, 5.0), 1e-16);
  }
}

TEST(MfVnPlasticity, EmulatedLutQuantisesExpZero) {
  MfVnParams p;
  p.emulate_luts = true;
  MfVnPlasticity rule(p, OneSynapse(), 1, 0.001);
  EXPECT_NEAR(rule.KernelPre(0), 0.99878, 1e-5);
  EXPECT_EQ(rule.KernelPre(101), 0.0);
}

TEST(MfVnPlasticity, RejectsBadParameters) {
  MfVnParams p;
  p.tau_s_ms = 0;
  try {
    p.Validate();
    FAIL() << "no throw";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("tau_s_ms"), std::string::npos) << e.what();
  }
  p = MfVnParams{};
  p.w_min_nS = 0.01;
  EXPECT_THROW(p.Validate(), std::invalid_argument);
}

// ---- optimised == literal on random trains
// -----------------------------------------------------------

// With `multapses`, a pair gets a second synapse with probability 1/2 (that forces the sparse
// path).
CsrTopology RandomTopology(int n_pre, int n_post, double p_connect, std::mt19937_64& rng,
                           bool multapses = false) {
  std::bernoulli_distribution connect(p_connect), twice(0.5);
  CsrTopology topo;
  topo.row_begin.push_back(0);
  for (int i = 0; i < n_pre; ++i) {
    for (int j = 0; j < n_post; ++j) {
      if (connect(rng)) {
        topo.post.push_back(j);
        if (multapses && twice(rng)) topo.post.push_back(j);
      }
    }
    topo.row_begin.push_back(static_cast<int32_t>(topo.post.size()));
  }
  return topo;
}

// Per-step schedule of the brain: stamps of step k (tick k+2) first, then the pre spikes of step k
// (tick k+1). Pre rates are mixed (some neurons nearly silent, so windows close and cut-offs
// trigger). Stamps come in bursts with repeats. Returns the max |w_opt − w_ref| over all
// transmitted rows and the final weights.
template <typename Opt, typename Ref, typename Record>
double CompareOnRandomTrains(Opt& opt, Ref& ref, int n_pre, int n_post, double rate_teach_hz,
                             int64_t steps, bool multiplicity, Record record, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::vector<double> rate_hz(static_cast<size_t>(n_pre));
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (auto& r : rate_hz) r = u(rng) < 0.3 ? 0.4 : 5.0 + 60.0 * u(rng);
  double max_diff = 0;
  for (int64_t k = 0; k < steps; ++k) {
    for (int32_t post = 0; post < n_post; ++post) {
      if (u(rng) < rate_teach_hz * kH * 1e-3) {
        const int reps = u(rng) < 0.05 ? 2 : 1;
        for (int r = 0; r < reps; ++r) record(post, k + 2);
      }
    }
    for (int32_t pre = 0; pre < n_pre; ++pre) {
      if (u(rng) < rate_hz[static_cast<size_t>(pre)] * kH * 1e-3) {
        const int mult = multiplicity && u(rng) < 0.2 ? 1 + static_cast<int>(3 * u(rng)) : 1;
        const auto a = opt.OnPreSpike(pre, k + 1, mult);
        const auto b = ref.OnPreSpike(pre, k + 1, mult);
        EXPECT_EQ(a.size(), b.size());
        for (size_t j = 0; j < a.size() && j < b.size(); ++j)
          max_diff = std::max(max_diff, std::abs(a[j] - b[j]));
      }
    }
  }
  // weights() may already hold changes that the literal rule applies only at the next spike (closed
  // windows, see README): flush both with one late spike per presynaptic neuron and compare what
  // they send.
  for (int32_t pre = 0; pre < n_pre; ++pre) {
    const auto a = opt.OnPreSpike(pre, steps + 20000, 1);
    const auto b = ref.OnPreSpike(pre, steps + 20000, 1);
    for (size_t j = 0; j < a.size() && j < b.size(); ++j) {
      max_diff = std::max(max_diff, std::abs(a[j] - b[j]));
    }
  }
  EXPECT_EQ(opt.rejected_calls(), 0);
  return max_diff;
}

// Tolerance: the two differ only by rounding and by where the cut-off acts (the literal per-synapse
// trace can keep an e^{-20}-sized remainder across a long gap split by teaching stamps; here it is
// 0, see README).
constexpr double kWeightTol = 1e-10;

TEST(PfPcPlasticity, OptimisedEqualsLiteralOnRandomTrainsWithClipping) {
  for (int variant = 0; variant < 3; ++variant) {
    const bool counts = variant == 1;
    const bool multapses = variant == 2;
    PfPcParams p;
    p.a_plus = 4e-4;  // strong rates so that both clips are active
    p.a_minus = 2e-3;
    p.counts_multiplicity = counts;
    std::mt19937_64 rng(7 + variant);
    const int n_pre = 30, n_post = 6;
    const CsrTopology topo = RandomTopology(n_pre, n_post, 0.6, rng, multapses);
    PfPcPlasticity opt(p, topo, n_post, 0.005);
    EXPECT_EQ(opt.uses_stamp_log(), !multapses);
    RefPfPc ref(p, topo, n_post, 0.005);
    auto record = [&](int32_t post, int64_t tick) {
      opt.RecordComplexSpike(post, tick);
      ref.RecordComplexSpike(post, tick);
    };
    const double diff =
        CompareOnRandomTrains(opt, ref, n_pre, n_post, 8.0, 40000, counts, record, 11 + variant);
    EXPECT_LT(diff, kWeightTol) << variant;
    int at_min = 0, at_max = 0;
    for (double w : opt.weights()) {
      at_min += w == p.w_min_nS;
      at_max += w == p.w_max_nS;
    }
    EXPECT_GT(at_min + at_max, 0);  // clipping was exercised
  }
}

TEST(MfVnPlasticity, OptimisedEqualsLiteralOnRandomTrainsWithClipping) {
  for (int variant = 0; variant < 4; ++variant) {
    MfVnParams p;
    p.a_plus = 2e-5;
    p.a_minus = 4e-4;
    p.mfvn_pre_side_ltd = variant != 1;
    p.counts_multiplicity = variant == 2;
    std::mt19937_64 rng(100 + variant);
    const int n_pre = 20, n_post = 8;
    const CsrTopology topo = RandomTopology(n_pre, n_post, 0.7, rng, variant == 3);
    MfVnPlasticity opt(p, topo, n_post, 0.001);
    EXPECT_EQ(opt.uses_stamp_log(), variant == 0 || variant == 2);
    RefMfVn ref(p, topo, n_post, 0.001);
    auto record = [&](int32_t post, int64_t tick) {
      opt.RecordTeaching(post, tick);
      ref.RecordTeaching(post, tick);
    };
    const double diff = CompareOnRandomTrains(opt, ref, n_pre, n_post, 40.0, 20000, variant == 2,
                                              record, 200 + variant);
    EXPECT_LT(diff, kWeightTol) << variant;
    int clipped = 0;
    for (double w : opt.weights()) clipped += (w == p.w_min_nS) + (w == p.w_max_nS);
    EXPECT_GT(clipped, 0) << variant;
  }
}

// ---- no allocation in steady state
// -------------------------------------------------------------------

TEST(Plasticity, NoAllocationInRecordOrOnPreSpike) {
  std::mt19937_64 rng(5);
  const CsrTopology topo = RandomTopology(200, 50, 1.0, rng);
  const CsrTopology multi = RandomTopology(200, 50, 0.5, rng, true);
  PfPcPlasticity pf(PfPcParams{}, topo, 50, 0.005);
  MfVnPlasticity mf(MfVnParams{}, topo, 50, 0.001);
  PfPcPlasticity pf_sparse(PfPcParams{}, multi, 50, 0.005);
  MfVnPlasticity mf_sparse(MfVnParams{}, multi, 50, 0.001);
  ASSERT_TRUE(pf.uses_stamp_log() && mf.uses_stamp_log());
  ASSERT_FALSE(pf_sparse.uses_stamp_log() || mf_sparse.uses_stamp_log());
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const int64_t steps = 20000;
  std::vector<uint8_t> spike(static_cast<size_t>(steps) *
                             250);  // drawn up front: the loop allocates nothing
  for (auto& s : spike) s = u(rng) < 0.01;
  CountAllocations(true);
  double sink = 0;
  for (int64_t k = 0; k < steps; ++k) {
    const uint8_t* row = &spike[static_cast<size_t>(k) * 250];
    for (int post = 0; post < 50; ++post) {
      if (row[200 + post]) {
        pf.RecordComplexSpike(post, k + 2);
        mf.RecordTeaching(post, k + 2);
        pf_sparse.RecordComplexSpike(post, k + 2);
        mf_sparse.RecordTeaching(post, k + 2);
      }
    }
    for (int pre = 0; pre < 200; ++pre) {
      if (row[pre]) {
        sink += pf.OnPreSpike(pre, k + 1, 1)[0];
        sink += mf.OnPreSpike(pre, k + 1, 1)[0];
        sink += pf_sparse.OnPreSpike(pre, k + 1, 1).size();
        sink += mf_sparse.OnPreSpike(pre, k + 1, 1).size();
      }
    }
  }
  CountAllocations(false);
  EXPECT_EQ(AllocationCount(), 0);
  EXPECT_GT(sink, 0.0);
  EXPECT_EQ(pf.rejected_calls() + mf.rejected_calls(), 0);
  EXPECT_EQ(pf_sparse.rejected_calls() + mf_sparse.rejected_calls(), 0);
}

}  // namespace
}  // namespace vorloop::brain
