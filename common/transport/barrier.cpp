#include "common/transport/barrier.h"

#include <poll.h>
#include <sys/eventfd.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <stdexcept>

#include "common/transport/hold.h"
#include "common/transport/state_chunks.h"

namespace vorloop::transport {
namespace {

using Clock = std::chrono::steady_clock;

std::string Ms(std::chrono::nanoseconds d) { return std::to_string(d.count() / 1'000'000) + " ms"; }

}  // namespace

const char* ToString(msg::StepStatus s) {
  switch (s) {
    case msg::STEP_OK:
      return "STEP_OK";
    case msg::STEP_REFUSED_OUT_OF_ORDER:
      return "STEP_REFUSED_OUT_OF_ORDER";
    case msg::STEP_REFUSED_WRONG_RUN:
      return "STEP_REFUSED_WRONG_RUN";
    case msg::STEP_HANDLER_FAILED:
      return "STEP_HANDLER_FAILED";
  }
  return "STEP_STATUS_UNKNOWN";
}

// ---------------------------------------------------------------------------------------------
// ServerLink

ServerLink::ServerLink(Participant& p, std::string name, uint64_t run_id)
    : participant_(p), name_(std::move(name)), run_id_(run_id) {
  const TransportConfig& cfg = p.config();
  // Every endpoint in the run's partition: other runs on the domain and outside tools that do
  // not join it never match them (docs/transport.md, "Partitions").
  const std::string partition = RunPartition(run_id_);
  hello_reader_ =
      p.MakeReader<msg::ServerHello>(topics::Hello(name_), cfg.latched_reader_profile, partition);
  state_writer_ = p.MakeWriter<msg::StateRequest>(topics::StateRequest(name_),
                                                  cfg.state_writer_profile, partition);
  state_reader_ =
      p.MakeReader<msg::StateReply>(topics::StateReply(name_), cfg.state_reader_profile, partition);
  state_waitset_.attach_condition(state_reader_->condition());
  state_waitset_.attach_condition(state_writer_->condition());
}

ServerLink::~ServerLink() {
  state_waitset_.detach_condition(state_writer_->condition());
  state_waitset_.detach_condition(state_reader_->condition());
}

std::string ServerLink::LastStatusText() const {
  if (!have_last_reply_) return "no reply yet";
  std::string s = std::string(ToString(last_reply_.status())) + " for window " +
                  std::to_string(last_reply_.window());
  if (!last_reply_.detail().empty()) s += " (" + last_reply_.detail() + ")";
  return s;
}

// ---------------------------------------------------------------------------------------------
// ServerLink: saving and restoring state (not on the hot path: it allocates freely)

namespace {

// Setup waits sleep at most this long before they look at the watched process again (a pidfd
// cannot be put into a DDS WaitSet; samples and discovery changes wake them at once).
constexpr auto kStatePoll = std::chrono::milliseconds(5);

}  // namespace

bool ServerLink::state_endpoints_matched() const {
  return state_writer_->matched_readers() > 0 && state_reader_->matched_writers() > 0;
}

std::string ServerLink::StateTransferBroken() {
  if (process_ != nullptr) {
    if (const auto st = process_->Poll()) {
      return "server process exited: " + st->Describe() + " (pid " +
             std::to_string(process_->pid()) + ")";
    }
  }
  const int matched = state_reader_->matched_writers();
  const int alive = state_reader_->alive_writers();
  state_seen_matched_ = state_seen_matched_ || matched > 0;
  state_seen_alive_ = state_seen_alive_ || alive > 0;
  if (state_seen_matched_ && matched == 0) {
    return "the server left the DDS domain (its state reply writer was unmatched)";
  }
  if (state_seen_alive_ && alive == 0) return "the server lost DDS liveliness";
  return {};
}

void ServerLink::WaitStateMatched(Clock::time_point deadline, std::chrono::nanoseconds timeout,
                                  const std::string& what) {
  for (;;) {
    if (state_endpoints_matched()) return;
    if (std::string broken = StateTransferBroken(); !broken.empty()) {
      throw std::runtime_error(what + " failed: " + broken);
    }
    const auto now = Clock::now();
    if (now >= deadline) {
      throw std::runtime_error(
          what + " failed: timed out after " + Ms(timeout) +
          " waiting for the server's state endpoints (" + topics::StateRequest(name_) + ": " +
          std::to_string(state_writer_->matched_readers()) + " readers, " +
          topics::StateReply(name_) + ": " + std::to_string(state_reader_->matched_writers()) +
          " writers); is the server running?");
    }
    dds::ConditionSeq active;
    state_waitset_.wait(active,
                        ToDdsDuration(std::min<Clock::duration>(deadline - now, kStatePoll)));
  }
}

bool ServerLink::TakeStateReply(uint64_t id) {
  while (state_reader_->Take(&state_reply_)) {
    if (state_reply_.run_id() == run_id_ && state_reply_.request_id() == id) return true;
  }
  return false;
}

void ServerLink::WaitStateReply(uint64_t id, Clock::time_point deadline,
                                std::chrono::nanoseconds timeout, const std::string& what,
                                const std::string& progress) {
  for (;;) {
    if (TakeStateReply(id)) return;
    if (std::string broken = StateTransferBroken(); !broken.empty()) {
      throw std::runtime_error(what + " failed: " + broken + " (" + progress + ")");
    }
    const auto now = Clock::now();
    if (now >= deadline) {
      throw std::runtime_error(what + " failed: timed out after " + Ms(timeout) + " (" + progress +
                               "); last step status: " + LastStatusText());
    }
    dds::ConditionSeq active;
    state_waitset_.wait(active,
                        ToDdsDuration(std::min<Clock::duration>(deadline - now, kStatePoll)));
  }
}

std::vector<uint8_t> ServerLink::SaveState(uint64_t window, std::chrono::nanoseconds timeout) {
  const auto deadline = Clock::now() + timeout;
  const std::string what =
      "SaveState(window " + std::to_string(window) + ") of server '" + name_ + "'";
  WaitStateMatched(deadline, timeout, what);
  const uint64_t id = next_request_id_++;
  state_request_.run_id(run_id_);
  state_request_.server(name_);
  state_request_.request_id(id);
  state_request_.op(msg::STATE_SAVE);
  state_request_.window(window);
  state_request_.chunk(0);
  state_request_.n_chunks(1);
  state_request_.data().clear();
  if (!state_writer_->Write(state_request_)) {
    throw std::runtime_error(what + " failed: could not publish the request on " +
                             topics::StateRequest(name_) + " (DDS write failed)");
  }
  std::vector<uint8_t> state;
  uint32_t n_chunks = 0;
  for (uint32_t next = 0; next == 0 || next < n_chunks; ++next) {
    WaitStateReply(
        id, deadline, timeout, what,
        next == 0 ? std::string("no reply yet")
                  : std::to_string(next) + " of " + std::to_string(n_chunks) + " chunks received");
    const msg::StateReply& r = state_reply_;
    if (r.status() != msg::STEP_OK) {
      expected_window_ = r.window();
      throw std::runtime_error(what + " failed: " + ToString(r.status()) + ": " + r.detail());
    }
    if (next == 0) {
      n_chunks = r.n_chunks();
      if (n_chunks == 0 || n_chunks > kMaxStateChunks) {
        throw std::runtime_error(what + " failed: the server announced " +
                                 std::to_string(n_chunks) + " chunks (expected 1.." +
                                 std::to_string(kMaxStateChunks) + ")");
      }
      // Reserve for the announced size, but never more than 64 MiB on the word of one sample.
      state.reserve(std::min<size_t>(size_t{n_chunks} * kStateChunkBytes, size_t{64} << 20));
    }
    if (r.chunk() != next || r.n_chunks() != n_chunks || r.window() != window ||
        r.data().size() > kStateChunkBytes) {
      throw std::runtime_error(
          what + " failed: inconsistent reply: chunk " + std::to_string(r.chunk()) + " of " +
          std::to_string(r.n_chunks()) + " for window " + std::to_string(r.window()) + " with " +
          std::to_string(r.data().size()) + " bytes, expected chunk " + std::to_string(next) +
          " of " + std::to_string(n_chunks) + " for window " + std::to_string(window) +
          " with at most " + std::to_string(kStateChunkBytes) + " bytes");
    }
    state.insert(state.end(), r.data().begin(), r.data().end());
  }
  expected_window_ = state_reply_.window();
  state_config_sha256_ = state_reply_.config_sha256();
  std::vector<uint8_t>().swap(state_reply_.data());  // do not keep a chunk's capacity around
  return state;
}

void ServerLink::LoadState(uint64_t window, std::span<const uint8_t> bytes,
                           std::chrono::nanoseconds timeout) {
  const auto deadline = Clock::now() + timeout;
  const std::string what = "LoadState(window " + std::to_string(window) + ", " +
                           std::to_string(bytes.size()) + " bytes) of server '" + name_ + "'";
  if (bytes.size() > kMaxStateBytes) {
    throw std::runtime_error(what + " failed: the state exceeds the limit of " +
                             std::to_string(kMaxStateBytes) + " bytes");
  }
  WaitStateMatched(deadline, timeout, what);
  const uint64_t id = next_request_id_++;
  const uint32_t n_chunks = StateChunkCount(bytes.size());
  state_request_.run_id(run_id_);
  state_request_.server(name_);
  state_request_.request_id(id);
  state_request_.op(msg::STATE_LOAD);
  state_request_.window(window);
  state_request_.n_chunks(n_chunks);
  bool answered = false;  // the server refused early (its reply is in state_reply_)
  for (uint32_t i = 0; i < n_chunks && !answered; ++i) {
    const size_t begin = size_t{i} * kStateChunkBytes;
    const size_t end = std::min(bytes.size(), begin + kStateChunkBytes);
    state_request_.chunk(i);
    state_request_.data().assign(bytes.begin() + static_cast<std::ptrdiff_t>(begin),
                                 bytes.begin() + static_cast<std::ptrdiff_t>(end));
    if (!state_writer_->Write(state_request_)) {
      std::string broken = StateTransferBroken();
      throw std::runtime_error(what + " failed: could not publish chunk " + std::to_string(i) +
                               " of " + std::to_string(n_chunks) + " on " +
                               topics::StateRequest(name_) + " (DDS write failed" +
                               (broken.empty() ? "" : ": " + broken) + ")");
    }
    // A refusal comes after the first chunk: stop sending the rest.
    answered = TakeStateReply(id);
  }
  std::vector<uint8_t>().swap(state_request_.data());
  if (!answered) {
    WaitStateReply(id, deadline, timeout, what,
                   "all " + std::to_string(n_chunks) + " chunks sent, no reply yet");
  }
  const msg::StateReply& r = state_reply_;
  expected_window_ = r.window();
  if (r.status() != msg::STEP_OK) {
    throw std::runtime_error(what + " failed: " + ToString(r.status()) + ": " + r.detail());
  }
  if (r.window() != window) {
    throw std::runtime_error(what + " failed: the server confirmed, but expects window " +
                             std::to_string(r.window()) + " next");
  }
  state_config_sha256_ = r.config_sha256();
}

// ---------------------------------------------------------------------------------------------
// Barrier

Barrier::Barrier(std::vector<ServerLink*> links, BarrierOptions opts)
    : links_(std::move(links)), opts_(opts) {
  if (links_.empty()) throw DdsError("Barrier: needs at least one server");
  shutdown_ = links_[0]->participant_.MakeWriter<msg::Shutdown>(topics::kShutdown, {},
                                                                RunPartition(links_[0]->run_id_));
  // Keep-last: a hold never waits for a reader (a stopped server must not stall a paused loop).
  hold_ = links_[0]->participant_.MakeWriter<ctl::RunHeld>(
      topics::kHold, links_[0]->participant_.config().observer_writer_profile,
      RunPartition(links_[0]->run_id_));
  hold_sample_ = std::make_unique<ctl::RunHeld>();
  timings_.wait.resize(links_.size());
  timings_.compute.resize(links_.size());
  timings_.ready.resize(links_.size());
  timings_.resends.assign(links_.size(), 0);
  exited_at_ns_ = std::make_unique<std::atomic<int64_t>[]>(links_.size());
  for (size_t i = 0; i < links_.size(); ++i) {
    ServerLink* l = links_[i];
    exited_at_ns_[i].store(0);
    waitset_.attach_condition(l->result_condition());
    if (l->process_ != nullptr) {
      pidfds_.push_back(l->process_->pidfd());
      pidfd_link_.push_back(i);
    }
  }
  waitset_.attach_condition(process_exited_);
  if (!pidfds_.empty()) {
    stop_fd_ = ::eventfd(0, EFD_CLOEXEC);
    if (stop_fd_ < 0) throw DdsError("Barrier: eventfd failed");
    watcher_ = std::thread([this] { WatchProcesses(); });
  }
}

Barrier::~Barrier() {
  if (watcher_.joinable()) {
    const uint64_t one = 1;
    [[maybe_unused]] const ssize_t n = ::write(stop_fd_, &one, sizeof one);
    watcher_.join();
  }
  if (stop_fd_ >= 0) ::close(stop_fd_);
  for (ServerLink* l : links_) waitset_.detach_condition(l->result_condition());
  waitset_.detach_condition(process_exited_);
}

// Helper thread: sleeps in poll() on the pidfds and wakes the owner thread through the
// GuardCondition when one becomes readable (the process exited). It never reaps.
void Barrier::WatchProcesses() {
  std::vector<pollfd> fds;
  fds.push_back({stop_fd_, POLLIN, 0});
  for (int fd : pidfds_) fds.push_back({fd, POLLIN, 0});
  for (;;) {
    if (::poll(fds.data(), fds.size(), -1) < 0) continue;  // EINTR
    if (fds[0].revents != 0) return;
    for (size_t i = 1; i < fds.size(); ++i) {
      if (fds[i].revents != 0) {
        fds[i].fd = -1;  // poll ignores negative fds: report each exit once
        exited_at_ns_[pidfd_link_[i - 1]].store(
            std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now().time_since_epoch())
                .count());
        process_exited_.set_trigger_value(true);
      }
    }
  }
}

Clock::time_point Barrier::NextWake(Clock::time_point deadline) const {
  for (const ServerLink* l : links_)
    if (l->done_at_ == Clock::time_point{}) deadline = std::min(deadline, l->next_resend_);
  return deadline;
}

void Barrier::Sleep(Clock::time_point deadline) {
  const auto before = Clock::now();
  dds::ConditionSeq active;
  waitset_.wait(active, ToDdsDuration(deadline - before));
  if (process_exited_.get_trigger_value()) process_exited_.set_trigger_value(false);
  NoteStall(std::max(before, deadline));
}

// Called with the latest time this thread should have been running again. A wake-up much later
// than that means this whole process did not run (SIGSTOP, swapped out, a starved machine).
void Barrier::NoteStall(Clock::time_point planned) {
  const auto now = Clock::now();
  if (now - planned < kStallSlack) return;
  self_stall_ += now - planned;
  // Our own receive threads were frozen too: give them time to deliver what arrived meanwhile.
  stall_grace_until_ = now + kStallGrace;
}

std::string Barrier::CheckAlive(size_t i, std::string* server) {
  ServerLink& l = *links_[i];
  *server = l.name_;
  const std::string window = std::to_string(next_window_);
  if (l.process_ != nullptr) {
    if (l.process_->Poll()) return DeathReport(server);
    // A local process that still runs is late at worst, whatever DDS says (a frozen process
    // also stops asserting liveliness): it is reported at the reply timeout with its state.
    static_cast<void>(l.result_matched_writers());  // read: re-arms the WaitSet
    static_cast<void>(l.result_alive_writers());
    return {};
  }
  const int matched = l.result_matched_writers();
  const int alive = l.result_alive_writers();
  l.seen_alive_ = l.seen_alive_ || alive > 0;
  if (l.ready_ && matched == 0) {
    return "server '" + l.name_ +
           "' left the DDS domain (its result writer was unmatched) during " + "window " + window +
           "; last status: " + l.LastStatusText();
  }
  if (l.seen_alive_ && alive == 0) {
    return "server '" + l.name_ + "' lost DDS liveliness during window " + window +
           " (no sign of life within its lease)" + "; last status: " + l.LastStatusText();
  }
  return {};
}

// The first server process that exited (the watcher thread's time stamps order them: a server
// that exits because another one died must not be blamed), then the others that exited too.
std::string Barrier::DeathReport(std::string* server) {
  size_t first = links_.size();
  int64_t first_ns = INT64_MAX;
  for (size_t i = 0; i < links_.size(); ++i) {
    ChildProcess* p = links_[i]->process_;
    if (p == nullptr || !p->Poll()) continue;
    const int64_t at = exited_at_ns_[i].load();
    const int64_t key = at != 0 ? at : INT64_MAX - 1;  // seen by Poll before the watcher
    if (first == links_.size() || key < first_ns) {
      first = i;
      first_ns = key;
    }
  }
  if (first == links_.size()) return {};
  const ServerLink& l = *links_[first];
  *server = l.name_;
  std::string s = "server '" + l.name_ + "' (pid " + std::to_string(l.process_->pid()) +
                  ") died during window " + std::to_string(next_window_) + ": " +
                  l.process_->Poll()->Describe() + "; last status: " + l.LastStatusText();
  for (size_t i = 0; i < links_.size(); ++i) {
    ChildProcess* p = links_[i]->process_;
    if (i == first || p == nullptr || !p->Poll()) continue;
    s += "; after it, server '" + links_[i]->name_ + "' (pid " + std::to_string(p->pid()) + ") " +
         p->Poll()->Describe() + " (see its log)";
  }
  return s;
}

// The reply timeout has passed for server l: what is known about why.
std::string Barrier::LateReport(const ServerLink& l, uint64_t window) const {
  std::string s = "server '" + l.name_ + "'";
  if (l.process_ != nullptr) s += " (pid " + std::to_string(l.process_->pid()) + ")";
  s += " did not complete window " + std::to_string(window) + " within " + Ms(opts_.reply_timeout);
  if (l.process_ != nullptr) {
    const std::string state = l.process_->RunState();
    if (!state.empty()) s += ": its process is " + state;
  }
  s += "; last status: " + l.LastStatusText();
  if (l.resends_this_window_ > 0) {
    s += "; its step was re-sent " + std::to_string(l.resends_this_window_) +
         " time(s) without an answer";
  }
  if (self_stall_ > std::chrono::nanoseconds::zero()) {
    s += "; note: the orchestrator itself did not run for " + Ms(self_stall_) +
         " of this window (stopped or starved), so part of the delay is its own";
  }
  return s;
}

BarrierResult Barrier::WaitReady() {
  const auto start = Clock::now();
  const auto deadline = start + opts_.ready_timeout;
  const auto since_start = [start] {
    return std::chrono::duration<double, std::milli>(Clock::now() - start).count();
  };
  for (;;) {
    size_t ready = 0;
    for (size_t i = 0; i < links_.size(); ++i) {
      ServerLink& l = *links_[i];
      BarrierTimings::Ready& t = timings_.ready[i];
      while (l.hello_reader_->Take(&l.hello_)) {
        if (l.hello_.run_id() != l.run_id_) continue;
        if (l.hello_.state() == msg::SERVER_READY) {
          l.ready_ = true;
          next_window_ = l.hello_.next_window();
          l.expected_window_ = l.hello_.next_window();
        }
      }
      if (l.process_ != nullptr) {
        if (const auto st = l.process_->Poll()) {
          failed_ = true;
          return {false, next_window_, l.name_,
                  "server '" + l.name_ + "' (pid " + std::to_string(l.process_->pid()) +
                      ") exited before it was ready: " + st->Describe()};
        }
      }
      // The state endpoints too, so that a SaveState/LoadState right after does not wait.
      const bool matched = l.step_matched_readers() > 0 && l.result_matched_writers() > 0 &&
                           l.state_endpoints_matched();
      if (l.ready_ && t.hello_ms < 0) t.hello_ms = since_start();
      if (matched && t.matched_ms < 0) t.matched_ms = since_start();
      if (!l.ready_ || !matched) continue;
      // Matched counts include any reader or writer in the run partition: only the answer to a
      // join probe proves the path to this server and back (the answer is taken here or in
      // ClearStatuses).
      if (!l.joined_) {
        msg::StepReply reply;
        if (l.TakeResult(topics::kJoinProbeWindow, &reply) && reply.status() == msg::STEP_OK &&
            reply.server() == l.name_) {
          l.joined_ = true;
        }
      }
      if (l.joined_ && t.joined_ms < 0) t.joined_ms = since_start();
      if (!l.joined_) {
        const auto now = Clock::now();
        if (now >= l.next_probe_) {
          // Window duration 0: the probe's t_start_ns is 0 (kJoinProbeWindow * duration would
          // overflow). A failed write is retried with the next probe.
          static_cast<void>(l.WriteStep(topics::kJoinProbeWindow, 0));
          l.next_probe_ = now + kJoinProbePeriod;
        }
        continue;
      }
      ++ready;
    }
    if (ready == links_.size() && shutdown_->matched_readers() >= static_cast<int>(links_.size())) {
      for (size_t i = 0; i + 1 < links_.size(); ++i) {
        if (links_[i]->hello_.next_window() != links_[i + 1]->hello_.next_window()) {
          failed_ = true;
          return {false, next_window_, links_[i + 1]->name_,
                  "servers disagree on the first window: '" + links_[i]->name_ + "' expects " +
                      std::to_string(links_[i]->hello_.next_window()) + ", '" +
                      links_[i + 1]->name_ + "' expects " +
                      std::to_string(links_[i + 1]->hello_.next_window())};
        }
      }
      timings_.ready_ms = since_start();
      return {true, next_window_, {}, {}};
    }
    if (Clock::now() >= deadline) {
      for (ServerLink* l : links_) {
        if (!l->ready_) {
          failed_ = true;
          return {false, next_window_, l->name_,
                  "server '" + l->name_ + "' did not announce READY for run " +
                      std::to_string(l->run_id_) + " within " + Ms(opts_.ready_timeout) +
                      " (matched: " + std::to_string(l->hello_reader_->matched_writers()) +
                      " writer(s) of " + topics::Hello(l->name_) + ", " +
                      std::to_string(l->step_matched_readers()) + " step reader(s), " +
                      std::to_string(l->result_matched_writers()) + " result writer(s))"};
        }
      }
      for (ServerLink* l : links_) {
        if (!l->joined_ && l->next_probe_ != Clock::time_point{}) {
          failed_ = true;
          return {false, next_window_, l->name_,
                  "server '" + l->name_ + "' announced READY for run " +
                      std::to_string(l->run_id_) + " but did not answer the join probe on " +
                      topics::Input(l->name_) + " -> " + topics::Output(l->name_) + " within " +
                      Ms(opts_.ready_timeout) +
                      " (matched: " + std::to_string(l->step_matched_readers()) +
                      " step reader(s), " + std::to_string(l->result_matched_writers()) +
                      " result writer(s), which may be other participants of the run partition; "
                      "is the server of an older version or its network one-way?)"};
        }
      }
      std::string state;
      for (ServerLink* l : links_) {
        state += " '" + l->name_ + "': step " + std::to_string(l->step_matched_readers()) +
                 ", result " + std::to_string(l->result_matched_writers()) + ", state " +
                 std::to_string(l->state_writer_->matched_readers()) + "/" +
                 std::to_string(l->state_reader_->matched_writers()) + ";";
      }
      failed_ = true;
      return {false,
              next_window_,
              {},
              "servers announced READY but their endpoints did not all match within " +
                  Ms(opts_.ready_timeout) + " (matched peers:" + state + " shutdown " +
                  std::to_string(shutdown_->matched_readers()) + " of " +
                  std::to_string(links_.size()) + ")"};
    }
    // Start-up only: discovery progress is polled at 5 ms (no per-window cost).
    Sleep(std::min(deadline, Clock::now() + std::chrono::milliseconds(5)));
    ClearStatuses();
  }
}

// Outside Step() nothing is expected on the result topics: pending samples are dropped, the
// discovery statuses read, so that the WaitSet does not stay triggered.
void Barrier::ClearStatuses() {
  for (ServerLink* l : links_) {
    msg::StepReply reply;
    if (l->TakeResult(topics::kJoinProbeWindow, &reply) && reply.status() == msg::STEP_OK &&
        reply.server() == l->name_) {
      l->joined_ = true;
    }
    static_cast<void>(l->result_matched_writers());
    static_cast<void>(l->result_alive_writers());
  }
}

BarrierResult Barrier::Step(uint64_t window) {
  BarrierResult r = Send(window);
  if (!r.ok) return r;
  return Wait(window);
}

BarrierResult Barrier::Send(uint64_t window) {
  if (failed_) return {false, window, {}, "the barrier has already failed; the run is over"};
  if (in_flight_ || window != next_window_) {
    failed_ = true;
    return {
        false,
        window,
        {},
        "Barrier::Send(" + std::to_string(window) + ") out of order: " +
            (in_flight_ ? "window " + std::to_string(next_window_) + " was sent and not waited for"
                        : "expected window " + std::to_string(next_window_))};
  }
  send_start_ = Clock::now();
  self_stall_ = std::chrono::nanoseconds::zero();
  stall_grace_until_ = {};
  const auto duration_ns = static_cast<uint64_t>(opts_.window_duration.count());
  for (ServerLink* l : links_) {
    l->done_at_ = {};
    if (!l->WriteStep(window, duration_ns)) {
      failed_ = true;
      return {false, window, l->name_,
              "could not publish the step of window " + std::to_string(window) + " to server '" +
                  l->name_ + "' (DDS write failed); last status: " + l->LastStatusText()};
    }
  }
  sent_at_ = Clock::now();
  timings_.send.Record(sent_at_ - send_start_);
  for (ServerLink* l : links_) {
    l->resends_this_window_ = 0;
    if (opts_.resend_after.count() <= 0) {
      l->next_resend_ = Clock::time_point::max();
      continue;
    }
    // A slow server (a large network) is not re-sent every window: at least 4 x its last compute.
    l->resend_delay_ = std::max<std::chrono::nanoseconds>(
        opts_.resend_after, 4 * std::chrono::nanoseconds(l->last_compute_ns()));
    l->next_resend_ = sent_at_ + l->resend_delay_;
  }
  in_flight_ = true;
  return {true, window, {}, {}};
}

BarrierResult Barrier::Wait(uint64_t window) {
  if (failed_) return {false, window, {}, "the barrier has already failed; the run is over"};
  if (!in_flight_ || window != next_window_) {
    failed_ = true;
    return {false,
            window,
            {},
            "Barrier::Wait(" + std::to_string(window) + ") out of order: " +
                (in_flight_ ? "window " + std::to_string(next_window_) + " is in flight"
                            : "no window was sent (call Send first)")};
  }
  const auto wait_start = Clock::now();
  // The reply timeout counts from the end of Send: the caller's own work in between is part of it.
  const auto deadline = sent_at_ + opts_.reply_timeout;
  NoteStall(deadline);  // the caller's work outlasted the timeout: that delay is ours
  const auto fail = [this](BarrierResult r) {
    failed_ = true;
    in_flight_ = false;
    return r;
  };

  size_t done = 0;
  for (;;) {
    for (size_t i = 0; i < links_.size(); ++i) {
      ServerLink& l = *links_[i];
      if (l.done_at_ != Clock::time_point{}) {
        // Keeps the WaitSet from waking for this one's discovery changes (read = acknowledged).
        static_cast<void>(l.result_matched_writers());
        static_cast<void>(l.result_alive_writers());
        continue;
      }
      if (l.TakeResult(window, &l.last_reply_)) {
        l.have_last_reply_ = true;
        l.expected_window_ = l.last_reply_.expected_window();
        if (l.last_reply_.status() != msg::STEP_OK) {
          return fail({false, window, l.name_,
                       "server '" + l.name_ + "' failed window " + std::to_string(window) + ": " +
                           l.LastStatusText()});
        }
        l.done_at_ = Clock::now();
        timings_.wait[i].Record(l.done_at_ - sent_at_);
        timings_.compute[i].Record(std::chrono::nanoseconds(l.last_reply_.compute_ns()));
        ++done;
        continue;
      }
      std::string server;
      std::string dead = CheckAlive(i, &server);
      if (!dead.empty()) return fail({false, window, std::move(server), std::move(dead)});
      if (Clock::now() >= l.next_resend_) {
        // No result yet: the step or its result may have been lost (a best-effort reader).
        if (!l.ResendStep()) {
          return fail({false, window, l.name_,
                       "could not re-send the step of window " + std::to_string(window) +
                           " to server '" + l.name_ +
                           "' (DDS write failed); last status: " + l.LastStatusText()});
        }
        ++l.resends_this_window_;
        ++timings_.resends[i];
        l.resend_delay_ *= 2;
        l.next_resend_ = Clock::now() + l.resend_delay_;
      }
    }
    if (done == links_.size()) break;
    const auto now = Clock::now();
    if (now >= deadline) {
      // After a stall of this process, its receive threads deliver late: wait for them a little.
      if (now < stall_grace_until_) {
        Sleep(NextWake(stall_grace_until_));
        continue;
      }
      for (ServerLink* l : links_) {
        if (l->done_at_ != Clock::time_point{}) continue;
        return fail({false, window, l->name_, LateReport(*l, window)});
      }
    }
    Sleep(NextWake(deadline));
  }
  const auto t_done = Clock::now();
  timings_.round_trip.Record(t_done - send_start_);
  timings_.blocked.Record(t_done - wait_start);
  in_flight_ = false;
  ++next_window_;
  return {true, window, {}, {}};
}

BarrierResult Barrier::ResumeAt(uint64_t window) {
  const std::string what = "Barrier::ResumeAt(" + std::to_string(window) + ") refused: ";
  if (failed_) return {false, window, {}, what + "the barrier has already failed"};
  if (in_flight_) {
    return {false,
            window,
            {},
            what + "window " + std::to_string(next_window_) + " was sent and not waited for"};
  }
  for (ServerLink* l : links_) {
    if (l->expected_window_ != window) {
      return {false, window, l->name_,
              what + "server '" + l->name_ + "' expects window " +
                  std::to_string(l->expected_window_) + " next (load its state for window " +
                  std::to_string(window) + " first)"};
    }
  }
  next_window_ = window;
  return {true, window, {}, {}};
}

bool Barrier::Hold(uint64_t window) {
  if (in_flight_ || failed_ || window != next_window_) return false;
  hold_sample_->run_id(links_[0]->run_id_);
  hold_sample_->window(window);
  return hold_->Write(*hold_sample_);
}

std::vector<std::string> Barrier::Shutdown(const std::string& reason) {
  msg::Shutdown sd;
  sd.run_id(links_[0]->run_id_);
  // The window in flight (sent, not waited for), else the last one completed.
  sd.window(in_flight_ || next_window_ == 0 ? next_window_ : next_window_ - 1);
  sd.server("");
  sd.reason(reason);
  shutdown_->Write(sd);
  const auto deadline = Clock::now() + opts_.shutdown_timeout;
  for (;;) {
    std::vector<std::string> pending;
    for (ServerLink* l : links_) {
      while (l->hello_reader_->Take(&l->hello_)) {
        if (l->hello_.run_id() == l->run_id_ && l->hello_.state() == msg::SERVER_STOPPED) {
          l->stopped_ = true;
        }
      }
      const bool exited = l->process_ != nullptr && l->process_->Poll().has_value();
      if (!l->stopped_ && !exited) pending.push_back(l->name_);
    }
    if (pending.empty() || Clock::now() >= deadline) return pending;
    Sleep(std::min(deadline, Clock::now() + std::chrono::milliseconds(5)));
    ClearStatuses();
  }
}

std::string Barrier::TimingsJson() const {
  std::string s = "{\"send\":" + timings_.send.ToJson() +
                  ",\"round_trip\":" + timings_.round_trip.ToJson() +
                  ",\"blocked\":" + timings_.blocked.ToJson() + ",\"wait\":{";
  for (size_t i = 0; i < links_.size(); ++i) {
    s += (i ? ",\"" : "\"") + links_[i]->name_ + "\":" + timings_.wait[i].ToJson();
  }
  s += "},\"compute\":{";
  for (size_t i = 0; i < links_.size(); ++i) {
    s += (i ? ",\"" : "\"") + links_[i]->name_ + "\":" + timings_.compute[i].ToJson();
  }
  char num[64];
  std::snprintf(num, sizeof num, "%.1f", timings_.ready_ms);
  s += std::string("},\"ready_ms\":{\"total\":") + num;
  for (size_t i = 0; i < links_.size(); ++i) {
    const BarrierTimings::Ready& t = timings_.ready[i];
    std::snprintf(num, sizeof num, "{\"hello\":%.1f,\"matched\":%.1f,\"joined\":%.1f}", t.hello_ms,
                  t.matched_ms, t.joined_ms);
    s += ",\"" + links_[i]->name_ + "\":" + num;
  }
  s += "},\"resends\":{";
  for (size_t i = 0; i < links_.size(); ++i) {
    s += (i ? ",\"" : "\"") + links_[i]->name_ + "\":" + std::to_string(timings_.resends[i]);
  }
  return s + "}}";
}

}  // namespace vorloop::transport
