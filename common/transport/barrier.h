// Client side of the lockstep protocol (v2; the orchestrator): one ServerClient per server, and a
// Barrier that advances all of them through window k together:
//
//   Step(k) = Send(k) + Wait(k):
//   Send(k): for every server: publish one step sample {StepRequest k, input k}
//            -> the servers run in parallel (the caller may do in-process work now)
//   Wait(k): wait until every server has delivered its result sample {StepReply k, output k}
//            with STEP_OK, or fail: a refusal or failure status, a reply timeout, a server
//            process that exited (pidfd), or a server whose writers were unmatched or lost
//            liveliness (DDS). A failure names the server, the window and its last status.
//
// Between windows (after Wait, before the next Send), ServerLink::SaveState/LoadState fetch or
// replace one server's complete state (checkpoint/resume, vl/<server>/state_*), and
// Barrier::ResumeAt(k) lets a barrier over servers whose state was just loaded continue at k.
//
// Re-sends. With the `shm` participant profile the participants' step-topic readers are best
// effort (Participant::StepReaderProfile, configs/dds/vorloop_profiles.xml): fewer messages per
// window, but DDS no longer repairs a lost sample. So Wait() publishes a server's step again
// when its result is late (BarrierOptions::resend_after, doubling), and a server answers a
// request of the window it has just computed with that window's result again, without running
// it twice (step_server.h). A re-send changes nothing but the time: every window is computed
// once, in order. The count per server is in TimingsJson ("resends") and in a late report.
//
// Nothing here depends on wall-clock time except the timeouts. Send/Wait never hang: every wait
// is bounded by BarrierOptions::reply_timeout. After a failure the caller calls Shutdown() (stops
// the servers that are still alive) and destroys the ChildProcesses (kills what remains).
//
// Threads: one thread owns the Barrier and its clients (also for SaveState/LoadState). A helper
// thread only watches the server processes' pidfds and wakes the owner (GuardCondition); it
// touches nothing else.
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <thread>
#include <vector>

#include <fastdds/dds/core/condition/GuardCondition.hpp>

#include "common/transport/child_process.h"
#include "common/transport/dds.h"
#include "common/transport/histogram.h"
#include "common/transport/topics.h"

namespace vorloop::ctl {
class RunHeld;
}  // namespace vorloop::ctl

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
  /// The window the server expects next, as it last reported it (ServerHello, StepReply or
  /// StateReply); 0 before it reported anything.
  uint64_t expected_window() const { return expected_window_; }

  /// [setup, between windows] The server's complete state before window `window`, which must be
  /// the window it expects next (i.e. the state between window-1 and window). The bytes are the
  /// server's own format, reassembled from its chunks. Throws std::runtime_error with a complete
  /// message (server, window, and the server's detail, "timed out after N ms" or "server process
  /// exited: ...") if the server refuses, fails, exits or does not answer within `timeout`.
  std::vector<uint8_t> SaveState(uint64_t window, std::chrono::nanoseconds timeout);
  /// [setup, between windows] Sends `bytes` (from SaveState of the same kind of server) to the
  /// server, which loads them and then expects window `window` next. Throws like SaveState;
  /// after a failure the server keeps its previous state and expected window.
  void LoadState(uint64_t window, std::span<const uint8_t> bytes, std::chrono::nanoseconds timeout);
  /// The configuration hash (hex SHA-256) the server reported with its last state reply, to be
  /// stored with a checkpoint and compared on resume; "" before the first state reply.
  const std::string& state_config_sha256() const { return state_config_sha256_; }

 protected:
  ServerLink(Participant& p, std::string name, uint64_t run_id);
  /// Fills the step request (and the input's run_id/window) of `window` and publishes the step.
  virtual bool WriteStep(uint64_t window, uint64_t duration_ns) = 0;
  /// Publishes the last WriteStep's sample again, as it was sent (a re-send, see Barrier).
  virtual bool ResendStep() = 0;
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
  using Clock = std::chrono::steady_clock;
  // State transfer helpers; `what` starts every error message ("SaveState(window 5) of server
  // 'brain'"). They throw std::runtime_error.
  void WaitStateMatched(Clock::time_point deadline, std::chrono::nanoseconds timeout,
                        const std::string& what);
  /// Takes state replies until one of request `id` is in state_reply_ (stale ones are dropped);
  /// non-blocking. Returns whether one was found.
  bool TakeStateReply(uint64_t id);
  /// Waits for the next state reply of request `id` (see TakeStateReply) until `deadline`.
  /// `progress` is appended to a timeout message.
  void WaitStateReply(uint64_t id, Clock::time_point deadline, std::chrono::nanoseconds timeout,
                      const std::string& what, const std::string& progress);
  /// A failure detail if the watched process exited or the server's state writer is gone, else "".
  std::string StateTransferBroken();
  bool state_endpoints_matched() const;

  Participant& participant_;
  std::string name_;
  uint64_t run_id_;
  ChildProcess* process_{nullptr};
  std::unique_ptr<Reader<msg::ServerHello>> hello_reader_;
  msg::ServerHello hello_;
  bool ready_{false};
  bool joined_{false};              // a join probe of this run was answered (see WaitReady)
  Clock::time_point next_probe_{};  // when WaitReady sends the next join probe
  bool stopped_{false};
  msg::StepReply last_reply_;
  bool have_last_reply_{false};
  bool seen_alive_{false};
  uint64_t expected_window_{0};
  Clock::time_point done_at_{};
  // Re-sends of the window in flight (see Barrier, "Re-sends"): when the next one is due, the
  // delay after it, and how many were sent.
  Clock::time_point next_resend_{};
  std::chrono::nanoseconds resend_delay_{0};
  uint64_t resends_this_window_{0};

  std::unique_ptr<Writer<msg::StateRequest>> state_writer_;
  std::unique_ptr<Reader<msg::StateReply>> state_reader_;
  dds::WaitSet state_waitset_;       // state reader (data, discovery) and writer (matched)
  msg::StateRequest state_request_;  // scratch, reused
  msg::StateReply state_reply_;      // the taken sample
  uint64_t next_request_id_{1};
  bool state_seen_matched_{false};
  bool state_seen_alive_{false};
  std::string state_config_sha256_;
};

/// A client for one server with input type In and output type Out (on the wire: StepOf<In> and
/// ResultOf<Out>, msg_traits.h).
template <class In, class Out>
class ServerClient final : public ServerLink {
 public:
  ServerClient(Participant& p, std::string name, uint64_t run_id)
      : ServerLink(p, name, run_id),
        steps_(p.MakeWriter<StepOf<In>>(topics::Input(name), {}, RunPartition(run_id))),
        results_(p.MakeReader<ResultOf<Out>>(topics::Output(name), p.StepReaderProfile(),
                                             RunPartition(run_id))) {
    step_.request().server(name);
  }

  /// The input of the next window; fill it before Barrier::Step (run_id and window are set by
  /// the barrier). It keeps its contents between windows.
  In& next_input() { return step_.input(); }
  const In& next_input() const { return step_.input(); }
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
    // The caller may change next_input() before the window's result is in; a re-send must
    // repeat what was sent. Copy-assignment: no allocation once the capacities have grown.
    sent_ = step_;
    return steps_->Write(sent_);
  }
  bool ResendStep() override { return steps_->Write(sent_); }
  bool TakeResult(uint64_t window, msg::StepReply* reply) override {
    bool found = false;
    while (results_->Take(&scratch_)) {
      const msg::StepReply& r = scratch_.reply();
      if (r.run_id() != run_id() || r.window() != window) continue;  // stale
      found = true;
      std::swap(*reply, scratch_.reply());
      // A join probe's answer has an empty output: output() stays the last window's.
      if (reply->status() == msg::STEP_OK && window != topics::kJoinProbeWindow) {
        std::swap(result_, scratch_);
      }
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
  StepOf<In> sent_;        // the sample of the window in flight, as sent (for re-sends)
  ResultOf<Out> result_;   // the last STEP_OK result; output() is its output
  ResultOf<Out> scratch_;  // samples are taken into this, then swapped into result_
};

struct BarrierOptions {
  std::chrono::nanoseconds ready_timeout{std::chrono::seconds(20)};  // start-up + discovery
  std::chrono::nanoseconds reply_timeout{std::chrono::seconds(5)};   // per window
  // A server without a result this long after Send gets its step again (see "Re-sends"): the
  // first re-send after max(resend_after, 4 x its last compute time), then after twice the
  // previous delay. 0 = never re-send.
  std::chrono::nanoseconds resend_after{std::chrono::milliseconds(20)};
  std::chrono::nanoseconds window_duration{std::chrono::milliseconds(10)};
  std::chrono::nanoseconds shutdown_timeout{std::chrono::seconds(2)};
};

struct BarrierResult {
  bool ok{true};
  uint64_t window{0};
  std::string server;  // the first server that failed (empty if ok)
  std::string detail;  // complete message: server, window, last status, cause
};

/// Per-stage timings of the windows, in nanoseconds. A server is "done" when Wait() takes its
/// result: if the caller works between Send() and Wait() longer than a server, that server's
/// result is taken only when Wait() starts, so `wait` and `round_trip` then include the caller's
/// work (they measure the window's critical path) and `blocked` tells how long the caller actually
/// waited for servers. With Step() (no work in between) blocked = round_trip - send.
struct BarrierTimings {
  LogHistogram send;                  // Send(): writing all inputs and requests
  LogHistogram round_trip;            // Send() start -> the last server done
  LogHistogram blocked;               // Wait() start -> the last server done
  std::vector<LogHistogram> wait;     // per server (Barrier order): end of Send -> that server done
  std::vector<LogHistogram> compute;  // per server: compute_ns reported in its replies
  // Start-up, per server (Barrier order), ms after WaitReady() began: its READY hello taken, all
  // its endpoints matched, its join probe answered (-1 = not reached).
  struct Ready {
    double hello_ms{-1}, matched_ms{-1}, joined_ms{-1};
  };
  std::vector<Ready> ready;
  double ready_ms{-1};            // WaitReady() returned ready
  std::vector<uint64_t> resends;  // per server: steps re-sent (see Barrier, "Re-sends")
};

class Barrier {
 public:
  /// `links` are borrowed and must outlive the Barrier; their order is the report order.
  Barrier(std::vector<ServerLink*> links, BarrierOptions opts = {});
  ~Barrier();
  Barrier(const Barrier&) = delete;
  Barrier& operator=(const Barrier&) = delete;

  /// Waits until every server announced READY for this run, all endpoint pairs are matched, and
  /// every server answered a join probe (topics::kJoinProbeWindow) sent on its step topic: only
  /// that answer proves that this barrier's step writer reaches the server's own reader and its
  /// result comes back, since a tool's reader or writer in the run partition also counts as
  /// matched. Probes are re-sent every kJoinProbePeriod (a probe written before the server's
  /// reader matched is lost: the step topic is volatile).
  BarrierResult WaitReady();
  /// Advances all servers through window `window` (must be the next window): Send + Wait.
  BarrierResult Step(uint64_t window);
  /// Publishes every server's step of window `window` (must be the next window, and the previous
  /// one must have been waited for). The inputs are serialized into the samples here, so
  /// next_input() may be changed after Send() without affecting the window in flight.
  BarrierResult Send(uint64_t window);
  /// Waits for every server's result of window `window`, the window of the last Send().
  BarrierResult Wait(uint64_t window);
  /// [setup] Continues at window `window` instead of next_window(), e.g. after LoadState(window)
  /// on every server (freshly started servers announce window 0 or their first_window). Refused
  /// (ok = false; the barrier stays usable) if a window is in flight, the barrier has failed, or
  /// a server last reported that it expects another window.
  BarrierResult ResumeAt(uint64_t window);
  /// [between windows, while the run is paused before `window` = next_window()] Tells the servers
  /// that the orchestrator still runs and holds them (ctl::RunHeld on vl/hold, never blocks): each
  /// one counts it as activity for its idle backstop. Call it more often than that backstop
  /// (RunController: every 500 ms). False if a window is in flight, the barrier failed, `window`
  /// is not the next one or DDS refused the write.
  bool Hold(uint64_t window);
  /// Asks every server to stop (Shutdown) and waits up to shutdown_timeout for their STOPPED
  /// announcements. Returns the names of the servers that did not confirm.
  std::vector<std::string> Shutdown(const std::string& reason);

  uint64_t next_window() const { return next_window_; }
  const BarrierTimings& timings() const { return timings_; }
  /// {"send":{...},"round_trip":{...},"blocked":{...},"wait":{"brain":{...},...},
  ///  "compute":{...},"ready_ms":{"total":..,"brain":{"hello":..,"matched":..,"joined":..},...},
  ///  "resends":{"brain":N,...}}
  std::string TimingsJson() const;

 private:
  // Checks server i's process and DDS state; returns a failure detail or "" (and in *server the
  // server to blame, which is not always i: see DeathReport).
  std::string CheckAlive(size_t i, std::string* server);
  // If a watched server process exited: the report naming the first one that exited, and in
  // *server its name; else "".
  std::string DeathReport(std::string* server);
  // The reply timeout message for server l: its process state, and the orchestrator's own stall.
  std::string LateReport(const ServerLink& l, uint64_t window) const;
  // Records a stall of this process if it runs again much later than `planned` (see Wait).
  void NoteStall(std::chrono::steady_clock::time_point planned);
  // A wake-up this much later than planned is a stall of this process, not scheduling noise.
  static constexpr std::chrono::milliseconds kStallSlack{200};
  // After a stall, the reply timeout is extended by this (our receive threads were frozen too).
  static constexpr std::chrono::milliseconds kStallGrace{1000};
  /// `deadline`, or the earlier time at which a server without a result is due for a re-send.
  std::chrono::steady_clock::time_point NextWake(
      std::chrono::steady_clock::time_point deadline) const;
  /// Sleeps in the WaitSet until a result, a discovery change, a process exit or `deadline`.
  void Sleep(std::chrono::steady_clock::time_point deadline);
  // Reads the discovery statuses so that the WaitSet does not stay awake, and takes pending
  // results: a join probe's answer marks its server joined, anything else is dropped.
  void ClearStatuses();
  static constexpr std::chrono::milliseconds kJoinProbePeriod{50};
  void WatchProcesses();

  std::vector<ServerLink*> links_;
  BarrierOptions opts_;
  uint64_t next_window_{0};
  bool failed_{false};
  bool in_flight_{false};  // Send(next_window_) done, Wait() pending
  std::chrono::steady_clock::time_point send_start_{}, sent_at_{};
  std::unique_ptr<Writer<msg::Shutdown>> shutdown_;
  std::unique_ptr<Writer<ctl::RunHeld>> hold_;
  std::unique_ptr<ctl::RunHeld> hold_sample_;
  dds::WaitSet waitset_;
  dds::GuardCondition process_exited_;
  std::vector<int> pidfds_;
  std::vector<size_t> pidfd_link_;  // the link of each pidfd
  // Per link: when the watcher saw its process exit (steady_clock ns since epoch), 0 = not yet.
  // Written by the watcher thread, read by the owner.
  std::unique_ptr<std::atomic<int64_t>[]> exited_at_ns_;
  // This window: how long this process did not run (see NoteStall), and until when the reply
  // timeout is extended because of it.
  std::chrono::nanoseconds self_stall_{0};
  std::chrono::steady_clock::time_point stall_grace_until_{};
  int stop_fd_{-1};  // eventfd that ends the watcher thread
  std::thread watcher_;
  BarrierTimings timings_;
};

}  // namespace vorloop::transport
