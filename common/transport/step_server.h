// Server side of the lockstep protocol (v2): a brain or body server never runs on its own clock;
// it answers every step sample {request k, input k} with exactly one result sample {reply k,
// output k} (one message each way per window).
//
// Lifecycle (docs/transport.md, "Server state machine"):
//   construct (creates all endpoints) -> Serve(): publish ServerHello{READY}
//   -> loop: take the next step sample; refuse it if its run, server or window is not the expected
//            one (never obey out of order: the result carries the refusal and an empty output);
//            otherwise call the handler on its input and publish the result (reply + output)
//   -> between steps: state requests (vl/<server>/state_request): SAVE returns the state before
//      the expected window (save_state), LOAD replaces it and makes the server expect the
//      request's window next (load_state); see "State requests" below
//   -> ends on Shutdown (publishes ServerHello{STOPPED}), when the orchestrator disappears
//      (its step writer unmatched or not alive: DDS discovery/liveliness), or after
//      `idle_timeout` without any request (backstop). A server never outlives its orchestrator.
//      While the orchestrator holds a paused run it writes ctl::RunHeld{run, window} on vl/hold
//      every 500 ms; one for this run and the expected window counts as activity, so a pause of
//      any length is waited for, while an orchestrator that stopped running writes none.
//
// State requests (checkpoint/resume, docs/transport.md "Saving and restoring state"):
//   SAVE{window}: refused (STEP_REFUSED_OUT_OF_ORDER) unless window == the expected window;
//     otherwise save_state() and the bytes go back in chunks of <= 256 KiB (state_chunks.h).
//   LOAD{window, chunks}: the chunks are reassembled (at most 4096 chunks / 1 GiB, in order);
//     then load_state(bytes, window) and, on success, the expected window becomes `window` and
//     ServerHello{READY, next_window = window} is published again.
//   A request of another run or server is refused (STEP_REFUSED_WRONG_RUN), an exception of
//   save_state/load_state or a server without them is reported as STEP_HANDLER_FAILED with a
//   complete `detail`; after a refusal the server serves on as before. A state request counts as
//   activity for the idle timeout.
//
// Threads: Serve() runs in the caller's thread. With answer_in_receive_thread (the default) the
// step requests are answered in Fast DDS's receive thread, from the step reader's listener: the
// handler runs there, one thread hop per window less than waking the Serve thread
// (docs/transport.md "Answering in the receive thread"). save_state and load_state run in the Serve
// thread. A mutex keeps the two threads' work apart, so the handler, save_state and load_state
// never run concurrently; the listener never waits for it: when the Serve thread holds it, or
// before the first result (whose writer may have to wait for its reader), the listener leaves the
// request to the Serve thread.
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include <fastdds/dds/core/condition/GuardCondition.hpp>
#include <fastdds/dds/subscriber/DataReaderListener.hpp>

#include "common/transport/dds.h"
#include "common/transport/topics.h"
#include "vorloop/version.h"

namespace vorloop::ctl {
class RunHeld;
}  // namespace vorloop::ctl

namespace vorloop::transport {

struct StepServerOptions {
  std::string server;  // unique name in the run; selects the topics vl/<server>/...
  std::string role;    // "brain", "body", "test"
  uint64_t run_id{0};  // requests of another run are refused
  std::string config_sha256;
  std::string software_version{VL_SOFTWARE_VERSION};  // the CMake project version
  uint64_t first_window{0};  // the first window expected (non-zero when resuming a checkpoint)
  std::chrono::nanoseconds idle_timeout{std::chrono::seconds(60)};
  std::chrono::nanoseconds match_timeout{std::chrono::seconds(2)};  // result writer -> a reader
  /// Optional: the server's complete state between two windows (before the expected window), in
  /// the server's own format. May throw std::exception (reported as STEP_HANDLER_FAILED).
  std::function<std::vector<uint8_t>()> save_state;
  /// Optional: replaces the server's state with `bytes` (from save_state of the same kind of
  /// server); the next step will be `window`. May throw std::exception (reported as
  /// STEP_HANDLER_FAILED, the expected window is then unchanged); it should then leave the
  /// previous state intact or the orchestrator must not step the server any more.
  std::function<void(std::span<const uint8_t> bytes, uint64_t window)> load_state;
  /// Test hooks that stand for a lost best-effort sample (the re-send tests): the first request
  /// of window `test_drop_request_of` is taken and ignored, as if it never arrived; the first
  /// result of window `test_drop_result_of` is computed but not published. UINT64_MAX = none.
  uint64_t test_drop_request_of{UINT64_MAX};
  uint64_t test_drop_result_of{UINT64_MAX};
  /// Answer step requests in Fast DDS's receive thread (a listener) rather than by waking the
  /// Serve thread (see "Threads" above). Same protocol and results either way.
  bool answer_in_receive_thread{true};
};

enum class ServeEnd { kShutdown, kOrchestratorLost, kIdleTimeout, kTransportError, kStopRequested };
const char* ToString(ServeEnd e);

struct ServeResult {
  ServeEnd end{ServeEnd::kShutdown};
  uint64_t windows_done{0};  // windows answered with STEP_OK
  std::string detail;
};

/// The protocol logic, independent of the input/output types (see StepServer below).
class StepServerBase {
 public:
  virtual ~StepServerBase();
  /// Runs the server loop until Shutdown, loss of the orchestrator or the idle timeout.
  ServeResult Serve();
  const StepServerOptions& options() const { return opts_; }
  /// Makes Serve() return (ServeEnd::kStopRequested) before it takes the next sample. Thread-safe:
  /// the only member that another thread may call (an attached server's signal thread).
  void RequestStop() { stop_.set_trigger_value(true); }

 protected:
  StepServerBase(Participant& participant, StepServerOptions opts);
  /// Attaches the typed step reader's condition (called by the derived constructor).
  void AttachSteps(dds::StatusCondition& c);
  /// The step reader's listener (answer_in_receive_thread): installed by the derived class on its
  /// reader, which it must remove with CloseListener before the reader or anything the handler
  /// uses is destroyed. It lives in the base class, so it outlives the derived class's reader.
  dds::DataReaderListener* step_listener() { return &listener_; }
  /// [destructor of the derived class] Waits for a window being answered in the receive thread,
  /// makes later callbacks return at once, and removes the listener from `steps`.
  void CloseListener(dds::DataReader* steps);

  // Typed hooks. Hot path: no allocation once capacities have grown, no throw.
  /// Takes the next step sample (false if there is none); request() is then its request.
  virtual bool TakeStep() = 0;
  virtual const msg::StepRequest& request() const = 0;
  /// Runs the handler on the taken sample's input, filling the output. Sets *detail on failure.
  virtual msg::StepStatus RunHandler(std::string* detail) = 0;
  /// Publishes the result of the taken request: *reply with the handler's output if `with_output`,
  /// else with an empty output (refusals, failures). *reply is unchanged afterwards (it is
  /// swapped into the envelope and back, so its strings are not copied). False if the write failed.
  virtual bool PublishResult(msg::StepReply* reply, bool with_output) = 0;
  virtual int step_matched_writers() const = 0;
  virtual int step_alive_writers() const = 0;
  virtual int result_matched_readers() const = 0;
  virtual dds::StatusCondition& result_condition() = 0;

 private:
  void PublishHello(msg::ServerState state, uint64_t next_window);
  /// Sets reply_ for the taken request.
  void FillReply(msg::StepStatus status, std::string detail, uint64_t compute_ns,
                 uint64_t expected);
  /// FillReply, then publishes it (with the handler's output if `with_output`).
  bool Answer(msg::StepStatus status, std::string detail, uint64_t compute_ns, uint64_t expected,
              bool with_output);
  bool WaitResultMatched();
  /// [mu_ held] Takes and answers every step sample there is; sets transport_error_ on a
  /// transport error.
  void ServeSteps();
  /// The listener's entry (Fast DDS's receive thread).
  void OnStepData();

  class StepListener final : public dds::DataReaderListener {
   public:
    explicit StepListener(StepServerBase* server) : server_(server) {}
    void on_data_available(dds::DataReader*) override { server_->OnStepData(); }

   private:
    StepServerBase* server_;
  };

  // State requests (see the file comment). HandleStateRequest works on state_request_ and may
  // change *expected (a successful LOAD).
  void HandleStateRequest(uint64_t* expected);
  void HandleSave(uint64_t expected);
  void HandleLoadChunk(uint64_t* expected);
  /// Publishes one state reply for state_request_ (n_chunks 1, no data) and, unless `status` is
  /// STEP_OK, ignores the remaining chunks of that request.
  void ReplyState(msg::StepStatus status, std::string detail, uint64_t expected);
  /// Writes state_reply_; false (and a message on stderr) if no reader matched or DDS refused it.
  bool WriteStateReply();
  void AbandonLoad();

  // A LOAD being reassembled (one at a time: a new request id abandons the previous one).
  struct PendingLoad {
    bool active{false};
    uint64_t request_id{0};
    uint64_t window{0};
    uint32_t n_chunks{0};
    uint32_t next_chunk{0};
    std::vector<uint8_t> bytes;
  };

  Participant& participant_;
  StepServerOptions opts_;
  // Everything below is used under mu_ (the Serve thread between its waits, or the listener).
  std::mutex mu_;
  bool closing_{false};  // CloseListener was called or Serve() returned: the listener returns
  StepListener listener_{this};
  dds::GuardCondition handoff_;  // the listener left step samples to the Serve thread
  std::optional<std::string> transport_error_;  // the step path failed: ends Serve() with it
  uint64_t expected_{0};                        // the window to simulate next
  uint64_t windows_done_{0};
  std::chrono::steady_clock::time_point last_request_;  // for the idle timeout
  bool seen_matched_{false};  // the orchestrator's step writer has been matched
  std::unique_ptr<Writer<msg::ServerHello>> hello_;
  std::unique_ptr<Reader<msg::Shutdown>> shutdown_;
  dds::WaitSet waitset_;
  dds::GuardCondition stop_;  // RequestStop()
  dds::StatusCondition* step_condition_{nullptr};
  msg::StepReply reply_;  // scratch, reused (its strings keep their capacity)
  bool result_matched_{false};
  // The reply of the last window computed with STEP_OK (its output is still the derived class's
  // result), for a re-sent request of that window (barrier.h, "Re-sends"); UINT64_MAX = none.
  msg::StepReply repeat_reply_;
  uint64_t repeat_window_{UINT64_MAX};

  std::unique_ptr<Reader<msg::StateRequest>> state_requests_;
  std::unique_ptr<Writer<msg::StateReply>> state_replies_;
  msg::StateRequest state_request_;              // the taken sample; reused
  msg::StateReply state_reply_;                  // scratch, reused
  std::unique_ptr<Reader<ctl::RunHeld>> holds_;  // vl/hold: the orchestrator holds a paused run
  std::unique_ptr<ctl::RunHeld> hold_;           // the taken sample; reused
  bool state_reply_matched_{false};
  PendingLoad load_;
  // The request whose remaining chunks are dropped silently (it was already answered with a
  // refusal or failure): {run_id, request_id}.
  bool ignoring_{false};
  uint64_t ignore_run_id_{0};
  uint64_t ignore_request_id_{0};
};

/// A server for one input type and one output type, e.g. StepServer<BrainInput, BrainOutput>;
/// on the wire they travel in the envelopes StepOf<In> and ResultOf<Out> (msg_traits.h).
/// The handler simulates window request.window with `input` and fills `*output`. `*output` is
/// the object of the previous window (reuse its capacity); the handler sets every field except
/// run_id and window, which the server sets. It returns STEP_OK or STEP_HANDLER_FAILED with
/// *detail. It must not throw (a throw is caught and reported as STEP_HANDLER_FAILED).
template <class In, class Out>
class StepServer final : public StepServerBase {
 public:
  using Handler = std::function<msg::StepStatus(const msg::StepRequest& request, const In& input,
                                                Out* output, std::string* detail)>;

  StepServer(Participant& participant, StepServerOptions opts, Handler handler)
      : StepServerBase(participant, opts),
        handler_(std::move(handler)),
        steps_(participant.MakeReader<StepOf<In>>(topics::Input(opts.server),
                                                  participant.StepReaderProfile(),
                                                  RunPartition(opts.run_id))),
        results_(participant.MakeWriter<ResultOf<Out>>(topics::Output(opts.server), {},
                                                       RunPartition(opts.run_id))) {
    AttachSteps(steps_->condition());
    if (opts.answer_in_receive_thread) {
      steps_->WakeOn(false, true);  // data goes to the listener; the Serve thread sees discovery
      steps_->raw()->set_listener(step_listener(), dds::StatusMask::data_available());
    }
  }
  ~StepServer() override { CloseListener(steps_->raw()); }

 private:
  bool TakeStep() override { return steps_->Take(&step_); }
  const msg::StepRequest& request() const override { return step_.request(); }
  msg::StepStatus RunHandler(std::string* detail) override {
    try {
      return handler_(step_.request(), step_.input(), &result_.output(), detail);
    } catch (const std::exception& e) {
      *detail = std::string("step handler threw: ") + e.what();
      return msg::STEP_HANDLER_FAILED;
    }
  }
  bool PublishResult(msg::StepReply* reply, bool with_output) override {
    ResultOf<Out>& r = with_output ? result_ : refusal_;
    std::swap(r.reply(), *reply);
    r.output().run_id(r.reply().run_id());
    r.output().window(r.reply().window());
    const bool ok = results_->Write(r);
    std::swap(r.reply(), *reply);
    return ok;
  }
  int step_matched_writers() const override { return steps_->matched_writers(); }
  int step_alive_writers() const override { return steps_->alive_writers(); }
  int result_matched_readers() const override { return results_->matched_readers(); }
  dds::StatusCondition& result_condition() override { return results_->condition(); }

  Handler handler_;
  std::unique_ptr<Reader<StepOf<In>>> steps_;
  std::unique_ptr<Writer<ResultOf<Out>>> results_;
  StepOf<In> step_;        // the taken sample; reused
  ResultOf<Out> result_;   // the handler's output lives in result_.output(); reused
  ResultOf<Out> refusal_;  // output stays empty: sent for refusals and failures
};

}  // namespace vorloop::transport
