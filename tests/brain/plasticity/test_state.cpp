// State save/restore of the two plasticity rules: a rule restored from a state saved mid-run
// continues bit-identically (transmitted rows, weights, the next saved state), on the dense and
// the sparse path, with multiplicity and with the pre-side LTD off, also after the stamp log and
// the rings have wrapped; a state of another shape is refused.
#include <cstdint>
#include <cstring>
#include <random>
#include <span>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "brain_server/plasticity/plasticity.h"
#include "common/state/state_io.h"

namespace vorloop::brain {
namespace {

CsrTopology RandomTopology(int n_pre, int n_post, double p_connect, uint64_t seed, bool multapses) {
  std::mt19937_64 rng(seed);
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

// The brain's per-step order on random trains: stamps of step k (tick k+2, some repeated), then
// the presynaptic spikes of step k (tick k+1, some with multiplicity). Steps [from, to) of one
// fixed sequence (the generator is reseeded per step, so any range is the same events).
struct Events {
  int n_pre, n_post;
  double pre_hz, teach_hz;
  bool multiplicity;
  uint64_t seed;
  template <class Rule, class Record>
  std::vector<double> Run(Rule& rule, Record record, int64_t from, int64_t to) const {
    std::vector<double> sent;  // every transmitted row, concatenated
    std::uniform_real_distribution<double> u(0.0, 1.0);
    for (int64_t k = from; k < to; ++k) {
      std::mt19937_64 rng(seed * 1000003 + static_cast<uint64_t>(k));
      for (int32_t post = 0; post < n_post; ++post) {
        if (u(rng) < teach_hz * 0.5e-3) {
          const int reps = u(rng) < 0.1 ? 2 : 1;
          for (int r = 0; r < reps; ++r) record(rule, post, k + 2);
        }
      }
      for (int32_t pre = 0; pre < n_pre; ++pre) {
        // A few nearly silent neurons, so that windows close and cut-offs act.
        const double hz = pre % 4 == 0 ? 0.5 : pre_hz;
        if (u(rng) < hz * 0.5e-3) {
          const int m = multiplicity && u(rng) < 0.2 ? 2 + static_cast<int>(2 * u(rng)) : 1;
          const auto row = rule.OnPreSpike(pre, k + 1, m);
          sent.insert(sent.end(), row.begin(), row.end());
        }
      }
    }
    return sent;
  }
};

template <class Rule>
std::vector<uint8_t> Save(const Rule& rule) {
  state::StateWriter w;
  rule.SaveState(w, "rule");
  return w.Take();
}

template <class Rule>
void Load(Rule& rule, const std::vector<uint8_t>& bytes) {
  state::StateReader r(bytes, "test state");
  rule.CommitState(rule.ReadState(r, "rule"));
  r.ExpectEnd();
}

// Runs `events` for `steps`, saving at `cut`; a second rule that first ran other events loads
// the state and runs the rest; everything must match.
template <class Rule, class Params, class Record>
void CheckResume(const Params& p, const CsrTopology& topo, int n_post, double w0,
                 const Events& events, int64_t cut, int64_t steps, Record record) {
  Rule a(p, topo, n_post, w0);
  events.Run(a, record, 0, cut);
  const std::vector<uint8_t> saved = Save(a);
  const std::vector<double> sent_a = events.Run(a, record, cut, steps);

  Rule b(p, topo, n_post, w0);
  Events other = events;
  other.seed += 99;
  other.Run(b, record, 0, cut / 3);  // a rule that has run: its state must be fully replaced
  Load(b, saved);
  EXPECT_EQ(Save(b), saved) << "a restored state saves the same bytes";
  const std::vector<double> sent_b = events.Run(b, record, cut, steps);

  ASSERT_EQ(sent_a.size(), sent_b.size());
  EXPECT_EQ(std::memcmp(sent_a.data(), sent_b.data(), sent_a.size() * sizeof(double)), 0);
  const auto wa = a.weights();
  const auto wb = b.weights();
  ASSERT_EQ(wa.size(), wb.size());
  EXPECT_EQ(std::memcmp(wa.data(), wb.data(), wa.size() * sizeof(double)), 0);
  EXPECT_EQ(Save(a), Save(b));
  EXPECT_EQ(a.rejected_calls(), 0);
  EXPECT_GT(sent_a.size(), 0u);
  int interior = 0;  // weights still moving (not all pinned at a bound)
  for (double w : wa) interior += w > p.w_min_nS && w < p.w_max_nS;
  EXPECT_GT(interior, 0);
}

TEST(PlasticityState, PfPcResumesBitIdentically) {
  auto record = [](PfPcPlasticity& r, int32_t post, int64_t tick) {
    r.RecordComplexSpike(post, tick);
  };
  for (int variant = 0; variant < 3; ++variant) {
    SCOPED_TRACE("variant " + std::to_string(variant));
    PfPcParams p;
    p.a_plus = 1e-4;
    p.a_minus = 2e-5;
    p.counts_multiplicity = variant == 1;
    const bool multapses = variant == 2;
    const int n_pre = 30, n_post = 6;
    const CsrTopology topo = RandomTopology(n_pre, n_post, 0.6, 7 + variant, multapses);
    // 300 Hz teaching: the log (capacity (cut-off + 2) * n_post entries) wraps before the cut.
    const Events events{n_pre, n_post, 30.0, 300.0, variant == 1, 11u + variant};
    CheckResume<PfPcPlasticity>(p, topo, n_post, 0.005, events, 30000, 36000, record);
  }
}

TEST(PlasticityState, MfVnResumesBitIdentically) {
  auto record = [](MfVnPlasticity& r, int32_t post, int64_t tick) { r.RecordTeaching(post, tick); };
  for (int variant = 0; variant < 4; ++variant) {
    SCOPED_TRACE("variant " + std::to_string(variant));
    MfVnParams p;
    p.a_plus = 2e-5;
    p.a_minus = 4e-4;
    p.mfvn_pre_side_ltd = variant != 1;
    p.counts_multiplicity = variant == 2;
    const int n_pre = 20, n_post = 8;
    const CsrTopology topo = RandomTopology(n_pre, n_post, 0.7, 100 + variant, variant == 3);
    const Events events{n_pre, n_post, 60.0, 60.0, variant == 2, 200u + variant};
    CheckResume<MfVnPlasticity>(p, topo, n_post, 0.001, events, 12000, 16000, record);
  }
}

TEST(PlasticityState, RefusesAStateOfAnotherShape) {
  const PfPcParams p;
  PfPcPlasticity small(p, RandomTopology(10, 4, 1.0, 1, false), 4, 0.005);
  PfPcPlasticity large(p, RandomTopology(12, 4, 1.0, 1, false), 4, 0.005);
  const std::vector<uint8_t> bytes = Save(small);
  state::StateReader r(bytes, "small");
  EXPECT_THROW(large.ReadState(r, "rule"), state::StateError);
  // Dense (log) and sparse (rings) states do not mix either.
  PfPcPlasticity sparse(p, RandomTopology(10, 4, 1.0, 1, true), 4, 0.005);
  state::StateReader r2(bytes, "dense");
  EXPECT_THROW(sparse.ReadState(r2, "rule"), state::StateError);
}

}  // namespace
}  // namespace vorloop::brain
