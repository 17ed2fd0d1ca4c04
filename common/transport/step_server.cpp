#include "common/transport/step_server.h"

#include <unistd.h>

#include <algorithm>

namespace vorloop::transport {
namespace {

using Clock = std::chrono::steady_clock;

}  // namespace

const char* ToString(ServeEnd e) {
  switch (e) {
    case ServeEnd::kShutdown:
      return "shutdown";
    case ServeEnd::kOrchestratorLost:
      return "orchestrator lost";
    case ServeEnd::kIdleTimeout:
      return "idle timeout";
    case ServeEnd::kTransportError:
      return "transport error";
  }
  return "?";
}

StepServerBase::StepServerBase(Participant& participant, StepServerOptions opts)
    : participant_(participant), opts_(std::move(opts)) {
  if (opts_.server.empty()) throw DdsError("StepServer: the server name must not be empty");
  const TransportConfig& cfg = participant_.config();
  hello_ = participant_.MakeWriter<msg::ServerHello>(topics::Hello(opts_.server),
                                                     cfg.latched_writer_profile);
  requests_ = participant_.MakeReader<msg::StepRequest>(topics::StepRequest(opts_.server));
  replies_ = participant_.MakeWriter<msg::StepReply>(topics::StepReply(opts_.server));
  shutdown_ = participant_.MakeReader<msg::Shutdown>(topics::kShutdown);
  shutdown_->WakeOn(true, false);
  waitset_.attach_condition(requests_->condition());
  waitset_.attach_condition(shutdown_->condition());
}

StepServerBase::~StepServerBase() {
  waitset_.detach_condition(requests_->condition());
  waitset_.detach_condition(shutdown_->condition());
  if (input_condition_ != nullptr) waitset_.detach_condition(*input_condition_);
}

void StepServerBase::AttachInput(dds::StatusCondition& c) {
  input_condition_ = &c;
  waitset_.attach_condition(c);
}

void StepServerBase::PublishHello(msg::ServerState state, uint64_t next_window) {
  msg::ServerHello h;
  h.run_id(opts_.run_id);
  h.server(opts_.server);
  h.role(opts_.role);
  h.state(state);
  h.config_sha256(opts_.config_sha256);
  h.pid(static_cast<int64_t>(::getpid()));
  h.software_version(opts_.software_version);
  h.next_window(next_window);
  hello_->Write(h);
}

bool StepServerBase::Reply(const msg::StepRequest& req, msg::StepStatus status, std::string detail,
                           uint64_t compute_ns) {
  reply_.run_id(req.run_id());
  reply_.window(req.window());
  reply_.server(opts_.server);
  reply_.status(status);
  reply_.detail(std::move(detail));
  reply_.compute_ns(compute_ns);
  WaitWritersMatched(false);  // also a refusal must not be lost to discovery (no-op later)
  return replies_->Write(reply_);
}

// Discovery matches the two directions of a writer/reader pair independently: the orchestrator
// can see our reply writer before our writer has seen its reader, and a volatile sample written
// in between would be lost. So before the first reply we wait until our writers see a reader
// (the reply writer only, for refusals; reply and output writers before the first output).
bool StepServerBase::WaitWritersMatched(bool with_output) {
  if (writers_matched_) return true;
  const auto matched = [&] {
    return replies_->matched_readers() > 0 && (!with_output || output_matched_readers() > 0);
  };
  const auto deadline = Clock::now() + opts_.match_timeout;
  dds::WaitSet ws;
  ws.attach_condition(replies_->condition());
  bool ok = matched();
  while (!ok && Clock::now() < deadline) {
    // The output writer's condition is not attached; it is re-checked at least every 5 ms.
    dds::ConditionSeq active;
    ws.wait(active, ToDdsDuration(std::min<Clock::duration>(deadline - Clock::now(),
                                                            std::chrono::milliseconds(5))));
    ok = matched();
  }
  ws.detach_condition(replies_->condition());
  writers_matched_ = ok && with_output;
  return ok;
}

ServeResult StepServerBase::Serve() {
  ServeResult result;
  uint64_t expected = opts_.first_window;
  reply_.expected_window(expected);
  PublishHello(msg::SERVER_READY, expected);

  bool pending = false;  // a valid request for `expected` waits for its input
  msg::StepRequest pending_req;
  Clock::time_point input_deadline{};
  Clock::time_point last_request = Clock::now();
  bool seen_matched = false;  // the orchestrator's request writer has been matched
  bool seen_alive = false;    // ... and asserted liveliness
  bool input_wake = false;

  for (;;) {
    const Clock::time_point now = Clock::now();

    msg::Shutdown sd;
    while (shutdown_->Take(&sd)) {
      if (sd.run_id() != opts_.run_id) continue;
      if (!sd.server().empty() && sd.server() != opts_.server) continue;
      PublishHello(msg::SERVER_STOPPED, expected);
      hello_->WaitAcknowledged(std::chrono::milliseconds(500));
      result.end = ServeEnd::kShutdown;
      result.detail = "Shutdown after window " + std::to_string(sd.window()) + ": " + sd.reason();
      return result;
    }

    while (requests_->Take(&request_)) {
      last_request = now;
      // A request proves a matched orchestrator writer. The matched count alone is not enough:
      // an orchestrator that leaves right after our reply can be unmatched before we read it.
      seen_matched = true;
      const msg::StepRequest& r = request_;
      if (r.run_id() != opts_.run_id || r.server() != opts_.server) {
        Reply(r, msg::STEP_REFUSED_WRONG_RUN,
              "request for run " + std::to_string(r.run_id()) + " server '" + r.server() +
                  "' refused by server '" + opts_.server + "' of run " +
                  std::to_string(opts_.run_id),
              0);
      } else if (pending) {
        Reply(r, msg::STEP_REFUSED_BUSY,
              "request for window " + std::to_string(r.window()) + " refused: window " +
                  std::to_string(expected) + " is still waiting for its input",
              0);
      } else if (r.window() != expected) {
        Reply(r, msg::STEP_REFUSED_OUT_OF_ORDER,
              "request for window " + std::to_string(r.window()) + " refused by server '" +
                  opts_.server + "': expected window " + std::to_string(expected),
              0);
      } else {
        pending = true;
        pending_req = r;
        input_deadline = now + opts_.input_timeout;
      }
    }

    // Inputs wake the loop only while a request waits for one: the orchestrator writes the
    // input before the request, so usually it is already here and one wake-up per window suffices.
    if (pending != input_wake) {
      input_wake = pending;
      WakeOnInput(input_wake);  // before draining: an input arriving after the drain still wakes
    }
    DrainInputs(expected);
    if (pending && HaveInput(expected)) {
      pending = false;
      if (!WaitWritersMatched(true)) {
        result.end = ServeEnd::kTransportError;
        result.detail = "server '" + opts_.server + "': no orchestrator reader matched within " +
                        std::to_string(opts_.match_timeout.count() / 1'000'000) + " ms";
        return result;
      }
      std::string detail;
      const auto t0 = Clock::now();
      const msg::StepStatus status = RunWindow(pending_req, &detail);
      const auto compute_ns = static_cast<uint64_t>(
          std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now() - t0).count());
      if (status == msg::STEP_OK) {
        ++expected;
        ++result.windows_done;
      }
      reply_.expected_window(expected);
      if (!Reply(pending_req, status, std::move(detail), compute_ns)) {
        result.end = ServeEnd::kTransportError;
        result.detail = "server '" + opts_.server + "': could not publish the reply of window " +
                        std::to_string(pending_req.window());
        return result;
      }
      last_request = Clock::now();
    } else if (pending && now >= input_deadline) {
      pending = false;
      Reply(pending_req, msg::STEP_INPUT_MISSING,
            "server '" + opts_.server + "': no input for window " + std::to_string(expected) +
                " within " + std::to_string(opts_.input_timeout.count() / 1'000'000) +
                " ms of its request",
            0);
    }

    // The orchestrator is gone when its request writer was matched (alive) and no longer is:
    // a clean exit unmatches at once, a crash after the liveliness lease (1 s in our profiles)
    // or the participant lease (3 s).
    const int matched = requests_->matched_writers();
    const int alive = requests_->alive_writers();
    seen_matched = seen_matched || matched > 0;
    seen_alive = seen_alive || alive > 0;
    if ((seen_matched && matched == 0) || (seen_alive && alive == 0)) {
      result.end = ServeEnd::kOrchestratorLost;
      result.detail = "server '" + opts_.server + "': the orchestrator's request writer " +
                      (matched == 0 ? "was unmatched" : "lost liveliness") +
                      " while expecting window " + std::to_string(expected);
      return result;
    }
    const auto idle_deadline = last_request + opts_.idle_timeout;
    if (!pending && Clock::now() >= idle_deadline) {
      result.end = ServeEnd::kIdleTimeout;
      result.detail = "server '" + opts_.server + "': no step request for " +
                      std::to_string(opts_.idle_timeout.count() / 1'000'000) + " ms";
      return result;
    }
    const Clock::time_point wake =
        pending ? std::min(idle_deadline, input_deadline) : idle_deadline;
    dds::ConditionSeq active;
    waitset_.wait(active, ToDdsDuration(wake - Clock::now()));
  }
}

}  // namespace vorloop::transport
