// What both rules share at construction (parameter, topology and weight checks, the pair map, the
// initial state) and the state I/O of RuleState.
#include <algorithm>
#include <bit>
#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "brain_server/plasticity/rule_scaffold.h"

namespace vorloop::brain {
namespace detail {

[[noreturn]] void Bad(const char* type, const char* field, double value,
                      const std::string& expected) {
  std::ostringstream os;
  os.precision(17);
  os << type << "." << field << ": value " << value << " is invalid; expected " << expected;
  throw std::invalid_argument(os.str());
}

namespace {

void CheckRange(const char* type, const char* field, double value, double lo, double hi) {
  if (!std::isfinite(value) || value < lo || value > hi) {
    std::ostringstream range;
    range.precision(17);
    range << "a finite number in [" << lo << ", " << hi << "]";
    Bad(type, field, value, range.str());
  }
}

void CheckPositive(const char* type, const char* field, double value, double hi) {
  if (!std::isfinite(value) || value <= 0.0 || value > hi) {
    std::ostringstream range;
    range.precision(17);
    range << "a finite number in (0, " << hi << "]";
    Bad(type, field, value, range.str());
  }
}

void CheckWeightBounds(const char* type, double w_min_nS, double w_max_nS) {
  CheckRange(type, "w_min_nS", w_min_nS, 0.0, 1e6);
  CheckRange(type, "w_max_nS", w_max_nS, 0.0, 1e6);
  if (!(w_max_nS > w_min_nS)) {
    std::ostringstream expected;
    expected.precision(17);
    expected << "a value > w_min_nS (" << w_min_nS << ")";
    Bad(type, "w_max_nS", w_max_nS, expected.str());
  }
}

}  // namespace

void ValidateTopology(const char* type, const CsrTopology& topo, int n_post) {
  if (n_post < 1) Bad(type, "n_post", n_post, "an integer >= 1");
  if (topo.row_begin.empty()) Bad(type, "topology.row_begin.size", 0, "n_pre + 1 >= 2 entries");
  if (topo.row_begin.front() != 0) Bad(type, "topology.row_begin[0]", topo.row_begin.front(), "0");
  for (size_t i = 1; i < topo.row_begin.size(); ++i) {
    if (topo.row_begin[i] < topo.row_begin[i - 1]) {
      Bad(type, ("topology.row_begin[" + std::to_string(i) + "]").c_str(), topo.row_begin[i],
          "a value >= row_begin[i-1] (" + std::to_string(topo.row_begin[i - 1]) + ")");
    }
  }
  if (static_cast<size_t>(topo.row_begin.back()) != topo.post.size()) {
    Bad(type, "topology.row_begin.back", topo.row_begin.back(),
        "post.size() (" + std::to_string(topo.post.size()) + ")");
  }
  for (size_t j = 0; j < topo.post.size(); ++j) {
    if (topo.post[j] < 0 || topo.post[j] >= n_post) {
      Bad(type, ("topology.post[" + std::to_string(j) + "]").c_str(), topo.post[j],
          "a postsynaptic index in [0, " + std::to_string(n_post - 1) + "]");
    }
  }
}

void ValidateInitialWeight(const char* type, double w_init_nS, double w_min_nS, double w_max_nS) {
  if (!std::isfinite(w_init_nS) || w_init_nS < w_min_nS || w_init_nS > w_max_nS) {
    std::ostringstream expected;
    expected.precision(17);
    expected << "a weight in [w_min_nS, w_max_nS] = [" << w_min_nS << ", " << w_max_nS << "]";
    Bad(type, "w_init_nS", w_init_nS, expected.str());
  }
}

bool BuildPairMap(const CsrTopology& topo, int n_pre, int n_post, std::vector<int32_t>* pair) {
  const int64_t pairs = static_cast<int64_t>(n_pre) * n_post;
  // The map costs 4 bytes per (pre, post) pair: only worth it when the projection is dense (at
  // least one synapse per 8 pairs). A fixed_indegree projection from a large pool (e.g. 2000 of
  // 20000 granule cells per Purkinje cell) takes the per-cell rings instead.
  const auto n_syn = static_cast<int64_t>(topo.post.size());
  if (pairs > (int64_t{1} << 26) || pairs > 8 * n_syn) return false;
  pair->assign(static_cast<size_t>(pairs), -1);
  for (int32_t i = 0; i < n_pre; ++i) {
    const size_t row = static_cast<size_t>(i) * static_cast<size_t>(n_post);
    for (int32_t j = topo.row_begin[static_cast<size_t>(i)];
         j < topo.row_begin[static_cast<size_t>(i) + 1]; ++j) {
      int32_t& slot = (*pair)[row + static_cast<size_t>(topo.post[static_cast<size_t>(j)])];
      if (slot >= 0) {  // a multapse: the pair map cannot hold it
        pair->clear();
        pair->shrink_to_fit();
        return false;
      }
      slot = j;
    }
  }
  return true;
}

int RingCapacity(int64_t cutoff_ticks) {
  return static_cast<int>(std::bit_ceil(static_cast<uint64_t>(cutoff_ticks) + 2));
}

void InitRuleState(size_t n_pre, size_t n_syn, int n_post, double w_init_nS, bool rings,
                   int ring_capacity, RuleState* s) {
  const auto n_cells = static_cast<size_t>(n_post);
  s->t_last.assign(n_pre, 0);
  s->window_open.assign(n_pre, 0);
  s->open.Reset(n_pre);
  s->w_nS.assign(n_syn, w_init_nS);
  s->newest_tick.assign(n_cells, kNoStamp);
  if (rings) {
    const size_t ring = n_cells * static_cast<size_t>(ring_capacity);
    s->ring_tick.assign(ring, kNoStamp);
    s->ring_count.assign(ring, 0);
    s->n_written.assign(n_cells, 0);
  }
  s->latest_stamp = kNoStamp;
  s->latest_spike = 0;
  s->rejected_calls = 0;
}

void SaveRuleState(state::StateWriter& w, const std::string& prefix, const RuleState& s) {
  const std::string f = prefix + ".";
  w.Put(f + "latest_stamp", s.latest_stamp);
  w.Put(f + "latest_spike", s.latest_spike);
  w.Put(f + "rejected_calls", s.rejected_calls);
  w.PutVec(f + "t_last", s.t_last);
  w.PutVec(f + "window_open", s.window_open);
  w.PutVec(f + "open.prev", s.open.prev);
  w.PutVec(f + "open.next", s.open.next);
  w.Put(f + "open.head", s.open.head);
  w.Put(f + "open.tail", s.open.tail);
  w.PutVec(f + "w_nS", s.w_nS);
  s.log.SaveState(w, prefix);
  w.PutVec(f + "ring_tick", s.ring_tick);
  w.PutVec(f + "ring_count", s.ring_count);
  w.PutVec(f + "n_written", s.n_written);
  w.PutVec(f + "newest_tick", s.newest_tick);
}

namespace {

// The open-window list: a chain from head to tail over exactly the neurons with window_open = 1,
// prev/next consistent, t_last non-decreasing, every window still able to receive stamps (the
// rules close the others when a stamp arrives), all other links -1.
void CheckOpenList(state::StateReader& r, const std::string& f, const RuleState& s,
                   const RuleShape& shape) {
  const auto n = static_cast<int32_t>(s.t_last.size());
  auto in_range = [n](int32_t i) { return i >= -1 && i < n; };
  if (!in_range(s.open.head) || !in_range(s.open.tail))
    r.Fail(f + "open.head", "indices in [-1, " + std::to_string(n) + ")", "head/tail out of range");
  int32_t count = 0;
  int32_t before = -1;
  int64_t t_before = 0;
  for (int32_t cur = s.open.head; cur >= 0; cur = s.open.next[static_cast<size_t>(cur)]) {
    const size_t g = static_cast<size_t>(cur);
    const int64_t t = s.t_last[g];
    const bool ok = count < n && s.window_open[g] == 1 && s.open.prev[g] == before &&
                    in_range(s.open.next[g]) && t >= 1 && t >= t_before &&
                    (s.latest_stamp == kNoStamp || t + shape.cutoff_ticks >= s.latest_stamp - 1);
    if (!ok) {
      r.Fail(f + "open.next", "a list of the open windows by t_last",
             "neuron " + std::to_string(cur) + " at position " + std::to_string(count));
    }
    before = cur;
    t_before = t;
    ++count;
  }
  if (s.open.tail != before)
    r.Fail(f + "open.tail", std::to_string(before), std::to_string(s.open.tail));
  int32_t n_open = 0;
  for (int32_t i = 0; i < n; ++i) {
    const size_t g = static_cast<size_t>(i);
    if (s.window_open[g] > 1)
      r.Fail(f + "window_open", "0 or 1",
             std::to_string(s.window_open[g]) + " at neuron " + std::to_string(i));
    if (s.window_open[g] == 1) {
      ++n_open;
    } else if (s.open.prev[g] != -1 || s.open.next[g] != -1) {
      r.Fail(f + "open.prev", "-1 for a closed window", "a link at neuron " + std::to_string(i));
    }
  }
  if (n_open != count) {
    r.Fail(f + "window_open", std::to_string(count) + " open windows (the list)",
           std::to_string(n_open));
  }
}

// Per-cell rings: entries written >= 0, the kept entries (the newest min(n, capacity)) hold
// increasing ticks with counts >= 1, the newest being newest_tick.
void CheckRings(state::StateReader& r, const std::string& f, const RuleState& s,
                const RuleShape& shape) {
  const int64_t cap = shape.ring_capacity;
  for (size_t p = 0; p < s.n_written.size(); ++p) {
    const int64_t n = s.n_written[p];
    const int64_t newest = s.newest_tick[p];
    if (n < 0 || n >= kMaxStateTick || (n == 0) != (newest == kNoStamp)) {
      r.Fail(f + "n_written", "a count >= 0, 0 only without stamps",
             std::to_string(n) + " for cell " + std::to_string(p));
    }
    const size_t base = p * static_cast<size_t>(cap);
    int64_t t_before = kNoStamp;
    for (int64_t i = std::max<int64_t>(0, n - cap); i < n; ++i) {
      const size_t slot = base + static_cast<size_t>(i & (cap - 1));
      const int64_t t = s.ring_tick[slot];
      if (t <= t_before || s.ring_count[slot] < 1 || (i == n - 1 && t != newest)) {
        r.Fail(f + "ring_tick", "increasing ticks with counts >= 1, the last newest_tick",
               "entry " + std::to_string(i) + " of cell " + std::to_string(p));
      }
      t_before = t;
    }
  }
}

}  // namespace

void ReadRuleState(state::StateReader& r, const std::string& prefix, const RuleState& model,
                   const RuleShape& shape, RuleState* out) {
  const std::string f = prefix + ".";
  out->latest_stamp = r.Get<int64_t>(f + "latest_stamp");
  out->latest_spike = r.Get<int64_t>(f + "latest_spike");
  out->rejected_calls = r.Get<int64_t>(f + "rejected_calls");
  if (out->latest_stamp < kNoStamp || out->latest_stamp >= kMaxStateTick)
    r.Fail(f + "latest_stamp", "a tick in [-2^61, 2^62)", std::to_string(out->latest_stamp));
  if (out->latest_spike < 0 || out->latest_spike >= kMaxStateTick)
    r.Fail(f + "latest_spike", "a tick in [0, 2^62)", std::to_string(out->latest_spike));
  if (out->rejected_calls < 0)
    r.Fail(f + "rejected_calls", "a count >= 0", std::to_string(out->rejected_calls));
  ReadSized(r, f + "t_last", model.t_last, &out->t_last);
  for (size_t g = 0; g < out->t_last.size(); ++g) {
    if (out->t_last[g] < 0 || out->t_last[g] > out->latest_spike) {
      r.Fail(f + "t_last", "ticks in [0, latest_spike]",
             std::to_string(out->t_last[g]) + " at neuron " + std::to_string(g));
    }
  }
  ReadSized(r, f + "window_open", model.window_open, &out->window_open);
  ReadSized(r, f + "open.prev", model.open.prev, &out->open.prev);
  ReadSized(r, f + "open.next", model.open.next, &out->open.next);
  out->open.head = r.Get<int32_t>(f + "open.head");
  out->open.tail = r.Get<int32_t>(f + "open.tail");
  CheckOpenList(r, f, *out, shape);
  ReadSized(r, f + "w_nS", model.w_nS, &out->w_nS);
  out->log = model.log.ReadState(r, prefix);
  ReadSized(r, f + "ring_tick", model.ring_tick, &out->ring_tick);
  ReadSized(r, f + "ring_count", model.ring_count, &out->ring_count);
  ReadSized(r, f + "n_written", model.n_written, &out->n_written);
  ReadSized(r, f + "newest_tick", model.newest_tick, &out->newest_tick);
  for (size_t p = 0; p < out->newest_tick.size(); ++p) {
    if (out->newest_tick[p] > out->latest_stamp) {
      r.Fail(f + "newest_tick", "ticks <= latest_stamp",
             std::to_string(out->newest_tick[p]) + " for cell " + std::to_string(p));
    }
  }
  CheckRings(r, f, *out, shape);
}

}  // namespace detail

using detail::Bad;
using detail::CheckPositive;
using detail::CheckRange;
using detail::CheckWeightBounds;

void PfPcParams::Validate() const {
  constexpr const char* kType = "PfPcParams";
  if (exponent < 2 || exponent > 20 || exponent % 2 != 0) {
    Bad(kType, "exponent", exponent, "an even integer in [2, 20]");
  }
  CheckPositive(kType, "peak_ms", peak_ms, 1e5);
  CheckRange(kType, "a_plus", a_plus, 0.0, 1e3);
  CheckRange(kType, "a_minus", a_minus, 0.0, 1e3);
  CheckWeightBounds(kType, w_min_nS, w_max_nS);
  CheckPositive(kType, "h_ms", h_ms, 10.0);
  // The tabulated history must stay small: 20/β in ticks.
  const double cutoff_ticks = 20.0 * peak_ms / (std::atan(static_cast<double>(exponent)) * h_ms);
  if (cutoff_ticks > 1e6) {
    Bad(kType, "peak_ms", peak_ms,
        "a peak whose history cut-off 20/beta spans <= 1e6 ticks of h_ms");
  }
}

void MfVnParams::Validate() const {
  constexpr const char* kType = "MfVnParams";
  CheckPositive(kType, "n_s", n_s, 1e3);
  CheckPositive(kType, "tau_s_ms", tau_s_ms, 1e5);
  CheckPositive(kType, "n_v", n_v, 1e3);
  CheckPositive(kType, "tau_v_ms", tau_v_ms, 1e5);
  CheckRange(kType, "a_plus", a_plus, 0.0, 1e3);
  CheckRange(kType, "a_minus", a_minus, 0.0, 1e3);
  CheckWeightBounds(kType, w_min_nS, w_max_nS);
  CheckPositive(kType, "h_ms", h_ms, 10.0);
  if (20.0 * tau_s_ms / (n_s * h_ms) > 1e6) {
    Bad(kType, "tau_s_ms", tau_s_ms,
        "a width whose cut-off 20*tau_s/n_s spans <= 1e6 ticks of h_ms");
  }
  if (20.0 * tau_v_ms / (n_v * h_ms) > 1e6) {
    Bad(kType, "tau_v_ms", tau_v_ms,
        "a width whose cut-off 20*tau_v/n_v spans <= 1e6 ticks of h_ms");
  }
}

}  // namespace vorloop::brain
