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
  shutdown_ = participant_.MakeReader<msg::Shutdown>(topics::kShutdown);
  shutdown_->WakeOn(true, false);
  waitset_.attach_condition(shutdown_->condition());
}

StepServerBase::~StepServerBase() {
  waitset_.detach_condition(shutdown_->condition());
  if (step_condition_ != nullptr) waitset_.detach_condition(*step_condition_);
}

void StepServerBase::AttachSteps(dds::StatusCondition& c) {
  step_condition_ = &c;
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

bool StepServerBase::Answer(msg::StepStatus status, std::string detail, uint64_t compute_ns,
                            uint64_t expected, bool with_output) {
  const msg::StepRequest& req = request();
  reply_.run_id(req.run_id());
  reply_.window(req.window());
  reply_.server(opts_.server);
  reply_.status(status);
  reply_.detail(std::move(detail));
  reply_.expected_window(expected);
  reply_.compute_ns(compute_ns);
  if (!WaitResultMatched()) return false;
  return PublishResult(&reply_, with_output);
}

// Discovery matches the two directions of a writer/reader pair independently: the orchestrator
// can see our result writer before our writer has seen its reader, and a volatile sample written
// in between would be lost. So before the first result we wait until the writer sees a reader.
bool StepServerBase::WaitResultMatched() {
  if (result_matched_) return true;
  const auto deadline = Clock::now() + opts_.match_timeout;
  dds::WaitSet ws;
  ws.attach_condition(result_condition());
  bool ok = result_matched_readers() > 0;
  while (!ok && Clock::now() < deadline) {
    dds::ConditionSeq active;
    ws.wait(active, ToDdsDuration(deadline - Clock::now()));
    ok = result_matched_readers() > 0;
  }
  ws.detach_condition(result_condition());
  result_matched_ = ok;
  return ok;
}

ServeResult StepServerBase::Serve() {
  ServeResult result;
  uint64_t expected = opts_.first_window;
  PublishHello(msg::SERVER_READY, expected);

  Clock::time_point last_request = Clock::now();
  bool seen_matched = false;  // the orchestrator's step writer has been matched
  bool seen_alive = false;    // ... and asserted liveliness
  const auto transport_error = [&](const std::string& what) {
    result.end = ServeEnd::kTransportError;
    result.detail = "server '" + opts_.server + "': " + what;
    return result;
  };

  for (;;) {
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

    while (TakeStep()) {
      last_request = Clock::now();
      // A request proves a matched orchestrator writer. The matched count alone is not enough:
      // an orchestrator that leaves right after our reply can be unmatched before we read it.
      seen_matched = true;
      const msg::StepRequest& r = request();
      bool published = true;
      if (r.run_id() != opts_.run_id || r.server() != opts_.server) {
        published = Answer(msg::STEP_REFUSED_WRONG_RUN,
                           "request for run " + std::to_string(r.run_id()) + " server '" +
                               r.server() + "' refused by server '" + opts_.server + "' of run " +
                               std::to_string(opts_.run_id),
                           0, expected, false);
      } else if (r.window() != expected) {
        published =
            Answer(msg::STEP_REFUSED_OUT_OF_ORDER,
                   "request for window " + std::to_string(r.window()) + " refused by server '" +
                       opts_.server + "': expected window " + std::to_string(expected),
                   0, expected, false);
      } else {
        if (!WaitResultMatched()) {
          return transport_error("no orchestrator reader matched its result writer within " +
                                 std::to_string(opts_.match_timeout.count() / 1'000'000) + " ms");
        }
        std::string detail;
        const auto t0 = Clock::now();
        const msg::StepStatus status = RunHandler(&detail);
        const auto compute_ns = static_cast<uint64_t>(
            std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now() - t0).count());
        const bool ok = status == msg::STEP_OK;
        if (ok) {
          ++expected;
          ++result.windows_done;
        }
        published = Answer(status, std::move(detail), compute_ns, expected, ok);
        last_request = Clock::now();
      }
      if (!published) {
        return transport_error("could not publish the result of window " +
                               std::to_string(request().window()) + " on " +
                               topics::Output(opts_.server) + " (DDS write failed)");
      }
    }

    // The orchestrator is gone when its step writer was matched (alive) and no longer is:
    // a clean exit unmatches at once, a crash after the liveliness lease (1 s in our profiles)
    // or the participant lease (3 s). Reading the statuses also re-arms the WaitSet.
    const int matched = step_matched_writers();
    const int alive = step_alive_writers();
    seen_matched = seen_matched || matched > 0;
    seen_alive = seen_alive || alive > 0;
    if ((seen_matched && matched == 0) || (seen_alive && alive == 0)) {
      result.end = ServeEnd::kOrchestratorLost;
      result.detail = "server '" + opts_.server + "': the orchestrator's step writer " +
                      (matched == 0 ? "was unmatched" : "lost liveliness") +
                      " while expecting window " + std::to_string(expected);
      return result;
    }
    const auto idle_deadline = last_request + opts_.idle_timeout;
    if (Clock::now() >= idle_deadline) {
      result.end = ServeEnd::kIdleTimeout;
      result.detail = "server '" + opts_.server + "': no step request for " +
                      std::to_string(opts_.idle_timeout.count() / 1'000'000) + " ms";
      return result;
    }
    dds::ConditionSeq active;
    waitset_.wait(active, ToDdsDuration(idle_deadline - Clock::now()));
  }
}

}  // namespace vorloop::transport
