// Client side of the lockstep protocol (v2; the orchestrator): one ServerClient per server, and a
// Barrier that advances all of them through window k together:
//
//   Step(k): for every server: publish one step sample {StepRequest k, input k}
//            -> the servers run in parallel
//            -> wait until every server has delivered its result sample {StepReply k, output k}
//               with STEP_OK, or fail: a refusal or failure status, a reply timeout, a server
//               process that exited (pidfd), or a server whose writers were unmatched or lost
//               liveliness (DDS). A failure names the server, the window and its last status.
//
// Nothing here depends on wall-clock time except the timeouts. Step() never hangs: every wait is
// bounded by BarrierOptions::reply_timeout. After a failure the caller calls Shutdown() (stops
// the servers that are still alive) and destroys the ChildProcesses (kills what remains).
//
// Threads: one thread owns the Barrier and its clients. A helper thread only watches the server
// processes' pidfds and wakes the owner (GuardCondition); it touches nothing else.
#pragma once

#include <chrono>
#include <cstdint>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <fastdds/dds/core/condition/GuardCondition.hpp>

#include "common/transport/child_process.h"
#include "common/transport/dds.h"
#include "common/transport/histogram.h"
#include "common/transport/topics.h"

namespace vorloop::transport {

const char* ToString(msg::StepStatus s);

/// The untyped part of a client: the hello endpoint and the state of the last exchange. Owned by
/// the caller; the Barrier only borrows it.
class ServerLink {
 public:
  virtual ~ServerLink();
  const std::string& name() const { return name_; }
  /// Optional: the local process of this server, watched for exit by the Barrier.
  void WatchProcess(ChildProcess* p) { process_ = p; }
  ChildProcess* process() const { return process_; }
  /// The server's latest announcement (valid once Ready).
  const msg::ServerHello& hello() const { return hello_; }
  /// Last reply received for this run ("no reply yet" before the first).
  std::string LastStatusText() const;
  /// Wall time the server reported for its last window (StepReply.compute_ns), 0 before the first.
  uint64_t last_compute_ns() const { return have_last_reply_ ? last_reply_.compute_ns() : 0; }

 protected:
  ServerLink(Participant& p, std::string name, uint64_t run_id);
  /// Fills the step request (and the input's run_id/window) of `window` and publishes the step.
  virtual bool WriteStep(uint64_t window, uint64_t duration_ns) = 0;
  /// Takes every pending result; the one of (run, window), if any, has its reply swapped into
  /// *reply (and, if STEP_OK, its output becomes output()). Returns whether it was found.
  virtual bool TakeResult(uint64_t window, msg::StepReply* reply) = 0;
  virtual int step_matched_readers() const = 0;
  virtual int result_matched_writers() const = 0;
  virtual int result_alive_writers() const = 0;
  virtual dds::StatusCondition& result_condition() = 0;

  uint64_t run_id() const { return run_id_; }

 private:
  friend class Barrier;
  Participant& participant_;
  std::string name_;
  uint64_t run_id_;
  ChildProcess* process_{nullptr};
  std::unique_ptr<Reader<msg::ServerHello>> hello_reader_;
  msg::ServerHello hello_;
  bool ready_{false};
  bool stopped_{false};
  msg::StepReply last_reply_;
  bool have_last_reply_{false};
  bool seen_alive_{false};
  std::chrono::steady_clock::time_point done_at_{};
};

/// A client for one server with input type In and output type Out (on the wire: StepOf<In> and
/// ResultOf<Out>, msg_traits.h).
template <class In, class Out>
class ServerClient final : public ServerLink {
 public:
  ServerClient(Participant& p, std::string name, uint64_t run_id)
      : ServerLink(p, name, run_id),
        steps_(p.MakeWriter<StepOf<In>>(topics::Input(name))),
        results_(p.MakeReader<ResultOf<Out>>(topics::Output(name))) {
    step_.request().server(name);
  }

  /// The input of the next window; fill it before Barrier::Step (run_id and window are set by
  /// the barrier). It keeps its contents between windows.
  In& next_input() { return step_.input(); }
  /// The output of the last completed window (valid after a successful Barrier::Step).
  const Out& output() const { return result_.output(); }

 private:
  bool WriteStep(uint64_t window, uint64_t duration_ns) override {
    msg::StepRequest& r = step_.request();
    r.run_id(run_id());
    r.window(window);
    r.t_start_ns(window * duration_ns);
    r.duration_ns(duration_ns);
    step_.input().run_id(run_id());
    step_.input().window(window);
    return steps_->Write(step_);
  }
  bool TakeResult(uint64_t window, msg::StepReply* reply) override {
    bool found = false;
    while (results_->Take(&scratch_)) {
      const msg::StepReply& r = scratch_.reply();
      if (r.run_id() != run_id() || r.window() != window) continue;  // stale
      found = true;
      std::swap(*reply, scratch_.reply());
      if (reply->status() == msg::STEP_OK) std::swap(result_, scratch_);
    }
    return found;
  }
  int step_matched_readers() const override { return steps_->matched_readers(); }
  int result_matched_writers() const override { return results_->matched_writers(); }
  int result_alive_writers() const override { return results_->alive_writers(); }
  dds::StatusCondition& result_condition() override { return results_->condition(); }

  std::unique_ptr<Writer<StepOf<In>>> steps_;
  std::unique_ptr<Reader<ResultOf<Out>>> results_;
  StepOf<In> step_;
  ResultOf<Out> result_;   // the last STEP_OK result; output() is its output
  ResultOf<Out> scratch_;  // samples are taken into this, then swapped into result_
};

struct BarrierOptions {
  std::chrono::nanoseconds ready_timeout{std::chrono::seconds(20)};  // start-up + discovery
  std::chrono::nanoseconds reply_timeout{std::chrono::seconds(5)};   // per window
  std::chrono::nanoseconds window_duration{std::chrono::milliseconds(10)};
  std::chrono::nanoseconds shutdown_timeout{std::chrono::seconds(2)};
};

struct BarrierResult {
  bool ok{true};
  uint64_t window{0};
  std::string server;  // the first server that failed (empty if ok)
  std::string detail;  // complete message: server, window, last status, cause
};

/// Per-stage timings of Step(), in nanoseconds.
struct BarrierTimings {
  LogHistogram send;                  // writing all inputs and requests
  LogHistogram round_trip;            // Step() start -> the last server done
  std::vector<LogHistogram> wait;     // per server (Barrier order): end of send -> that server done
  std::vector<LogHistogram> compute;  // per server: compute_ns reported in its replies
};

class Barrier {
 public:
  /// `links` are borrowed and must outlive the Barrier; their order is the report order.
  Barrier(std::vector<ServerLink*> links, BarrierOptions opts = {});
  ~Barrier();
  Barrier(const Barrier&) = delete;
  Barrier& operator=(const Barrier&) = delete;

  /// Waits until every server announced READY for this run and all endpoint pairs are matched.
  BarrierResult WaitReady();
  /// Advances all servers through window `window` (must be the next window). See file comment.
  BarrierResult Step(uint64_t window);
  /// Asks every server to stop (Shutdown) and waits up to shutdown_timeout for their STOPPED
  /// announcements. Returns the names of the servers that did not confirm.
  std::vector<std::string> Shutdown(const std::string& reason);

  uint64_t next_window() const { return next_window_; }
  const BarrierTimings& timings() const { return timings_; }
  /// {"send":{...},"round_trip":{...},"wait":{"brain":{...},...},"compute":{...}}
  std::string TimingsJson() const;

 private:
  // Checks server i's process and DDS state; returns a failure detail or "".
  std::string CheckAlive(size_t i);
  void Wait(std::chrono::steady_clock::time_point deadline);
  void ClearStatuses();  // reads the discovery statuses so that the WaitSet does not stay awake
  void WatchProcesses();

  std::vector<ServerLink*> links_;
  BarrierOptions opts_;
  uint64_t next_window_{0};
  bool failed_{false};
  std::unique_ptr<Writer<msg::Shutdown>> shutdown_;
  dds::WaitSet waitset_;
  dds::GuardCondition process_exited_;
  std::vector<int> pidfds_;
  int stop_fd_{-1};  // eventfd that ends the watcher thread
  std::thread watcher_;
  BarrierTimings timings_;
};

}  // namespace vorloop::transport
