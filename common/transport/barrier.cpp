#include "common/transport/barrier.h"

#include <poll.h>
#include <sys/eventfd.h>
#include <unistd.h>

#include <algorithm>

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
  hello_reader_ = p.MakeReader<msg::ServerHello>(topics::Hello(name_), cfg.latched_reader_profile);
}

ServerLink::~ServerLink() = default;

std::string ServerLink::LastStatusText() const {
  if (!have_last_reply_) return "no reply yet";
  std::string s = std::string(ToString(last_reply_.status())) + " for window " +
                  std::to_string(last_reply_.window());
  if (!last_reply_.detail().empty()) s += " (" + last_reply_.detail() + ")";
  return s;
}

// ---------------------------------------------------------------------------------------------
// Barrier

Barrier::Barrier(std::vector<ServerLink*> links, BarrierOptions opts)
    : links_(std::move(links)), opts_(opts) {
  if (links_.empty()) throw DdsError("Barrier: needs at least one server");
  shutdown_ = links_[0]->participant_.MakeWriter<msg::Shutdown>(topics::kShutdown);
  timings_.wait.resize(links_.size());
  timings_.compute.resize(links_.size());
  for (ServerLink* l : links_) {
    waitset_.attach_condition(l->result_condition());
    if (l->process_ != nullptr) pidfds_.push_back(l->process_->pidfd());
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
        process_exited_.set_trigger_value(true);
      }
    }
  }
}

void Barrier::Wait(Clock::time_point deadline) {
  dds::ConditionSeq active;
  waitset_.wait(active, ToDdsDuration(deadline - Clock::now()));
  if (process_exited_.get_trigger_value()) process_exited_.set_trigger_value(false);
}

std::string Barrier::CheckAlive(size_t i) {
  ServerLink& l = *links_[i];
  const std::string window = std::to_string(next_window_);
  if (l.process_ != nullptr) {
    if (const auto st = l.process_->Poll()) {
      return "server '" + l.name_ + "' (pid " + std::to_string(l.process_->pid()) +
             ") died during window " + window + ": " + st->Describe() +
             "; last status: " + l.LastStatusText();
    }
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
           "; last status: " + l.LastStatusText();
  }
  return {};
}

BarrierResult Barrier::WaitReady() {
  const auto deadline = Clock::now() + opts_.ready_timeout;
  for (;;) {
    size_t ready = 0;
    for (size_t i = 0; i < links_.size(); ++i) {
      ServerLink& l = *links_[i];
      while (l.hello_reader_->Take(&l.hello_)) {
        if (l.hello_.run_id() != l.run_id_) continue;
        if (l.hello_.state() == msg::SERVER_READY) {
          l.ready_ = true;
          next_window_ = l.hello_.next_window();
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
      const bool matched = l.step_matched_readers() > 0 && l.result_matched_writers() > 0;
      if (l.ready_ && matched) ++ready;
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
      return {true, next_window_, {}, {}};
    }
    if (Clock::now() >= deadline) {
      for (ServerLink* l : links_) {
        if (!l->ready_) {
          failed_ = true;
          return {false, next_window_, l->name_,
                  "server '" + l->name_ + "' did not announce READY for run " +
                      std::to_string(l->run_id_) + " within " + Ms(opts_.ready_timeout)};
        }
      }
      std::string state;
      for (ServerLink* l : links_) {
        state += " '" + l->name_ + "': step " + std::to_string(l->step_matched_readers()) +
                 ", result " + std::to_string(l->result_matched_writers()) + ";";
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
    Wait(std::min(deadline, Clock::now() + std::chrono::milliseconds(5)));
    ClearStatuses();
  }
}

// Outside Step() nothing is expected on the result topics: pending samples are dropped, the
// discovery statuses read, so that the WaitSet does not stay triggered.
void Barrier::ClearStatuses() {
  for (ServerLink* l : links_) {
    msg::StepReply ignored;
    l->TakeResult(UINT64_MAX, &ignored);
    static_cast<void>(l->result_matched_writers());
    static_cast<void>(l->result_alive_writers());
  }
}

BarrierResult Barrier::Step(uint64_t window) {
  if (failed_) return {false, window, {}, "the barrier has already failed; the run is over"};
  if (window != next_window_) {
    failed_ = true;
    return {false,
            window,
            {},
            "Barrier::Step(" + std::to_string(window) + ") out of order: expected window " +
                std::to_string(next_window_)};
  }
  const auto t0 = Clock::now();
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
  const auto t_sent = Clock::now();
  timings_.send.Record(t_sent - t0);
  const auto deadline = t_sent + opts_.reply_timeout;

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
        if (l.last_reply_.status() != msg::STEP_OK) {
          failed_ = true;
          return {false, window, l.name_,
                  "server '" + l.name_ + "' failed window " + std::to_string(window) + ": " +
                      l.LastStatusText()};
        }
        l.done_at_ = Clock::now();
        timings_.wait[i].Record(l.done_at_ - t_sent);
        timings_.compute[i].Record(std::chrono::nanoseconds(l.last_reply_.compute_ns()));
        ++done;
        continue;
      }
      std::string dead = CheckAlive(i);
      if (!dead.empty()) {
        failed_ = true;
        return {false, window, l.name_, std::move(dead)};
      }
    }
    if (done == links_.size()) break;
    if (Clock::now() >= deadline) {
      for (ServerLink* l : links_) {
        if (l->done_at_ != Clock::time_point{}) continue;
        failed_ = true;
        return {false, window, l->name_,
                "server '" + l->name_ + "' did not complete window " + std::to_string(window) +
                    " within " + Ms(opts_.reply_timeout) + "; last status: " + l->LastStatusText()};
      }
    }
    Wait(deadline);
  }
  timings_.round_trip.Record(Clock::now() - t0);
  ++next_window_;
  return {true, window, {}, {}};
}

std::vector<std::string> Barrier::Shutdown(const std::string& reason) {
  msg::Shutdown sd;
  sd.run_id(links_[0]->run_id_);
  sd.window(next_window_ == 0 ? 0 : next_window_ - 1);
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
    Wait(std::min(deadline, Clock::now() + std::chrono::milliseconds(5)));
    ClearStatuses();
  }
}

std::string Barrier::TimingsJson() const {
  std::string s = "{\"send\":" + timings_.send.ToJson() +
                  ",\"round_trip\":" + timings_.round_trip.ToJson() + ",\"wait\":{";
  for (size_t i = 0; i < links_.size(); ++i) {
    s += (i ? ",\"" : "\"") + links_[i]->name_ + "\":" + timings_.wait[i].ToJson();
  }
  s += "},\"compute\":{";
  for (size_t i = 0; i < links_.size(); ++i) {
    s += (i ? ",\"" : "\"") + links_[i]->name_ + "\":" + timings_.compute[i].ToJson();
  }
  return s + "}}";
}

}  // namespace vorloop::transport
