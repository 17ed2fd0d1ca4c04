#include "common/transport/step_server.h"

#include <unistd.h>

#include <algorithm>
#include <exception>
#include <iostream>

#include "common/transport/hold.h"
#include "common/transport/state_chunks.h"

namespace vorloop::transport {
namespace {

using Clock = std::chrono::steady_clock;

std::string Ms(std::chrono::nanoseconds d) { return std::to_string(d.count() / 1'000'000) + " ms"; }

// Discovery matches the two directions of a writer/reader pair independently: the orchestrator
// can see our writer before our writer has seen its reader, and a volatile sample written in
// between would be lost. So before the first sample on a topic we wait (waking on the writer's
// publication_matched condition) until `matched()` > 0.
template <class Matched>
bool WaitMatched(dds::StatusCondition& condition, Matched matched,
                 std::chrono::nanoseconds timeout) {
  const auto deadline = Clock::now() + timeout;
  dds::WaitSet ws;
  ws.attach_condition(condition);
  bool ok = matched() > 0;
  while (!ok && Clock::now() < deadline) {
    dds::ConditionSeq active;
    ws.wait(active, ToDdsDuration(deadline - Clock::now()));
    ok = matched() > 0;
  }
  ws.detach_condition(condition);
  return ok;
}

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
    case ServeEnd::kStopRequested:
      return "stop requested";
  }
  return "?";
}

StepServerBase::StepServerBase(Participant& participant, StepServerOptions opts)
    : participant_(participant), opts_(std::move(opts)) {
  if (opts_.server.empty()) throw DdsError("StepServer: the server name must not be empty");
  const TransportConfig& cfg = participant_.config();
  // Every endpoint in the run's partition: other runs on the domain and outside tools that do
  // not join it never match them (docs/transport.md, "Partitions").
  const std::string partition = RunPartition(opts_.run_id);
  hello_ = participant_.MakeWriter<msg::ServerHello>(topics::Hello(opts_.server),
                                                     cfg.latched_writer_profile, partition);
  shutdown_ = participant_.MakeReader<msg::Shutdown>(topics::kShutdown, {}, partition);
  shutdown_->WakeOn(true, false);
  waitset_.attach_condition(shutdown_->condition());
  state_requests_ = participant_.MakeReader<msg::StateRequest>(topics::StateRequest(opts_.server),
                                                               cfg.state_reader_profile, partition);
  state_replies_ = participant_.MakeWriter<msg::StateReply>(topics::StateReply(opts_.server),
                                                            cfg.state_writer_profile, partition);
  state_requests_->WakeOn(true, false);
  waitset_.attach_condition(state_requests_->condition());
  holds_ = participant_.MakeReader<ctl::RunHeld>(topics::kHold, "vl_observer", partition);
  hold_ = std::make_unique<ctl::RunHeld>();
  holds_->WakeOn(true, false);
  waitset_.attach_condition(holds_->condition());
  waitset_.attach_condition(stop_);
  waitset_.attach_condition(handoff_);
}

StepServerBase::~StepServerBase() {
  waitset_.detach_condition(handoff_);
  waitset_.detach_condition(stop_);
  waitset_.detach_condition(holds_->condition());
  waitset_.detach_condition(state_requests_->condition());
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

void StepServerBase::FillReply(msg::StepStatus status, std::string detail, uint64_t compute_ns,
                               uint64_t expected) {
  const msg::StepRequest& req = request();
  reply_.run_id(req.run_id());
  reply_.window(req.window());
  reply_.server(opts_.server);
  reply_.status(status);
  reply_.detail(std::move(detail));
  reply_.expected_window(expected);
  reply_.compute_ns(compute_ns);
}

bool StepServerBase::Answer(msg::StepStatus status, std::string detail, uint64_t compute_ns,
                            uint64_t expected, bool with_output) {
  FillReply(status, std::move(detail), compute_ns, expected);
  if (!WaitResultMatched()) return false;
  return PublishResult(&reply_, with_output);
}

// Before the first result, wait until the result writer sees a reader (WaitMatched).
bool StepServerBase::WaitResultMatched() {
  if (result_matched_) return true;
  result_matched_ = WaitMatched(
      result_condition(), [this] { return result_matched_readers(); }, opts_.match_timeout);
  return result_matched_;
}

// ---------------------------------------------------------------------------------------------
// State requests

bool StepServerBase::WriteStateReply() {
  if (!state_reply_matched_) {
    state_reply_matched_ = WaitMatched(
        state_replies_->condition(), [this] { return state_replies_->matched_readers(); },
        opts_.match_timeout);
  }
  if (state_reply_matched_ && state_replies_->Write(state_reply_)) return true;
  // Not fatal for the server: the orchestrator's SaveState/LoadState times out and says so.
  std::cerr << "server '" << opts_.server << "': could not publish the state reply (chunk "
            << state_reply_.chunk() << " of " << state_reply_.n_chunks() << ") of request "
            << state_reply_.request_id() << " on " << topics::StateReply(opts_.server)
            << (state_reply_matched_
                    ? " (DDS write failed)"
                    : " (no reader matched within " + Ms(opts_.match_timeout) + ")")
            << std::endl;
  return false;
}

void StepServerBase::ReplyState(msg::StepStatus status, std::string detail, uint64_t expected) {
  const msg::StateRequest& r = state_request_;
  state_reply_.run_id(r.run_id());
  state_reply_.server(opts_.server);
  state_reply_.request_id(r.request_id());
  state_reply_.status(status);
  state_reply_.detail(std::move(detail));
  state_reply_.window(expected);
  state_reply_.chunk(0);
  state_reply_.n_chunks(1);
  state_reply_.data().clear();
  state_reply_.config_sha256(opts_.config_sha256);
  if (status != msg::STEP_OK) {
    ignoring_ = true;
    ignore_run_id_ = r.run_id();
    ignore_request_id_ = r.request_id();
  }
  WriteStateReply();
}

void StepServerBase::AbandonLoad() {
  load_.active = false;
  std::vector<uint8_t>().swap(load_.bytes);  // a state can be large: give the memory back
}

void StepServerBase::HandleStateRequest(uint64_t* expected) {
  const msg::StateRequest& r = state_request_;
  // The remaining chunks of a request that was already answered with a refusal or failure.
  if (ignoring_ && r.run_id() == ignore_run_id_ && r.request_id() == ignore_request_id_ &&
      r.chunk() != 0) {
    return;
  }
  ignoring_ = false;
  if (r.run_id() != opts_.run_id || r.server() != opts_.server) {
    ReplyState(msg::STEP_REFUSED_WRONG_RUN,
               "state request for run " + std::to_string(r.run_id()) + " server '" + r.server() +
                   "' refused by server '" + opts_.server + "' of run " +
                   std::to_string(opts_.run_id),
               *expected);
    return;
  }
  if (r.op() == msg::STATE_SAVE) {
    AbandonLoad();  // a SAVE in the middle of a LOAD: the orchestrator gave up on that LOAD
    HandleSave(*expected);
  } else if (r.op() == msg::STATE_LOAD) {
    HandleLoadChunk(expected);
  } else {
    AbandonLoad();
    ReplyState(msg::STEP_HANDLER_FAILED,
               "state request with unknown operation " +
                   std::to_string(static_cast<uint32_t>(r.op())) + " refused by server '" +
                   opts_.server + "'",
               *expected);
  }
}

void StepServerBase::HandleSave(uint64_t expected) {
  const msg::StateRequest& r = state_request_;
  if (r.window() != expected) {
    ReplyState(msg::STEP_REFUSED_OUT_OF_ORDER,
               "state save at window " + std::to_string(r.window()) + " refused by server '" +
                   opts_.server + "': it expects window " + std::to_string(expected) +
                   " next (only the state before the expected window can be saved)",
               expected);
    return;
  }
  if (!opts_.save_state) {
    ReplyState(msg::STEP_HANDLER_FAILED,
               "server '" + opts_.server + "' cannot save/restore state (it has no save_state)",
               expected);
    return;
  }
  std::vector<uint8_t> state;
  try {
    state = opts_.save_state();
  } catch (const std::exception& e) {
    ReplyState(msg::STEP_HANDLER_FAILED,
               "save_state of server '" + opts_.server + "' before window " +
                   std::to_string(expected) + " failed: " + e.what(),
               expected);
    return;
  } catch (...) {
    ReplyState(msg::STEP_HANDLER_FAILED,
               "save_state of server '" + opts_.server + "' before window " +
                   std::to_string(expected) + " failed: an exception that is not a std::exception",
               expected);
    return;
  }
  if (state.size() > kMaxStateBytes) {
    ReplyState(msg::STEP_HANDLER_FAILED,
               "the state of server '" + opts_.server + "' (" + std::to_string(state.size()) +
                   " bytes) exceeds the limit of " + std::to_string(kMaxStateBytes) + " bytes",
               expected);
    return;
  }
  const uint32_t n = StateChunkCount(state.size());
  state_reply_.run_id(r.run_id());
  state_reply_.server(opts_.server);
  state_reply_.request_id(r.request_id());
  state_reply_.status(msg::STEP_OK);
  state_reply_.detail("");
  state_reply_.window(expected);
  state_reply_.n_chunks(n);
  state_reply_.config_sha256(opts_.config_sha256);
  for (uint32_t i = 0; i < n; ++i) {
    const size_t begin = static_cast<size_t>(i) * kStateChunkBytes;
    const size_t end = std::min(state.size(), begin + kStateChunkBytes);
    state_reply_.chunk(i);
    state_reply_.data().assign(state.begin() + static_cast<std::ptrdiff_t>(begin),
                               state.begin() + static_cast<std::ptrdiff_t>(end));
    if (!WriteStateReply()) break;  // the orchestrator times out on the missing chunks
  }
  std::vector<uint8_t>().swap(state_reply_.data());
}

void StepServerBase::HandleLoadChunk(uint64_t* expected) {
  const msg::StateRequest& r = state_request_;
  const auto refuse = [&](const std::string& why) {
    AbandonLoad();
    ReplyState(msg::STEP_HANDLER_FAILED,
               "state load (request " + std::to_string(r.request_id()) + ", window " +
                   std::to_string(r.window()) + ") refused by server '" + opts_.server +
                   "': " + why,
               *expected);
  };
  if (r.chunk() == 0) {
    AbandonLoad();  // a new LOAD replaces one that never completed
    if (!opts_.load_state) {
      ReplyState(msg::STEP_HANDLER_FAILED,
                 "server '" + opts_.server + "' cannot save/restore state (it has no load_state)",
                 *expected);
      return;
    }
    if (r.n_chunks() == 0 || r.n_chunks() > kMaxStateChunks) {
      refuse(std::to_string(r.n_chunks()) + " chunks (expected 1.." +
             std::to_string(kMaxStateChunks) + ", at most " + std::to_string(kMaxStateBytes) +
             " bytes in chunks of " + std::to_string(kStateChunkBytes) + ")");
      return;
    }
    load_.active = true;
    load_.request_id = r.request_id();
    load_.window = r.window();
    load_.n_chunks = r.n_chunks();
    load_.next_chunk = 0;
    // Reserve for the announced size, but never more than 64 MiB on the word of one sample.
    load_.bytes.reserve(
        std::min<size_t>(size_t{r.n_chunks()} * kStateChunkBytes, size_t{64} << 20));
  } else if (!load_.active || load_.request_id != r.request_id()) {
    refuse("chunk " + std::to_string(r.chunk()) + " of " + std::to_string(r.n_chunks()) +
           " arrived without the chunks before it");
    return;
  }
  if (r.chunk() != load_.next_chunk || r.n_chunks() != load_.n_chunks ||
      r.window() != load_.window) {
    refuse("chunk " + std::to_string(r.chunk()) + " of " + std::to_string(r.n_chunks()) +
           " for window " + std::to_string(r.window()) + " out of sequence (expected chunk " +
           std::to_string(load_.next_chunk) + " of " + std::to_string(load_.n_chunks) +
           " for window " + std::to_string(load_.window) + ")");
    return;
  }
  if (r.data().size() > kStateChunkBytes) {
    refuse("chunk " + std::to_string(r.chunk()) + " has " + std::to_string(r.data().size()) +
           " bytes (at most " + std::to_string(kStateChunkBytes) + ")");
    return;
  }
  load_.bytes.insert(load_.bytes.end(), r.data().begin(), r.data().end());
  if (++load_.next_chunk < load_.n_chunks) return;

  const uint64_t window = load_.window;
  const size_t size = load_.bytes.size();
  bool failed = true;
  std::string failure;
  try {
    opts_.load_state(std::span<const uint8_t>(load_.bytes.data(), load_.bytes.size()), window);
    failed = false;
  } catch (const std::exception& e) {
    failure = e.what();
  } catch (...) {
    failure = "an exception that is not a std::exception";
  }
  AbandonLoad();
  if (failed) {
    ReplyState(msg::STEP_HANDLER_FAILED,
               "load_state of server '" + opts_.server + "' for window " + std::to_string(window) +
                   " (" + std::to_string(size) + " bytes) failed: " + failure,
               *expected);
    return;
  }
  *expected = window;
  ReplyState(msg::STEP_OK, "", *expected);
  PublishHello(msg::SERVER_READY, *expected);  // the latched announcement stays true
}

// The step path, shared by the receive thread's listener and the Serve thread (under mu_): takes
// and answers every step sample there is. Sets transport_error_ (and returns) on a transport error.
void StepServerBase::ServeSteps() {
  const auto transport_error = [this](const std::string& what) {
    transport_error_ = "server '" + opts_.server + "': " + what;
  };
  while (!transport_error_ && TakeStep()) {
    last_request_ = Clock::now();
    // A request proves a matched orchestrator writer. The matched count alone is not enough:
    // an orchestrator that leaves right after our reply can be unmatched before we read it.
    seen_matched_ = true;
    const msg::StepRequest& r = request();
    bool published = true;
    if (r.run_id() != opts_.run_id || r.server() != opts_.server) {
      published = Answer(msg::STEP_REFUSED_WRONG_RUN,
                         "request for run " + std::to_string(r.run_id()) + " server '" +
                             r.server() + "' refused by server '" + opts_.server + "' of run " +
                             std::to_string(opts_.run_id),
                         0, expected_, false);
    } else if (r.window() == topics::kJoinProbeWindow) {
      // The orchestrator's proof that both directions reach the other side (topics.h).
      published =
          Answer(msg::STEP_OK,
                 "join probe of run " + std::to_string(opts_.run_id) + " answered by server '" +
                     opts_.server + "' (pid " + std::to_string(::getpid()) + ")",
                 0, expected_, false);
    } else if (r.window() == repeat_window_ && r.window() + 1 == expected_) {
      // A re-sent request of the window just computed: its result was lost on the way (a
      // best-effort reader) or is still on its way. The same result again, not a second run
      // of the handler (which would be window expected's state, not this one's).
      published = PublishResult(&repeat_reply_, true);
    } else if (r.window() == opts_.test_drop_request_of) {
      opts_.test_drop_request_of = UINT64_MAX;
    } else if (r.window() != expected_) {
      published =
          Answer(msg::STEP_REFUSED_OUT_OF_ORDER,
                 "request for window " + std::to_string(r.window()) + " refused by server '" +
                     opts_.server + "': expected window " + std::to_string(expected_),
                 0, expected_, false);
    } else {
      if (!WaitResultMatched()) {
        transport_error("no orchestrator reader matched its result writer within " +
                        std::to_string(opts_.match_timeout.count() / 1'000'000) + " ms");
        return;
      }
      std::string detail;
      const auto t0 = Clock::now();
      const msg::StepStatus status = RunHandler(&detail);
      const auto compute_ns = static_cast<uint64_t>(
          std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now() - t0).count());
      const bool ok = status == msg::STEP_OK;
      if (ok) {
        ++expected_;
        ++windows_done_;
      }
      if (ok && r.window() == opts_.test_drop_result_of) {
        opts_.test_drop_result_of = UINT64_MAX;
        FillReply(status, std::move(detail), compute_ns, expected_);  // computed, not published
      } else {
        published = Answer(status, std::move(detail), compute_ns, expected_, ok);
      }
      if (ok) {
        repeat_reply_ = reply_;  // copy-assignment: the strings reuse their capacity
        repeat_window_ = r.window();
      } else {
        repeat_window_ = UINT64_MAX;
      }
      last_request_ = Clock::now();
    }
    if (!published) {
      transport_error("could not publish the result of window " +
                      std::to_string(request().window()) + " on " + topics::Output(opts_.server) +
                      " (DDS write failed)");
    }
  }
}

void StepServerBase::OnStepData() {
  // Never waits: if the Serve thread holds mu_ (a state request, the checks between windows), it
  // is asked to take the steps itself once it is done.
  std::unique_lock<std::mutex> lock(mu_, std::try_to_lock);
  if (!lock.owns_lock()) {
    handoff_.set_trigger_value(true);
    return;
  }
  if (closing_) return;
  // Before the first result the writer may still have to wait for its reader (WaitResultMatched):
  // never in Fast DDS's receive thread.
  if (!result_matched_ || transport_error_) {
    handoff_.set_trigger_value(true);
    return;
  }
  // An exception must not unwind into Fast DDS's thread: it ends Serve() as it would have there.
  try {
    ServeSteps();
  } catch (const std::exception& e) {
    transport_error_ =
        "server '" + opts_.server + "': answering in the receive thread failed: " + e.what();
  }
  if (transport_error_) handoff_.set_trigger_value(true);
}

void StepServerBase::CloseListener(dds::DataReader* steps) {
  {
    // Waits for a window being answered in the receive thread; later callbacks see closing_.
    std::lock_guard<std::mutex> lock(mu_);
    closing_ = true;
  }
  steps->set_listener(nullptr);
}

ServeResult StepServerBase::Serve() {
  std::unique_lock<std::mutex> lock(mu_);
  // Once Serve() returns nobody answers any more, in either thread (destroyed before the lock is
  // released).
  struct StopAnswering {
    bool& closing;
    ~StopAnswering() { closing = true; }
  } stop_answering{closing_};
  closing_ = false;
  expected_ = opts_.first_window;
  windows_done_ = 0;
  PublishHello(msg::SERVER_READY, expected_);

  last_request_ = Clock::now();
  bool seen_alive = false;  // the orchestrator's step writer has asserted liveliness
  const auto finish = [this](ServeEnd end, std::string detail) {
    ServeResult result;
    result.end = end;
    result.detail = std::move(detail);
    result.windows_done = windows_done_;
    return result;
  };

  for (;;) {
    handoff_.set_trigger_value(false);
    if (stop_.get_trigger_value()) {
      PublishHello(msg::SERVER_STOPPED, expected_);
      return finish(ServeEnd::kStopRequested, "server '" + opts_.server +
                                                  "': stopped by a signal while expecting window " +
                                                  std::to_string(expected_));
    }
    msg::Shutdown sd;
    while (shutdown_->Take(&sd)) {
      if (sd.run_id() != opts_.run_id) continue;
      if (!sd.server().empty() && sd.server() != opts_.server) continue;
      PublishHello(msg::SERVER_STOPPED, expected_);
      hello_->WaitAcknowledged(std::chrono::milliseconds(500));
      return finish(ServeEnd::kShutdown,
                    "Shutdown after window " + std::to_string(sd.window()) + ": " + sd.reason());
    }

    // The steps the listener left to this thread (or all of them without a listener).
    ServeSteps();
    if (transport_error_) return finish(ServeEnd::kTransportError, *transport_error_);

    while (state_requests_->Take(&state_request_)) {
      last_request_ = Clock::now();
      // A loaded state makes the cached result another history's: no repeats across state
      // requests (the barrier re-sends only within a window, never across a save or load).
      repeat_window_ = UINT64_MAX;
      HandleStateRequest(&expected_);
      last_request_ = Clock::now();
    }

    // A paused run: the orchestrator's loop runs and holds before our expected window.
    while (holds_->Take(hold_.get()))
      if (hold_->run_id() == opts_.run_id && hold_->window() == expected_)
        last_request_ = Clock::now();

    // The orchestrator is gone when its step writer was matched (alive) and no longer is:
    // a clean exit unmatches at once, a crash after the liveliness lease (1 s in our profiles)
    // or the participant lease (3 s). Reading the statuses also re-arms the WaitSet.
    const int matched = step_matched_writers();
    const int alive = step_alive_writers();
    seen_matched_ = seen_matched_ || matched > 0;
    seen_alive = seen_alive || alive > 0;
    if ((seen_matched_ && matched == 0) || (seen_alive && alive == 0)) {
      return finish(ServeEnd::kOrchestratorLost,
                    "server '" + opts_.server + "': the orchestrator's step writer " +
                        (matched == 0 ? "was unmatched" : "lost liveliness") +
                        " while expecting window " + std::to_string(expected_));
    }
    const auto idle_deadline = last_request_ + opts_.idle_timeout;
    if (Clock::now() >= idle_deadline) {
      return finish(ServeEnd::kIdleTimeout,
                    "server '" + opts_.server + "': no step request for " +
                        std::to_string(opts_.idle_timeout.count() / 1'000'000) + " ms");
    }
    // The listener answers the steps meanwhile (mu_ is free while this thread waits).
    lock.unlock();
    dds::ConditionSeq active;
    waitset_.wait(active, ToDdsDuration(idle_deadline - Clock::now()));
    lock.lock();
  }
}

}  // namespace vorloop::transport
