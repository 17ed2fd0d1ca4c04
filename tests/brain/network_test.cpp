// Network-level tests: connectivity of the default network (docs/model.md §4.1–§4.3), devices
// (§6.4, §6.5), delays and configuration errors. Full-network runs are in system_test.cpp (label
// slow).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <map>
#include <set>

#include "brain_server/network.h"
#include "brain_server/network_spec.h"
#include "common/config.h"

namespace vorloop::brain {
namespace {

const std::string kCerebellum = std::string(VL_SOURCE_DIR) + "/configs/brain/cerebellum.yaml";

NetworkSpec CerebellumSpec() { return LoadNetworkSpec(kCerebellum); }

NetworkSpec SpecFromYaml(const std::string& yaml) {
  return ReadNetworkSpec(ConfigNode::LoadString(yaml, "test.yaml"));
}

int ProjectionIndex(const Network& net, const std::string& name) {
  for (int j = 0; j < net.num_projections(); ++j) {
    if (net.projection(j).spec.name == name) return j;
  }
  return -1;
}

TEST(Connectivity, SpecTableCounts) {
  Network net(CerebellumSpec());
  EXPECT_EQ(net.num_neurons(), 2800);
  EXPECT_EQ(net.num_synapses(), 430560);
  const std::map<std::string, int64_t> expected = {
      {"mf_goc", 100}, {"mf_grc", 1980}, {"goc_grc", 7880}, {"pf_pc", 400000},
      {"io_pc", 200},  {"mf_vn", 20000}, {"pc_vn", 200},    {"pc_vn_teaching", 200}};
  for (const auto& [name, count] : expected) {
    const int j = ProjectionIndex(net, name);
    ASSERT_GE(j, 0) << name;
    EXPECT_EQ(net.projection(j).Count(), count) << name;
  }
}

NetworkSpec WindowsOnly(bool connect_mf0) {
  std::string yaml = R"(
populations:
  - {name: MF, model: parrot, size: 100}
  - {name: GoC, model: iaf_cond_alpha, size: 100}
  - {name: GrC, model: iaf_cond_alpha, size: 2000}
projections:
  - {name: mf_grc, pre: MF, post: GrC, connect: mf_window, weight_uniform_nS: [0.48, 0.72],
     delay_uniform_ms: [1.0, 10.0], window: {block: 20, flank: 40, connect_mf0_to_grc: MF0}}
  - {name: goc_grc, pre: GoC, post: GrC, connect: goc_window, receptor: inhibitory,
     weight_uniform_nS: [0.16, 0.24], delay_uniform_ms: [1.0, 10.0]}
)";
  yaml.replace(yaml.find("MF0"), 3, connect_mf0 ? "true" : "false");
  return SpecFromYaml(yaml);
}

TEST(Connectivity, MfAndGolgiWindows) {  // docs/model.md §4.2
  Network net(WindowsOnly(false));
  const Projection& mf = net.projection(0);
  const Projection& goc = net.projection(1);
  EXPECT_EQ(mf.Count(), 1980);
  EXPECT_EQ(goc.Count(), 7880);
  EXPECT_EQ(mf.row_begin[1] - mf.row_begin[0], 0);  // MF 0 projects to no GrC
  std::vector<int> exc_in(2000, 0), inh_in(2000, 0);
  for (int i = 0; i < 100; ++i) {
    for (int32_t e = mf.row_begin[i]; e < mf.row_begin[i + 1]; ++e) {
      const int j = mf.post[e];
      EXPECT_EQ(j / 20, i);  // MF i -> block i only
      ++exc_in[j];
    }
    const int fan_out = goc.row_begin[i + 1] - goc.row_begin[i];
    EXPECT_EQ(fan_out, (i == 0 || i == 99) ? 40 : (i == 1 || i == 98) ? 60 : 80) << "GoC " << i;
    for (int32_t e = goc.row_begin[i]; e < goc.row_begin[i + 1]; ++e) {
      const int b = goc.post[e] / 20;
      EXPECT_TRUE(b == i - 2 || b == i - 1 || b == i + 1 || b == i + 2)
          << "GoC " << i << " block " << b;
      ++inh_in[goc.post[e]];
    }
  }
  for (int j = 0; j < 2000; ++j) {
    EXPECT_EQ(exc_in[j], j < 20 ? 0 : 1) << j;
    const int b = j / 20;
    EXPECT_EQ(inh_in[j], (b == 0 || b == 99) ? 2 : (b == 1 || b == 98) ? 3 : 4) << j;
  }
  Network with_mf0(WindowsOnly(true));
  EXPECT_EQ(with_mf0.projection(0).Count(), 2000);
}

TEST(Connectivity, WeightAndDelayDistributions) {  // docs/model.md §4.3
  Network net(WindowsOnly(false));
  std::map<int, int> delay_hist;
  int64_t n = 0;
  for (int j = 0; j < 2; ++j) {
    const Projection& p = net.projection(j);
    const double lo = j == 0 ? 0.48 : 0.16;
    const double hi = j == 0 ? 0.72 : 0.24;
    double sum = 0;
    for (double w : p.weight_nS) {
      EXPECT_GE(w, lo);
      EXPECT_LT(w, hi);
      sum += w;
    }
    EXPECT_NEAR(sum / p.weight_nS.size(), 0.5 * (lo + hi), 0.01 * (hi - lo) * 3);
    for (int16_t d : p.delay_steps) {
      ++delay_hist[d];
      ++n;
    }
  }
  // D = floor(2 d + 0.5) for d ~ U[1, 10): 2..20 steps, 1/36 at the ends, 1/18 inside.
  EXPECT_EQ(delay_hist.begin()->first, 2);
  EXPECT_EQ(delay_hist.rbegin()->first, 20);
  EXPECT_EQ(delay_hist.size(), 19u);
  for (const auto& [d, c] : delay_hist) {
    const double p = (d == 2 || d == 20) ? 1.0 / 36 : 1.0 / 18;
    const double sd = std::sqrt(n * p * (1 - p));
    EXPECT_NEAR(c, n * p, 4.5 * sd) << "delay " << d;
  }
  // Different master seeds give different draws; the same seed the same ones.
  NetworkSpec s2 = WindowsOnly(false);
  s2.seed = 99;
  Network other(s2);
  EXPECT_NE(other.projection(0).weight_nS, net.projection(0).weight_nS);
  Network same(WindowsOnly(false));
  EXPECT_EQ(same.projection(0).weight_nS, net.projection(0).weight_nS);
  EXPECT_EQ(same.projection(1).delay_steps, net.projection(1).delay_steps);
}

NetworkSpec PoissonOnly(double h_ms = 0.5) {
  return SpecFromYaml("simulation: {h_ms: " + std::to_string(h_ms) + R"(}
populations:
  - {name: P, model: parrot, size: 4}
devices:
  poisson:
    - {name: src, target: P, relay_delay_ms: 0.5, delay_ms: 1.0}
)");
}

NetworkSpec FixedIndegreeSpec(int n_pre, int n_post, int indegree, uint64_t seed) {
  return SpecFromYaml(
      "simulation: {seed: " + std::to_string(seed) +
      "}\npopulations:\n  - {name: A, model: parrot, size: " + std::to_string(n_pre) +
      "}\n  - {name: B, model: iaf_cond_exp_cs, size: " + std::to_string(n_post) +
      "}\nprojections:\n  - {name: p, pre: A, post: B, connect: fixed_indegree, "
      "indegree: " +
      std::to_string(indegree) +
      ", weight_uniform_nS: [0.1, 0.2], delay_uniform_ms: [1.0, 5.0]}\n");
}

// Every post neuron gets exactly `indegree` distinct pre neurons, rows are in CSR order, the
// draws are uniform (each pre neuron's out-degree is Binomial(n_post, k / n_pre)), they depend on
// the seed only, and indegree = n_pre is all_to_all (same weights and delays: the pre draws have
// their own stream).
TEST(Connectivity, FixedIndegree) {
  for (const auto& [n_pre, k] : std::vector<std::pair<int, int>>{{2000, 50}, {300, 200}}) {
    const int n_post = 400;
    Network net(FixedIndegreeSpec(n_pre, n_post, k, 1));
    const Projection& pr = net.projection(0);
    ASSERT_EQ(pr.Count(), int64_t{k} * n_post);
    std::vector<std::set<int>> in(static_cast<size_t>(n_post));
    double sum = 0, sum2 = 0;
    for (int i = 0; i < n_pre; ++i) {
      const int32_t b = pr.row_begin[static_cast<size_t>(i)];
      const int32_t e = pr.row_begin[static_cast<size_t>(i) + 1];
      for (int32_t s = b; s < e; ++s) {
        const int32_t post = pr.post[static_cast<size_t>(s)];
        if (s > b) {
          ASSERT_LT(pr.post[static_cast<size_t>(s) - 1], post);  // increasing targets
        }
        ASSERT_TRUE(in[static_cast<size_t>(post)].insert(i).second);  // no multapse
      }
      sum += e - b;
      sum2 += static_cast<double>(e - b) * (e - b);
    }
    for (const auto& pres : in) ASSERT_EQ(pres.size(), static_cast<size_t>(k));
    const double p = static_cast<double>(k) / n_pre;
    const double mean = sum / n_pre, var = sum2 / n_pre - mean * mean;
    EXPECT_DOUBLE_EQ(mean, n_post * p);
    const double binomial_var = n_post * p * (1 - p);
    EXPECT_NEAR(var, binomial_var, 0.25 * binomial_var) << n_pre << " " << k;
    Network same(FixedIndegreeSpec(n_pre, n_post, k, 1));
    EXPECT_EQ(same.projection(0).post, pr.post);
    Network other(FixedIndegreeSpec(n_pre, n_post, k, 2));
    EXPECT_NE(other.projection(0).post, pr.post);
  }
  NetworkSpec all = FixedIndegreeSpec(30, 20, 30, 1);
  Network full(all);
  all.projections[0].rule = ConnectRule::kAllToAll;
  Network reference(all);
  EXPECT_EQ(full.projection(0).row_begin, reference.projection(0).row_begin);
  EXPECT_EQ(full.projection(0).post, reference.projection(0).post);
  EXPECT_EQ(full.projection(0).weight_nS, reference.projection(0).weight_nS);
  EXPECT_EQ(full.projection(0).delay_steps, reference.projection(0).delay_steps);
}

// The scaled configs keep the in-degrees of the default network and grow linearly.
TEST(Connectivity, ScaledConfigCounts) {
  const NetworkSpec spec =
      LoadNetworkSpec(std::string(VL_SOURCE_DIR) + "/configs/brain/cerebellum_x10.yaml");
  Network net(spec);
  EXPECT_EQ(net.num_neurons(), 28000);
  const std::map<std::string, int64_t> expected = {
      {"mf_goc", 1000},  {"mf_grc", 19980}, {"pf_pc", 4000000},      {"io_pc", 2000},
      {"mf_vn", 200000}, {"pc_vn", 2000},   {"pc_vn_teaching", 2000}};
  for (const auto& [name, count] : expected) {
    const int j = ProjectionIndex(net, name);
    ASSERT_GE(j, 0) << name;
    EXPECT_EQ(net.projection(j).Count(), count) << name;
  }
  // GoC -> GrC windows: 80 targets per GoC except the clipped ones at both ends.
  const int goc = ProjectionIndex(net, "goc_grc");
  EXPECT_GT(net.projection(goc).Count(), 1000 * 80 - 200);
  EXPECT_LE(net.projection(goc).Count(), 1000 * 80);
  EXPECT_NEAR(static_cast<double>(net.num_synapses()), 4.3e6, 0.01e6);
}

TEST(Poisson, CountsArePoissonAndStreamsIndependent) {  // docs/model.md §6.5
  Network net(PoissonOnly());
  const std::vector<double> rates{600.0, 600.0, 100.0, 0.0};
  const int windows = 2000;  // 20 s
  std::vector<std::vector<int>> counts(4, std::vector<int>(windows * 20 + 10, 0));
  for (int w = 0; w < windows; ++w) {
    net.SetPoissonRates(0, rates);
    net.AdvanceWindow();
    for (const SpikeRecord& s : net.window_spikes()) counts[s.index][s.tick] += s.multiplicity;
  }
  for (int i = 0; i < 3; ++i) {
    const double mu = rates[i] * 0.5e-3;
    double sum = 0, sum2 = 0;
    int64_t multi = 0, nonzero = 0;
    const int first = 4, last = windows * 20;  // events of step 0 reach the parrot at tick 4
    for (int t = first; t <= last; ++t) {
      sum += counts[i][t];
      sum2 += double(counts[i][t]) * counts[i][t];
      multi += counts[i][t] >= 2;
      nonzero += counts[i][t] >= 1;
    }
    const double n = last - first + 1;
    const double mean = sum / n;
    const double var = sum2 / n - mean * mean;
    EXPECT_NEAR(mean, mu, 4 * std::sqrt(mu / n)) << i;
    EXPECT_NEAR(var, mu, 0.05 * mu) << i;
    // P(N >= 2 | N >= 1) = 1 - mu / (e^mu - 1): 3.7 % at 600 Hz (docs/model.md §3.1)
    if (i == 0) {
      EXPECT_NEAR(double(multi) / nonzero, 1.0 - mu / (std::exp(mu) - 1.0), 0.004);
    }
  }
  for (int t = 0; t < windows * 20; ++t) EXPECT_EQ(counts[3][t], 0);
  // Independence: correlation of sources 0 and 1 at equal and neighbouring ticks.
  for (int lag = 0; lag <= 1; ++lag) {
    double sx = 0, sy = 0, sxy = 0, sxx = 0, syy = 0;
    const int n = windows * 20 - 10;
    for (int t = 4; t < 4 + n; ++t) {
      const double x = counts[0][t], y = counts[1][t + lag];
      sx += x, sy += y, sxy += x * y, sxx += x * x, syy += y * y;
    }
    const double cov = sxy / n - sx / n * sy / n;
    const double corr = cov / std::sqrt((sxx / n - sx / n * sx / n) * (syy / n - sy / n * sy / n));
    EXPECT_LT(std::fabs(corr), 4.0 / std::sqrt(n)) << "lag " << lag;
  }
}

// PoissonStreams (8 sources per vector operation) draws exactly what an array of Xoshiro256pp
// with the scalar inversion draws: 21 sources (two full blocks and a tail of 5), some silent (no
// draw, the stream stays), some at the model's largest rates, over 5000 steps; the counts and the
// final stream states are compared bit for bit.
TEST(Poisson, VectorStreamsDrawWhatScalarStreamsDraw) {
  constexpr size_t kSources = 21;
  PoissonStreams vec;
  vec.Resize(kSources);
  std::vector<Xoshiro256pp> scalar(kSources);
  std::vector<double> mu(kSources), p0(kSources);
  for (size_t i = 0; i < kSources; ++i) {
    vec.Seed(i, 1000 + i);
    scalar[i].Seed(1000 + i);
  }
  std::vector<double> slot_vec(kSources), slot_scalar(kSources);
  int64_t nonzero = 0;
  for (int step = 0; step < 5000; ++step) {
    for (size_t i = 0; i < kSources; ++i) {
      // Rates change every 77 steps (an odd count, so that no wrong update of a silent stream
      // cancels itself out); sources 3, 8 and 17 are silent in odd phases.
      const int phase = step / 77;
      const bool silent = (i == 3 || i == 8 || i == 17) && phase % 2 == 1;
      mu[i] = silent ? 0.0
                     : 0.3 * static_cast<double>((i * 7 + static_cast<size_t>(phase)) % 11) / 10.0;
      p0[i] = std::exp(-mu[i]);
    }
    std::fill(slot_vec.begin(), slot_vec.end(), 0.0);
    std::fill(slot_scalar.begin(), slot_scalar.end(), 0.0);
    vec.Draw(mu.data(), p0.data(), slot_vec.data());
    for (size_t i = 0; i < kSources; ++i) {
      if (mu[i] <= 0.0) continue;
      slot_scalar[i] += PoissonCount(mu[i], p0[i], scalar[i].Uniform());
    }
    for (size_t i = 0; i < kSources; ++i) {
      ASSERT_EQ(slot_vec[i], slot_scalar[i]) << "step " << step << " source " << i;
      nonzero += slot_scalar[i] != 0.0;
    }
  }
  EXPECT_GT(nonzero, 1000);  // the inversion ran, not only the zero-count shortcut
  for (size_t i = 0; i < kSources; ++i) {
    uint64_t words[PoissonStreams::kWords];
    vec.State(i, words);
    for (int w = 0; w < PoissonStreams::kWords; ++w)
      EXPECT_EQ(words[w], scalar[i].state()[w]) << "source " << i << " word " << w;
  }
}

TEST(Poisson, RelayChainDelayIsOnePointFiveMs) {  // docs/model.md §4.1 E1
  Network net(PoissonOnly());
  net.SetPoissonRates(0, std::vector<double>{1e6, 0, 0, 0});  // mu = 500: an event every step
  net.AdvanceWindow();
  // Generator events of step 0 have tick 1; the MF parrot emits them at tick 1 + 3 (1.5 ms).
  ASSERT_FALSE(net.window_spikes().empty());
  EXPECT_EQ(net.window_spikes()[0].tick, 4u);
  EXPECT_EQ(net.window_spikes()[0].index, 0u);
  EXPECT_THROW(net.SetPoissonRates(0, std::vector<double>{1, 2}), std::invalid_argument);
  EXPECT_THROW(net.SetPoissonRates(0, std::vector<double>{-1, 0, 0, 0}), std::invalid_argument);
}

TEST(Delivery, InjectedSpikeArrivesAfterItsDelay) {  // docs/model.md §1.1 delivery rule
  Network net(SpecFromYaml(R"(
populations:
  - {name: S, model: parrot, size: 1}
  - {name: T, model: parrot, size: 1}
projections:
  - {name: s_t, pre: S, post: T, connect: one_to_one, weight_nS: 1.0, delay_ms: 2.5}
)"));
  ASSERT_TRUE(net.InjectSpike(0, 0, 3));
  EXPECT_FALSE(net.InjectSpike(1, 5, 3));   // bad index
  EXPECT_FALSE(net.InjectSpike(0, 0, 0));   // not in the window
  EXPECT_FALSE(net.InjectSpike(0, 0, 21));  // not in the window
  net.AdvanceWindow();
  ASSERT_EQ(net.window_spikes().size(), 2u);
  EXPECT_EQ(net.window_spikes()[0].tick, 3u);
  EXPECT_EQ(net.window_spikes()[0].pop, 0);
  EXPECT_EQ(net.window_spikes()[1].tick, 3u + 5u);  // D = 5 steps
  EXPECT_EQ(net.window_spikes()[1].pop, 1);
}

TEST(Readout, KernelOfOneVnSpike) {  // docs/model.md §6.4: K_r(u) = 20 (e^{-u/20} - e^{-u/10}) mV
  Network net(SpecFromYaml(R"(
simulation: {steps_per_window: 1}
populations:
  - {name: S, model: parrot, size: 2}
devices:
  readouts:
    - {name: r, source: S, from: 0, to: 1, k_rate: 0.2}
)"));
  ASSERT_TRUE(net.InjectSpike(0, 0, 1));  // t_s = 0.5 ms
  double peak = 0, peak_t = 0, area = 0;
  for (int k = 0; k < 4000; ++k) {
    if (k == 1) {
      ASSERT_TRUE(net.InjectSpike(0, 1, 2));  // outside [from, to): ignored
    }
    net.AdvanceWindow();
    const double t = (k + 1) * 0.5;  // end of step k
    const double u = t - 0.5 - 0.5;
    const double expected = u >= 0 ? 20.0 * (std::exp(-u / 20.0) - std::exp(-u / 10.0)) : 0.0;
    EXPECT_NEAR(net.readouts()[0], expected, 1e-9) << t;
    area += net.readouts()[0] * 0.5;
    if (net.readouts()[0] > peak) peak = net.readouts()[0], peak_t = u;
  }
  EXPECT_NEAR(peak, 5.0, 0.01);
  EXPECT_NEAR(peak_t, 13.86, 0.5);
  EXPECT_NEAR(area, 200.0, 0.5);
}

std::string ErrorOf(const std::string& yaml) {
  try {
    SpecFromYaml(yaml);
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

TEST(Config, ErrorsNameFileLineKeyValueAndRange) {
  const std::string base = "populations:\n  - {name: A, model: parrot, size: 3}\n";
  std::string e = ErrorOf(base + "  - {name: B, model: iaf_cond_alpha, size: -3}\n");
  EXPECT_NE(e.find("test.yaml:3"), std::string::npos) << e;
  EXPECT_NE(e.find("size"), std::string::npos) << e;
  EXPECT_NE(e.find("-3"), std::string::npos) << e;
  e = ErrorOf(base + "  - {name: B, model: iaf_cond_alpha, size: 3, colour: red}\n");
  EXPECT_NE(e.find("colour"), std::string::npos) << e;
  e = ErrorOf(base + "  - {name: B, model: lif, size: 3}\n");
  EXPECT_NE(e.find("lif"), std::string::npos) << e;
  e = ErrorOf(base + "  - {name: B, model: iaf_cond_alpha, size: 3, params: {C_m_pF: abc}}\n");
  EXPECT_NE(e.find("C_m_pF"), std::string::npos) << e;
  e = ErrorOf(base + "  - {name: B, model: iaf_cond_alpha, size: 3, params: {V_reset_mV: -30}}\n");
  EXPECT_NE(e.find("V_reset_mV"), std::string::npos) << e;
  e = ErrorOf(base + "projections:\n  - {name: p, pre: A, post: Z, weight_nS: 1, delay_ms: 1}\n");
  EXPECT_NE(e.find("unknown population 'Z'"), std::string::npos) << e;
  e = ErrorOf(base + "projections:\n  - {name: p, pre: A, post: A, weight_nS: 1, delay_ms: 0.1}\n");
  EXPECT_NE(e.find("delay_ms"), std::string::npos) << e;
  e = ErrorOf(base + "projections:\n  - {name: p, pre: A, post: A, delay_ms: 1}\n");
  EXPECT_NE(e.find("weight_nS"), std::string::npos) << e;
  e = ErrorOf(
      base +
      "projections:\n  - {name: p, pre: A, post: A, weight_nS: 1, delay_ms: 1, receptor: port3}\n");
  EXPECT_NE(e.find("port3"), std::string::npos) << e;
  e = ErrorOf(base + "simulation: {h_ms: 0}\n");
  EXPECT_NE(e.find("h_ms"), std::string::npos) << e;
  e = ErrorOf(base + "devices:\n  readouts:\n    - {name: r, source: A, from: 0, to: 9}\n");
  EXPECT_NE(e.find("to"), std::string::npos) << e;
  e = ErrorOf(base +
              "projections:\n  - {name: p, pre: A, post: A, connect: fixed_indegree, indegree: 4, "
              "weight_nS: 1, delay_ms: 1}\n");
  EXPECT_NE(e.find("test.yaml:4"), std::string::npos) << e;
  EXPECT_NE(e.find("indegree"), std::string::npos) << e;
  EXPECT_NE(e.find("4"), std::string::npos) << e;
  e = ErrorOf(base +
              "projections:\n  - {name: p, pre: A, post: A, connect: all_to_all, indegree: 2, "
              "weight_nS: 1, delay_ms: 1}\n");
  EXPECT_NE(e.find("only for connect: fixed_indegree"), std::string::npos) << e;
  e = ErrorOf(base + "extra: 1\n");
  EXPECT_NE(e.find("extra"), std::string::npos) << e;
  EXPECT_EQ(ErrorOf(base), "");
}

TEST(Config, CerebellumDefaultsAreTheSpecValues) {
  const NetworkSpec s = CerebellumSpec();
  ASSERT_EQ(s.populations.size(), 6u);
  const char* order[] = {"MF", "GoC", "GrC", "PC", "VN", "IO"};
  for (int p = 0; p < 6; ++p) EXPECT_EQ(s.populations[p].name, order[p]);
  for (int p : {1, 2, 3, 4}) {
    const LifParams& a = s.populations[p].params;
    const LifParams b = DefaultLifParams(s.populations[p].model);
    EXPECT_EQ(a.C_m_pF, b.C_m_pF);
    EXPECT_EQ(a.g_L_nS, b.g_L_nS);
    EXPECT_EQ(a.V_th_mV, b.V_th_mV);
    EXPECT_EQ(a.V_reset_mV, b.V_reset_mV);
    EXPECT_EQ(a.tau_in_ms, b.tau_in_ms);
    EXPECT_EQ(a.E_in_mV, b.E_in_mV);
    EXPECT_EQ(a.V_init_mV, b.V_init_mV);
  }
  EXPECT_EQ(s.readouts.size(), 2u);
  EXPECT_EQ(s.readouts[0].k_rate * s.readouts[0].unit_weight_pA, 1000.0);
  EXPECT_EQ(s.poisson[1].delay_ms, 20.0);
}

}  // namespace
}  // namespace vorloop::brain
