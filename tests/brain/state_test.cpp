// Save/restore of the brain's mutable state (Network::SaveState / LoadState, BrainService): a run
// stopped between two windows and resumed from the saved bytes in a fresh (or already used)
// object continues bit-identically, whatever the thread counts; truncated, corrupt and foreign
// states are refused with state::StateError and leave the target unchanged.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <iostream>
#include <optional>
#include <string>
#include <vector>

#include "brain_server/brain_service.h"
#include "brain_server/network.h"
#include "brain_server/network_spec.h"
#include "common/state/state_io.h"

namespace vorloop::brain {
namespace {

const std::string kCerebellum = std::string(VL_SOURCE_DIR) + "/configs/brain/cerebellum.yaml";
const std::string kSingleNeuron = std::string(VL_SOURCE_DIR) + "/configs/brain/single_neuron.yaml";

// An open-loop-like drive that changes every window: a moving bump of MF rates (agonist and
// antagonist halves) and alternating CF rates, so that both plasticity rules see pairings.
void DriveRates(uint64_t window, std::vector<double>* mf, std::vector<double>* cf) {
  mf->assign(100, 0.0);
  cf->assign(200, 0.0);
  const double x = 0.5 + 0.45 * std::sin(2 * M_PI * static_cast<double>(window) / 100.0);
  for (int i = 0; i < 50; ++i) {
    const double mu = i / 50.0 + 0.01;
    (*mf)[i] = 600.0 * std::exp(-(x - mu) * (x - mu) / (2 * 0.02 * 0.02));
    (*mf)[50 + i] = 600.0 * std::exp(-(1 - x - mu) * (1 - x - mu) / (2 * 0.02 * 0.02));
  }
  for (int i = 0; i < 200; ++i) (*cf)[i] = (i < 100) == (window % 100 < 50) ? 25.0 : 1.0;
}

msg::BrainInput Input(uint64_t window) {
  std::vector<double> mf, cf;
  DriveRates(window, &mf, &cf);
  msg::BrainInput in;
  in.window(window);
  msg::DeviceRates d;
  d.device("mf");
  d.rates_hz(mf);
  in.devices().push_back(d);
  d.device("cf");
  d.rates_hz(cf);
  in.devices().push_back(d);
  // Every 7th window a pair of injected MF parrot spikes.
  if (window % 7 == 3) {
    msg::InjectedSpike s;
    s.tick(5);
    s.pop(0);
    s.index(42);
    in.spikes().push_back(s);
  }
  in.weight_stats(window % 25 == 0);
  return in;
}

void Append(std::vector<uint64_t>* out, double x) {
  uint64_t bits;
  std::memcpy(&bits, &x, sizeof bits);
  out->push_back(bits);
}

// Runs windows [from, to) and appends every output value (spikes, read-outs, statistics) bitwise.
void RunService(BrainService& s, uint64_t from, uint64_t to, std::vector<uint64_t>* record) {
  msg::BrainOutput out;
  std::string detail;
  for (uint64_t w = from; w < to; ++w) {
    ASSERT_EQ(s.Step(w, static_cast<uint64_t>(s.window_ns()), Input(w), &out, &detail),
              msg::STEP_OK)
        << detail;
    if (!record) continue;
    record->push_back(w);
    for (const msg::PopulationSpikes& p : out.populations()) {
      record->push_back(p.tick().size());
      for (size_t i = 0; i < p.tick().size(); ++i) {
        record->push_back(p.tick()[i]);
        record->push_back(p.index()[i]);
        record->push_back(p.multiplicity()[i]);
      }
    }
    for (double v : out.readout_values()) Append(record, v);
    for (double v : out.stat_values()) Append(record, v);
  }
}

std::vector<uint8_t> Save(const BrainService& s) {
  state::StateWriter w;
  s.SaveState(w);
  return w.Take();
}

std::vector<uint8_t> Save(const Network& net) {
  state::StateWriter w;
  net.SaveState(w);
  return w.Take();
}

void Load(BrainService& s, const std::vector<uint8_t>& bytes) {
  state::StateReader r(bytes, "test state");
  s.LoadState(r);
  r.ExpectEnd();
}

void Load(Network& net, const std::vector<uint8_t>& bytes) {
  state::StateReader r(bytes, "test state");
  net.LoadState(r);
  r.ExpectEnd();
}

// All plastic weights, bitwise.
std::vector<uint64_t> PlasticWeights(const Network& net) {
  std::vector<uint64_t> w;
  for (int j = 0; j < net.num_projections(); ++j) {
    if (net.projection(j).spec.plasticity == PlasticityKind::kNone) continue;
    for (double x : net.weights(j)) Append(&w, x);
  }
  return w;
}

// (a) Save after W windows, continue M windows; a second service loads the bytes and runs the
// same M windows: same outputs, weights and next state, bit for bit.
TEST(BrainState, ResumedServiceIsBitIdentical) {
  constexpr uint64_t kW = 60, kM = 60;
  BrainService a(kCerebellum, std::nullopt);
  const std::vector<uint64_t> w_initial = PlasticWeights(a.network());
  RunService(a, 0, kW, nullptr);
  const std::vector<uint8_t> saved = Save(a);
  EXPECT_EQ(a.next_window(), kW);
  std::vector<uint64_t> out_a;
  RunService(a, kW, kW + kM, &out_a);
  const std::vector<uint8_t> saved_a = Save(a);

  // The second service has run other windows first: LoadState replaces all of its state.
  BrainService b(kCerebellum, std::nullopt);
  RunService(b, 0, 10, nullptr);
  Load(b, saved);
  EXPECT_EQ(b.next_window(), kW);
  EXPECT_EQ(Save(b), saved) << "a loaded state saves the same bytes";
  std::vector<uint64_t> out_b;
  RunService(b, kW, kW + kM, &out_b);

  EXPECT_EQ(out_a, out_b);
  EXPECT_EQ(PlasticWeights(a.network()), PlasticWeights(b.network()));
  EXPECT_EQ(a.network().synaptic_events(), b.network().synaptic_events());
  for (int p = 0; p < a.network().num_populations(); ++p)
    EXPECT_EQ(a.network().spike_count(p), b.network().spike_count(p)) << p;
  EXPECT_EQ(saved_a, Save(b));
  // The run is not trivial: spikes, moving read-outs and learning happened.
  EXPECT_GT(out_a.size(), 10 * kM);
  EXPECT_NE(PlasticWeights(a.network()), w_initial);
  const Network& net = a.network();
  EXPECT_GT(net.spike_count(net.spec().FindPopulation("PC")), 0);
  EXPECT_GT(net.spike_count(net.spec().FindPopulation("VN")), 0);
}

// (b) The thread count is not part of the state: a state saved on 1 thread continues on 2, and a
// 2-thread run saves the same bytes as a 1-thread run. A pending injection crosses the save.
TEST(BrainState, ThreadCountDoesNotMatter) {
  constexpr int kW = 40, kM = 40;
  const NetworkSpec spec = LoadNetworkSpec(kCerebellum);
  auto run = [](Network& net, int from, int to, std::vector<uint64_t>* record) {
    std::vector<double> mf, cf;
    for (int w = from; w < to; ++w) {
      DriveRates(static_cast<uint64_t>(w), &mf, &cf);
      net.SetPoissonRates(net.FindPoisson("mf"), mf);
      net.SetPoissonRates(net.FindPoisson("cf"), cf);
      net.AdvanceWindow();
      if (!record) continue;
      for (const SpikeRecord& s : net.window_spikes()) {
        record->push_back(s.tick);
        record->push_back((uint64_t{s.index} << 32) | (uint64_t{s.pop} << 16) | s.multiplicity);
      }
      for (double r : net.readouts()) Append(record, r);
    }
  };
  Network one(spec);
  run(one, 0, kW, nullptr);
  ASSERT_TRUE(one.InjectSpike(0, 7, one.current_step() + 3));  // queued for the next window
  const std::vector<uint8_t> saved = Save(one);

  Network two(spec);
  two.SetThreads(2);
  run(two, 0, kW, nullptr);
  ASSERT_TRUE(two.InjectSpike(0, 7, two.current_step() + 3));
  EXPECT_EQ(Save(two), saved) << "the state does not depend on the thread count";

  std::vector<uint64_t> out_one, out_two;
  run(one, kW, kW + kM, &out_one);
  Network resumed(spec);
  resumed.SetThreads(2);
  Load(resumed, saved);
  EXPECT_EQ(resumed.current_step(), kW * spec.steps_per_window);
  run(resumed, kW, kW + kM, &out_two);
  EXPECT_EQ(out_one, out_two);
  EXPECT_EQ(PlasticWeights(one), PlasticWeights(resumed));
  EXPECT_EQ(one.synaptic_events(), resumed.synaptic_events());
  EXPECT_EQ(Save(one), Save(resumed));
}

// Offset of the element-count word of field `name` in a state (record: u16 name length, name,
// u32 element size, u64 count, payload).
size_t CountOffset(const std::vector<uint8_t>& bytes, const std::string& name) {
  std::string tag(2, '\0');
  const auto len = static_cast<uint16_t>(name.size());
  std::memcpy(tag.data(), &len, 2);
  tag += name;
  const std::string_view all(reinterpret_cast<const char*>(bytes.data()), bytes.size());
  const size_t at = all.find(tag);
  EXPECT_NE(at, std::string_view::npos) << name;
  return at == std::string_view::npos ? 0 : at + tag.size() + 4;
}

std::string LoadError(BrainService& s, const std::vector<uint8_t>& bytes) {
  try {
    Load(s, bytes);
  } catch (const state::StateError& e) {
    return e.what();
  }
  return "";
}

// (c) Refused states: truncated, a flipped byte in a size field, corrupt values, another config,
// another seed. The target is unchanged afterwards and still runs.
TEST(BrainState, BadStatesAreRefusedAndChangeNothing) {
  BrainService a(kCerebellum, std::nullopt);
  RunService(a, 0, 30, nullptr);
  const std::vector<uint8_t> good = Save(a);

  BrainService b(kCerebellum, std::nullopt);
  RunService(b, 0, 5, nullptr);
  const std::vector<uint8_t> before = Save(b);

  for (size_t n : {size_t{0}, size_t{1}, size_t{20}, size_t{200}, good.size() / 3, good.size() / 2,
                   good.size() - 9, good.size() - 1}) {
    const std::vector<uint8_t> cut(good.begin(), good.begin() + static_cast<std::ptrdiff_t>(n));
    EXPECT_THROW(Load(b, cut), state::StateError) << n << " bytes";
  }
  // One flipped byte in the element count (or element size) of array fields. Arrays of a size
  // the model fixes are refused at that field; for those of varying size (live log entries, the
  // last window's spikes, queued injections) a wrong count shifts what follows, which is refused
  // at a later field at the latest.
  for (const char* field :
       {"spike_count", "pop.GrC.v_mV", "pop.PC.input", "proj.pf_pc.w_nS", "proj.pf_pc.open.next",
        "proj.pf_pc.log.count_upto", "proj.mf_vn.ring_pqr", "poisson.mf.stream",
        "proj.pf_pc.log.tick", "window_spikes", "injections"}) {
    const size_t at = CountOffset(good, field);
    for (size_t off : {at, at + 1, at + 7, at - 4}) {
      std::vector<uint8_t> bad = good;
      bad[off] ^= 0x01;
      EXPECT_FALSE(LoadError(b, bad).empty()) << field << " byte " << off;
    }
  }
  for (const char* field : {"spike_count", "pop.GrC.v_mV", "pop.PC.input", "proj.pf_pc.w_nS",
                            "proj.pf_pc.open.next", "proj.mf_vn.ring_pqr", "poisson.mf.stream"}) {
    std::vector<uint8_t> bad = good;
    bad[CountOffset(good, field)] ^= 0x01;
    const std::string e = LoadError(b, bad);
    EXPECT_NE(e.find(std::string("'") + field + "'"), std::string::npos) << field << ": " << e;
  }
  // Corrupt values that would index out of bounds: the open-window list head, a stamp log cell.
  {
    std::vector<uint8_t> bad = good;
    const int32_t head = 123456;
    std::memcpy(&bad[CountOffset(good, "proj.pf_pc.open.head") + 8], &head, sizeof head);
    EXPECT_NE(LoadError(b, bad).find("open.head"), std::string::npos);
    bad = good;
    const size_t posts = CountOffset(good, "proj.pf_pc.log.post");
    uint64_t n_live;
    std::memcpy(&n_live, &good[posts], 8);
    ASSERT_GT(n_live, 0u);
    const int32_t cell = -3;
    std::memcpy(&bad[posts + 8], &cell, sizeof cell);
    EXPECT_NE(LoadError(b, bad).find("proj.pf_pc.log"), std::string::npos);
    bad = good;
    const int64_t step = 12345;  // not between two windows
    std::memcpy(&bad[CountOffset(good, "step") + 8], &step, sizeof step);
    EXPECT_NE(LoadError(b, bad).find("'step'"), std::string::npos);
  }
  // Another config: the single-neuron network (the service refuses its config hash, the network
  // its sizes), in both directions; another seed (same layout, other connectivity and streams).
  BrainService single(kSingleNeuron, std::nullopt);
  EXPECT_NE(LoadError(b, Save(single)).find("config_sha256"), std::string::npos);
  EXPECT_THROW(Load(single, good), state::StateError);
  BrainService seeded(kCerebellum, uint64_t{2});
  EXPECT_THROW(Load(seeded, good), state::StateError);
  {
    Network big(LoadNetworkSpec(kCerebellum));
    Network small(LoadNetworkSpec(kSingleNeuron));
    try {
      Load(big, Save(small));
      ADD_FAILURE() << "a single-neuron state was loaded into the cerebellum";
    } catch (const state::StateError& e) {
      EXPECT_NE(std::string(e.what()).find("model.population_sizes"), std::string::npos)
          << e.what();
    }
    EXPECT_THROW(Load(small, Save(big)), state::StateError);
  }

  // Nothing of that changed b, and it still runs on from where it was.
  EXPECT_EQ(Save(b), before);
  EXPECT_EQ(b.next_window(), 5u);
  RunService(b, 5, 8, nullptr);
  // And the good state still loads.
  Load(b, good);
  EXPECT_EQ(b.next_window(), 30u);
  // Trailing bytes: LoadState reads its own section only; ExpectEnd (the state is a whole file
  // here) refuses the rest.
  std::vector<uint8_t> longer = good;
  longer.push_back(0);
  EXPECT_THROW(Load(b, longer), state::StateError);
}

// Size of the default cerebellum's state and the time of SaveState / LoadState (best of 3, after
// 100 windows of drive, when the stamp logs and rings are in steady use). Printed for the record;
// the bound is loose (the machine may be loaded), the target for a whole checkpoint is 50 ms.
TEST(BrainState, SizeAndTime) {
  BrainService a(kCerebellum, std::nullopt);
  RunService(a, 0, 100, nullptr);
  BrainService b(kCerebellum, std::nullopt);
  using Clock = std::chrono::steady_clock;
  double save_ms = 1e9, load_ms = 1e9;
  std::vector<uint8_t> bytes;
  for (int rep = 0; rep < 3; ++rep) {
    const auto t0 = Clock::now();
    bytes = Save(a);
    const auto t1 = Clock::now();
    Load(b, bytes);
    const auto t2 = Clock::now();
    save_ms = std::min(save_ms, std::chrono::duration<double, std::milli>(t1 - t0).count());
    load_ms = std::min(load_ms, std::chrono::duration<double, std::milli>(t2 - t1).count());
  }
  std::cout << "cerebellum state: " << bytes.size() << " bytes, SaveState " << save_ms
            << " ms, LoadState " << load_ms << " ms\n";
  RecordProperty("state_bytes", static_cast<int>(bytes.size()));
  EXPECT_LT(save_ms + load_ms, 1000.0);
}

}  // namespace
}  // namespace vorloop::brain
