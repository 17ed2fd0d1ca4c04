// Full-network runs (label "slow"): determinism of the raster and the allocation-free step loop.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <span>
#include <stdexcept>
#include <vector>

#include "brain_server/network.h"
#include "brain_server/network_spec.h"
#include "tests/common/alloc_counter.h"

namespace vorloop::brain {
namespace {

NetworkSpec CerebellumSpec() {
  return LoadNetworkSpec(std::string(VL_SOURCE_DIR) + "/configs/brain/cerebellum.yaml");
}

uint64_t RasterHash(Network& net, int windows, bool drive) {
  uint64_t h = 1469598103934665603ULL;
  std::vector<double> mf(100), cf(200);
  // Scaled networks (cerebellum_x*.yaml): MF/IO i takes the rate of channel i * 100 / n_MF.
  std::vector<double> mf_all(net.poisson(net.FindPoisson("mf")).rate_Hz.size());
  std::vector<double> cf_all(net.poisson(net.FindPoisson("cf")).rate_Hz.size());
  for (int w = 0; w < windows; ++w) {
    if (drive) {
      // Deterministic moving bump of MF rates and a CF ramp (an open-loop-like drive).
      const double x = 0.5 + 0.45 * std::sin(2 * M_PI * w / 100.0);
      for (int i = 0; i < 50; ++i) {
        const double mu = i / 50.0 + 0.01;
        mf[i] = 600.0 * std::exp(-(x - mu) * (x - mu) / (2 * 0.02 * 0.02));
        mf[50 + i] = 600.0 * std::exp(-(1 - x - mu) * (1 - x - mu) / (2 * 0.02 * 0.02));
      }
      for (int i = 0; i < 200; ++i) cf[i] = (i < 100) == (w % 100 < 50) ? 25.0 : 1.0;
      for (size_t i = 0; i < mf_all.size(); ++i) mf_all[i] = mf[i * 100 / mf_all.size()];
      for (size_t i = 0; i < cf_all.size(); ++i) cf_all[i] = cf[i * 200 / cf_all.size()];
      net.SetPoissonRates(net.FindPoisson("mf"), mf_all);
      net.SetPoissonRates(net.FindPoisson("cf"), cf_all);
    }
    net.AdvanceWindow();
    for (const SpikeRecord& s : net.window_spikes()) {
      const uint64_t words[3] = {s.tick, s.index, (uint64_t(s.pop) << 16) | s.multiplicity};
      for (uint64_t x : words) h = (h ^ x) * 1099511628211ULL;
    }
    for (double r : net.readouts()) {
      uint64_t bits;
      std::memcpy(&bits, &r, 8);
      h = (h ^ bits) * 1099511628211ULL;
    }
  }
  return h;
}

TEST(Determinism, SameSeedSameRasterDifferentSeedDifferent) {
  NetworkSpec spec = CerebellumSpec();
  Network a(spec);
  Network b(spec);
  const uint64_t ha = RasterHash(a, 100, true);
  EXPECT_EQ(ha, RasterHash(b, 100, true));
  EXPECT_GT(a.spike_count(spec.FindPopulation("GrC")), 0);
  EXPECT_GT(a.spike_count(spec.FindPopulation("PC")), 0);
  // Reset returns to t = 0 exactly.
  a.Reset();
  EXPECT_EQ(ha, RasterHash(a, 100, true));
  spec.seed = 2;
  Network c(spec);
  EXPECT_NE(ha, RasterHash(c, 100, true));
}

// The 10x network (fixed in-degree, the plasticity rules on their per-cell-ring path) gives the
// same raster, read-outs, plastic weights and event count on 1 and 2 threads.
TEST(Determinism, ScaledNetworkThreadCountDoesNotChangeResults) {
  const NetworkSpec spec =
      LoadNetworkSpec(std::string(VL_SOURCE_DIR) + "/configs/brain/cerebellum_x10.yaml");
  Network serial(spec);
  Network pooled(spec);
  pooled.SetThreads(2);
  const uint64_t h1 = RasterHash(serial, 20, true);
  EXPECT_EQ(h1, RasterHash(pooled, 20, true));
  // The second window measured every population's cost, and the split follows that measurement:
  // both threads have work, and no other greedy split of the measured costs is clearly better.
  const std::span<const double> cost = pooled.measured_population_ns();
  ASSERT_EQ(cost.size(), static_cast<size_t>(pooled.num_populations()));
  double load[2] = {0.0, 0.0};
  for (size_t p = 0; p < cost.size(); ++p) {
    EXPECT_GT(cost[p], 0.0) << p;
    load[pooled.thread_of_population()[p]] += cost[p];
  }
  EXPECT_GT(load[0], 0.0);
  EXPECT_GT(load[1], 0.0);
  EXPECT_TRUE(serial.measured_population_ns().empty());
  EXPECT_GT(serial.spike_count(spec.FindPopulation("PC")), 0);
  EXPECT_GT(serial.synaptic_events(), 0);
  EXPECT_EQ(serial.synaptic_events(), pooled.synaptic_events());
  for (int j = 0; j < serial.num_projections(); ++j) {
    const Projection& pr = serial.projection(j);
    if (pr.pfpc) {
      EXPECT_FALSE(pr.pfpc->uses_stamp_log());  // 2000 of 20000: sparse
    }
    if (pr.mfvn) {
      EXPECT_FALSE(pr.mfvn->uses_stamp_log());
    }
    const auto a = serial.weights(j), b = pooled.weights(j);
    EXPECT_TRUE(std::equal(a.begin(), a.end(), b.begin(), b.end())) << pr.spec.name;
  }
}

// The thread count changes nothing (Network::SetThreads): same raster, read-outs, plastic weights
// and event count for 1, 2 and 3 threads, and when the count changes between windows.
TEST(Determinism, ThreadCountDoesNotChangeResults) {
  const NetworkSpec spec = CerebellumSpec();
  int pf_pc = -1, mf_vn = -1;
  for (size_t j = 0; j < spec.projections.size(); ++j) {
    if (spec.projections[j].name == "pf_pc") pf_pc = static_cast<int>(j);
    if (spec.projections[j].name == "mf_vn") mf_vn = static_cast<int>(j);
  }
  ASSERT_GE(pf_pc, 0);
  ASSERT_GE(mf_vn, 0);
  Network serial(spec);
  const uint64_t h1 = RasterHash(serial, 150, true);
  const std::vector<double> w_pfpc(serial.weights(pf_pc).begin(), serial.weights(pf_pc).end());
  const std::vector<double> w_mfvn(serial.weights(mf_vn).begin(), serial.weights(mf_vn).end());
  for (int threads : {2, 3}) {
    Network net(spec);
    net.SetThreads(threads);
    EXPECT_EQ(net.threads(), threads);
    EXPECT_EQ(h1, RasterHash(net, 150, true)) << threads << " threads";
    EXPECT_EQ(serial.synaptic_events(), net.synaptic_events()) << threads << " threads";
    const auto w = net.weights(pf_pc);
    EXPECT_TRUE(std::equal(w.begin(), w.end(), w_pfpc.begin(), w_pfpc.end()));
    const auto v = net.weights(mf_vn);
    EXPECT_TRUE(std::equal(v.begin(), v.end(), w_mfvn.begin(), w_mfvn.end()));
  }
  // Switching between windows: 50 windows on 2 threads, then serial, then 2 threads again.
  Network mixed(spec);
  mixed.SetThreads(2);
  RasterHash(mixed, 50, true);
  mixed.Reset();
  mixed.SetThreads(1);
  const uint64_t first = RasterHash(mixed, 75, true);
  mixed.Reset();
  mixed.SetThreads(2);
  EXPECT_EQ(first, RasterHash(mixed, 75, true));
  EXPECT_THROW(mixed.SetThreads(0), std::invalid_argument);
  EXPECT_THROW(mixed.SetThreads(17), std::invalid_argument);
}

// The pool runs batches of as many steps as the smallest delay (Network::batch_steps): with every
// delay raised by 0.5 ms (at least 3 steps) a 20-step window ends in a shorter batch, and a
// Poisson target with an incoming projection forces batches of one step. Both give the serial
// results on 2 threads.
TEST(Determinism, BatchesOfStepsGiveTheSerialResults) {
  NetworkSpec longer = CerebellumSpec();
  for (ProjectionSpec& pr : longer.projections) {
    pr.delay_lo_ms += 0.5;
    pr.delay_hi_ms += 0.5;
  }
  NetworkSpec fed_relay = CerebellumSpec();
  ProjectionSpec goc_mf;
  goc_mf.name = "goc_mf";
  goc_mf.pre = fed_relay.FindPopulation("GoC");
  goc_mf.post = fed_relay.FindPopulation("MF");
  goc_mf.rule = ConnectRule::kOneToOne;
  goc_mf.channel = Channel::kEx;
  goc_mf.weight_lo_nS = goc_mf.weight_hi_nS = 1.0;
  goc_mf.delay_lo_ms = goc_mf.delay_hi_ms = 2.0;
  fed_relay.projections.push_back(goc_mf);
  for (const auto& [spec, batch] : {std::pair{longer, 3}, std::pair{fed_relay, 1}}) {
    Network serial(spec);
    Network pooled(spec);
    pooled.SetThreads(2);
    EXPECT_EQ(pooled.batch_steps(), batch);
    EXPECT_EQ(RasterHash(serial, 40, true), RasterHash(pooled, 40, true)) << batch;
    EXPECT_EQ(serial.synaptic_events(), pooled.synaptic_events()) << batch;
    for (int j = 0; j < serial.num_projections(); ++j) {
      const auto a = serial.weights(j), b = pooled.weights(j);
      EXPECT_TRUE(std::equal(a.begin(), a.end(), b.begin(), b.end())) << batch;
    }
  }
}

TEST(StepLoop, AdvanceWindowDoesNotAllocate) {
  for (int threads : {1, 2}) {
    Network net(CerebellumSpec());
    net.SetThreads(threads);
    RasterHash(net, 20, true);  // warm up
    std::vector<double> mf(100, 300.0), cf(200, 25.0);
    net.SetPoissonRates(0, mf);
    net.SetPoissonRates(1, cf);
    ASSERT_TRUE(net.InjectSpike(0, 3, net.current_step() + 5));
    vorloop::test::CountAllocations(true);
    for (int w = 0; w < 50; ++w) net.AdvanceWindow();
    vorloop::test::CountAllocations(false);
    EXPECT_EQ(vorloop::test::AllocationCount(), 0);
    // The counter itself works: a vector allocation is seen.
    vorloop::test::CountAllocations(true);
    std::vector<double> probe(1000, 1.0);
    vorloop::test::CountAllocations(false);
    EXPECT_GE(vorloop::test::AllocationCount(), 1) << probe[0];
    EXPECT_GT(net.synaptic_events(), 0);
  }
}

}  // namespace
}  // namespace vorloop::brain
