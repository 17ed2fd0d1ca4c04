// The bookkeeping structures both rules share: the list of open LTD windows and the chronological
// log of teaching stamps (see plasticity.h), with the log's state I/O.
#include <algorithm>
#include <cstdint>
#include <string>
#include <vector>

#include "brain_server/plasticity/rule_scaffold.h"

namespace vorloop::brain {

void OpenWindowList::Unlink(int32_t pre) {
  const int32_t a = prev[static_cast<size_t>(pre)];
  const int32_t b = next[static_cast<size_t>(pre)];
  if (a >= 0)
    next[static_cast<size_t>(a)] = b;
  else
    head = b;
  if (b >= 0)
    prev[static_cast<size_t>(b)] = a;
  else
    tail = a;
  prev[static_cast<size_t>(pre)] = next[static_cast<size_t>(pre)] = -1;
}

void OpenWindowList::AppendToTail(int32_t pre) {
  prev[static_cast<size_t>(pre)] = tail;
  next[static_cast<size_t>(pre)] = -1;
  if (tail >= 0)
    next[static_cast<size_t>(tail)] = pre;
  else
    head = pre;
  tail = pre;
}

namespace {
// Index of tick `t` in a ring of `w` ticks; ticks may be ≤ 0 (stamps and the fill-in loop start
// anywhere).
size_t TickSlot(int64_t t, int64_t w) { return static_cast<size_t>(((t % w) + w) % w); }
}  // namespace

void StampLog::Init(int64_t cutoff_ticks, int n_post) {
  capacity_ = (cutoff_ticks + 2) * static_cast<int64_t>(n_post);
  tick.assign(static_cast<size_t>(capacity_), kNoStamp);
  post.assign(static_cast<size_t>(capacity_), 0);
  count.assign(static_cast<size_t>(capacity_), 0);
  count_upto_.assign(static_cast<size_t>(cutoff_ticks) + 2, 0);
  last_entry_.assign(static_cast<size_t>(n_post), -1);
  last_tick_.assign(static_cast<size_t>(n_post), kNoStamp);
  written_ = 0;
  latest_tick_ = kNoStamp;
}

void StampLog::Append(int32_t cell, int64_t stamp_tick) {
  const size_t c = static_cast<size_t>(cell);
  if (last_tick_[c] == stamp_tick) {  // a repeated stamp of this cell at this tick
    ++count[Slot(last_entry_[c])];
    return;
  }
  // Entries-up-to-tick for the ticks since the previous stamp (none of them has entries).
  const int64_t w = static_cast<int64_t>(count_upto_.size());
  for (int64_t tk = std::max(latest_tick_ + 1, stamp_tick - w + 1); tk < stamp_tick; ++tk) {
    count_upto_[TickSlot(tk, w)] = written_;
  }
  const size_t slot = Slot(written_);
  tick[slot] = stamp_tick;
  post[slot] = cell;
  count[slot] = 1;
  last_entry_[c] = written_;
  last_tick_[c] = stamp_tick;
  ++written_;
  count_upto_[TickSlot(stamp_tick, w)] = written_;
  latest_tick_ = stamp_tick;
}

int64_t StampLog::FirstAfter(int64_t t) const {
  if (t >= latest_tick_) return written_;
  const int64_t w = static_cast<int64_t>(count_upto_.size());
  if (t <= latest_tick_ - w) return std::max<int64_t>(0, written_ - capacity_);
  return count_upto_[TickSlot(t, w)];
}

// count_upto_ covers the ticks (latest - w, latest], w = cutoff + 2, so the entries with tick >
// latest - w + 1 = latest - cutoff - 1 start at its entry for that tick.
int64_t StampLog::LiveBegin() const {
  if (written_ == 0) return 0;
  const int64_t w = static_cast<int64_t>(count_upto_.size());
  return count_upto_[TickSlot(latest_tick_ - w + 1, w)];
}

void StampLog::SaveState(state::StateWriter& w, const std::string& prefix) const {
  if (count_upto_.empty()) return;  // never initialised: the rule does not use a log
  const std::string f = prefix + ".log.";
  w.Put(f + "written", written_);
  w.Put(f + "latest_tick", latest_tick_);
  w.PutVec(f + "count_upto", count_upto_);
  w.PutVec(f + "last_entry", last_entry_);
  w.PutVec(f + "last_tick", last_tick_);
  // The live entries in log order (their slots may wrap around the end of the storage).
  const int64_t begin = LiveBegin();
  const auto n = static_cast<size_t>(written_ - begin);
  std::vector<int64_t> live_tick(n);
  std::vector<int32_t> live_post(n), live_count(n);
  for (size_t i = 0; i < n; ++i) {
    const size_t slot = Slot(begin + static_cast<int64_t>(i));
    live_tick[i] = tick[slot];
    live_post[i] = post[slot];
    live_count[i] = count[slot];
  }
  w.PutVec(f + "tick", live_tick);
  w.PutVec(f + "post", live_post);
  w.PutVec(f + "count", live_count);
}

StampLog StampLog::ReadState(state::StateReader& r, const std::string& prefix) const {
  if (count_upto_.empty()) return StampLog{};
  const std::string f = prefix + ".log.";
  const int64_t w = static_cast<int64_t>(count_upto_.size());
  const auto n_post = static_cast<int32_t>(last_entry_.size());
  StampLog out;
  out.Init(w - 2, n_post);
  out.written_ = r.Get<int64_t>(f + "written");
  out.latest_tick_ = r.Get<int64_t>(f + "latest_tick");
  detail::ReadSized(r, f + "count_upto", count_upto_, &out.count_upto_);
  detail::ReadSized(r, f + "last_entry", last_entry_, &out.last_entry_);
  detail::ReadSized(r, f + "last_tick", last_tick_, &out.last_tick_);
  const int64_t written = out.written_;
  const int64_t latest = out.latest_tick_;
  if (written < 0 || written >= detail::kMaxStateTick)
    r.Fail(f + "written", "a count in [0, 2^62)", std::to_string(written));
  if (written == 0 ? latest != kNoStamp : !(latest > kNoStamp && latest < detail::kMaxStateTick)) {
    r.Fail(f + "latest_tick", written == 0 ? "no tick (an empty log)" : "a tick in (-2^61, 2^62)",
           std::to_string(latest));
  }
  // count_upto_ of the oldest tick it covers, T0 = latest - w + 1, is where the live entries begin;
  // it cannot precede the oldest entry still stored.
  const int64_t t0 = latest - w + 1;
  const int64_t begin = out.LiveBegin();
  const int64_t oldest = std::max<int64_t>(0, written - capacity_);
  if (begin < oldest || begin > written) {
    r.Fail(f + "count_upto",
           "a count in [" + std::to_string(oldest) + ", " + std::to_string(written) + "]",
           std::to_string(begin) + " at tick " + std::to_string(t0));
  }
  if (written == 0 && std::any_of(out.count_upto_.begin(), out.count_upto_.end(),
                                  [](int64_t c) { return c != 0; })) {
    r.Fail(f + "count_upto", "zeros (an empty log)", "a non-zero count");
  }
  std::vector<int64_t> live_tick;
  std::vector<int32_t> live_post, live_count;
  r.GetVecResize(f + "tick", &live_tick, static_cast<uint64_t>(capacity_));
  r.GetVecResize(f + "post", &live_post, static_cast<uint64_t>(capacity_));
  r.GetVecResize(f + "count", &live_count, static_cast<uint64_t>(capacity_));
  const auto n_live = static_cast<size_t>(written - begin);
  if (live_tick.size() != n_live || live_post.size() != n_live || live_count.size() != n_live) {
    r.Fail(f + "tick", std::to_string(n_live) + " live entries (from count_upto)",
           std::to_string(live_tick.size()) + ", " + std::to_string(live_post.size()) + ", " +
               std::to_string(live_count.size()) + " tick/post/count entries");
  }
  // Live entries: ticks non-decreasing in (T0, latest], cells in range, counts >= 1, at most one
  // entry per cell and tick, the last at latest_tick.
  std::vector<int64_t> cell_last(static_cast<size_t>(n_post), -1);  // index of its newest entry
  int64_t t_prev = t0 + 1;
  for (size_t i = 0; i < n_live; ++i) {
    const int64_t t = live_tick[i];
    const int32_t p = live_post[i];
    const int64_t index = begin + static_cast<int64_t>(i);
    if (t < t_prev || t > latest || p < 0 || p >= n_post || live_count[i] < 1 ||
        (cell_last[static_cast<size_t>(p)] >= 0 &&
         live_tick[static_cast<size_t>(cell_last[static_cast<size_t>(p)] - begin)] >= t)) {
      r.Fail(f + "tick", "live entries in tick order (one per cell and tick, count >= 1)",
             "entry " + std::to_string(index) + " (tick " + std::to_string(t) + ", cell " +
                 std::to_string(p) + ", count " + std::to_string(live_count[i]) + ")");
    }
    t_prev = t;
    cell_last[static_cast<size_t>(p)] = index;
    const size_t slot = out.Slot(index);
    out.tick[slot] = t;
    out.post[slot] = p;
    out.count[slot] = live_count[i];
  }
  if (written > 0 && (n_live == 0 || live_tick.back() != latest)) {
    r.Fail(f + "tick", "a last entry at latest_tick " + std::to_string(latest),
           n_live == 0 ? std::string("none") : std::to_string(live_tick.back()));
  }
  // count_upto_ of every tick T in (T0, latest]: the entries with tick <= T (FirstAfter is exact
  // only if so).
  size_t upto = 0;
  for (int64_t t = t0 + 1; written > 0 && t <= latest; ++t) {
    while (upto < n_live && live_tick[upto] <= t) ++upto;
    const int64_t c = out.count_upto_[TickSlot(t, w)];
    if (c != begin + static_cast<int64_t>(upto)) {
      r.Fail(f + "count_upto",
             std::to_string(begin + static_cast<int64_t>(upto)) + " entries up to tick " +
                 std::to_string(t),
             std::to_string(c));
    }
  }
  // Per cell: its newest entry (a repeat at that tick raises its count), live or older.
  for (int32_t c = 0; c < n_post; ++c) {
    const size_t ci = static_cast<size_t>(c);
    const int64_t e = out.last_entry_[ci];
    const int64_t t = out.last_tick_[ci];
    const bool live = cell_last[ci] >= 0;
    const bool ok =
        live ? e == cell_last[ci] && t == live_tick[static_cast<size_t>(cell_last[ci] - begin)]
             : (e == -1 && t == kNoStamp) || (e >= 0 && e < begin && t > kNoStamp && t <= t0);
    if (!ok) {
      r.Fail(f + "last_entry", "the newest entry of each cell",
             "entry " + std::to_string(e) + " at tick " + std::to_string(t) + " for cell " +
                 std::to_string(c));
    }
  }
  return out;
}

}  // namespace vorloop::brain
