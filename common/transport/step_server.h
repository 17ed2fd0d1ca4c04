// Server side of the lockstep protocol: a brain or body server never runs on its own clock; it
// answers StepRequest{k} with exactly one output message and one StepReply{k}.
//
// Lifecycle (docs/transport.md, "Server state machine"):
//   construct (creates all endpoints) -> Serve(): publish ServerHello{READY}
//   -> loop: wait for StepRequest; refuse any request whose run or window is not the expected one
//            (never obey out of order); otherwise wait for the input of the same window (it may
//            arrive before or after the request), call the handler, publish output then reply
//   -> ends on Shutdown (publishes ServerHello{STOPPED}), when the orchestrator disappears
//      (its request writer unmatched or not alive: DDS discovery/liveliness), or after
//      `idle_timeout` without any request (backstop). A server never outlives its orchestrator.
//
// Threads: Serve() runs in the caller's thread and calls the handler in that thread.
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>

#include "common/transport/dds.h"
#include "common/transport/topics.h"

namespace vorloop::transport {

struct StepServerOptions {
  std::string server;  // unique name in the run; selects the topics vl/<server>/...
  std::string role;    // "brain", "body", "test"
  uint64_t run_id{0};  // requests of another run are refused
  std::string config_sha256;
  std::string software_version{"vorloop 0.1.0"};
  uint64_t first_window{0};  // the first window expected (non-zero when resuming a checkpoint)
  std::chrono::nanoseconds idle_timeout{std::chrono::seconds(60)};
  std::chrono::nanoseconds input_timeout{std::chrono::seconds(5)};  // request k -> input k
  std::chrono::nanoseconds match_timeout{std::chrono::seconds(2)};  // our writers -> peer readers
};

enum class ServeEnd { kShutdown, kOrchestratorLost, kIdleTimeout, kTransportError };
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

 protected:
  StepServerBase(Participant& participant, StepServerOptions opts);
  /// Attaches the typed input reader's condition (called by the derived constructor).
  void AttachInput(dds::StatusCondition& c);

  // Typed hooks. Hot path: no allocation once capacities have grown, no throw.
  /// Takes every pending input sample; keeps those of windows >= `expected`.
  virtual void DrainInputs(uint64_t expected) = 0;
  virtual bool HaveInput(uint64_t window) const = 0;
  /// Whether an arriving input wakes the loop (only while a request waits for its input).
  virtual void WakeOnInput(bool on) = 0;
  /// Runs the handler for `req` with its input and publishes the output. Returns the status;
  /// sets *detail for failures.
  virtual msg::StepStatus RunWindow(const msg::StepRequest& req, std::string* detail) = 0;
  virtual int output_matched_readers() const = 0;

 private:
  void PublishHello(msg::ServerState state, uint64_t next_window);
  bool Reply(const msg::StepRequest& req, msg::StepStatus status, std::string detail,
             uint64_t compute_ns);
  bool WaitWritersMatched(bool with_output);

  Participant& participant_;
  StepServerOptions opts_;
  std::unique_ptr<Writer<msg::ServerHello>> hello_;
  std::unique_ptr<Reader<msg::StepRequest>> requests_;
  std::unique_ptr<Writer<msg::StepReply>> replies_;
  std::unique_ptr<Reader<msg::Shutdown>> shutdown_;
  dds::WaitSet waitset_;
  dds::StatusCondition* input_condition_{nullptr};
  msg::StepRequest request_;  // scratch, reused
  msg::StepReply reply_;      // scratch, reused
  bool writers_matched_{false};
};

/// A server for one input type and one output type, e.g. StepServer<BrainInput, BrainOutput>.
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
        inputs_(participant.MakeReader<In>(topics::Input(opts.server))),
        outputs_(participant.MakeWriter<Out>(topics::Output(opts.server))) {
    inputs_->WakeOn(false, false);
    AttachInput(inputs_->condition());
  }
  ~StepServer() override = default;

 private:
  // Two slots, indexed by window parity: in lockstep at most windows k and k+1 are in flight.
  void DrainInputs(uint64_t expected) override {
    while (inputs_->Take(&scratch_)) {
      if (scratch_.run_id() != options().run_id) continue;  // another run's sample
      if (scratch_.window() < expected || scratch_.window() > expected + 1) continue;  // stale
      const size_t i = scratch_.window() % 2;
      if (slot_full_[i] && slot_window_[i] == scratch_.window()) continue;  // duplicate
      std::swap(slot_[i], scratch_);
      slot_window_[i] = slot_[i].window();
      slot_full_[i] = true;
    }
  }
  void WakeOnInput(bool on) override { inputs_->WakeOn(on, false); }
  bool HaveInput(uint64_t window) const override {
    const size_t i = window % 2;
    return slot_full_[i] && slot_window_[i] == window;
  }
  msg::StepStatus RunWindow(const msg::StepRequest& req, std::string* detail) override {
    const size_t i = req.window() % 2;
    msg::StepStatus status = msg::STEP_HANDLER_FAILED;
    try {
      status = handler_(req, slot_[i], &out_, detail);
    } catch (const std::exception& e) {
      *detail = std::string("step handler threw: ") + e.what();
      status = msg::STEP_HANDLER_FAILED;
    }
    slot_full_[i] = false;
    if (status != msg::STEP_OK) return status;
    out_.run_id(req.run_id());
    out_.window(req.window());
    if (!outputs_->Write(out_)) {
      *detail = "could not publish the output of window " + std::to_string(req.window()) + " on " +
                topics::Output(options().server) + " (DDS write failed)";
      return msg::STEP_HANDLER_FAILED;
    }
    return status;
  }
  int output_matched_readers() const override { return outputs_->matched_readers(); }

  Handler handler_;
  std::unique_ptr<Reader<In>> inputs_;
  std::unique_ptr<Writer<Out>> outputs_;
  In slot_[2];
  uint64_t slot_window_[2]{0, 0};
  bool slot_full_[2]{false, false};
  In scratch_;
  Out out_;
};

}  // namespace vorloop::transport
