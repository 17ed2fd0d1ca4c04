// Full-network runs (label "slow"): determinism of the raster and the allocation-free step loop.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <vector>

#include "brain_server/network.h"
#include "brain_server/network_spec.h"
#include "tests/brain/alloc_counter.h"

namespace vorloop::brain {
namespace {

NetworkSpec CerebellumSpec() {
  return LoadNetworkSpec(std::string(VL_SOURCE_DIR) + "/configs/brain/cerebellum.yaml");
}

uint64_t RasterHash(Network& net, int windows, bool drive) {
  uint64_t h = 1469598103934665603ULL;
  std::vector<double> mf(100), cf(200);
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
      net.SetPoissonRates(net.FindPoisson("mf"), mf);
      net.SetPoissonRates(net.FindPoisson("cf"), cf);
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
  if (!PlasticityAvailable()) GTEST_SKIP() << "plasticity component not built";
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

TEST(StepLoop, AdvanceWindowDoesNotAllocate) {
  if (!PlasticityAvailable()) GTEST_SKIP() << "plasticity component not built";
  Network net(CerebellumSpec());
  RasterHash(net, 20, true);  // warm up
  std::vector<double> mf(100, 300.0), cf(200, 25.0);
  net.SetPoissonRates(0, mf);
  net.SetPoissonRates(1, cf);
  ASSERT_TRUE(net.InjectSpike(0, 3, net.current_step() + 5));
  testing::CountAllocations(true);
  for (int w = 0; w < 50; ++w) net.AdvanceWindow();
  testing::CountAllocations(false);
  EXPECT_EQ(testing::AllocationCount(), 0);
  // The counter itself works: a vector allocation is seen.
  testing::CountAllocations(true);
  std::vector<double> probe(1000, 1.0);
  testing::CountAllocations(false);
  EXPECT_GE(testing::AllocationCount(), 1) << probe[0];
  EXPECT_GT(net.synaptic_events(), 0);
}

}  // namespace
}  // namespace vorloop::brain
