// Saving and restoring a server's state over the step protocol (StateRequest/StateReply on
// vl/<server>/state_*), and the Send/Wait halves of Barrier::Step, over real Fast DDS, once per
// participant profile (shared memory, UDP loopback).
//
// Most tests run the server in a thread of the test process (InTestServer, with its own
// participant) so that its state functions can be chosen per test. Fast DDS's intraprocess
// delivery is switched off for this process, so that their samples travel through the SHM or
// UDP transport exactly as between processes. The tests of a server without state support, of a
// killed server and the timings use transport_test_peer processes.
//
// Under ctest every test runs in its own process (gtest_discover_tests). Running all udp_loopback
// tests in one process (the binary without a filter) fails discovery from about the 8th test on:
// each test creates 2-3 participants, and udp_loopback's unicast discovery only reaches
// participant ids 0..7 of the host (maxInitialPeersRange), while Fast DDS 2.9 apparently does
// not hand out the ids of deleted participants again within a process.
#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <future>
#include <iostream>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include <fastrtps/xmlparser/XMLProfileManager.h>
#include <gtest/gtest.h>

#include "common/transport/barrier.h"
#include "common/transport/histogram.h"
#include "common/transport/shm_cleanup.h"
#include "common/transport/state_chunks.h"
#include "common/transport/step_server.h"
#include "common/transport/transport_config.h"

namespace vt = vorloop::transport;
namespace msg = vorloop::msg;
namespace fs = std::filesystem;
using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;
using Body = vt::ServerClient<msg::JointCommands, msg::JointState>;

namespace {

constexpr size_t kBlobBytes = size_t{5} << 20;  // 5 MiB, 20 chunks: the size of a brain state
const std::string kConfigSha(64, 'c');

// The in-test server's state: a counter that depends on every window stepped, in order, and a
// large blob of which every window changes one byte. Saved as "VLTS" + counter (8 bytes, little
// endian) + blob.
struct ModelState {
  uint64_t counter{0};
  std::vector<uint8_t> blob;

  static ModelState Initial(size_t blob_bytes) {
    ModelState s;
    s.blob.resize(blob_bytes);
    for (size_t i = 0; i < blob_bytes; ++i) s.blob[i] = static_cast<uint8_t>((i * 13) & 0xff);
    return s;
  }
  void Step(uint64_t window) {
    counter = (counter * 31 + window + 1) % 1'000'000'007;  // exact in a double
    if (!blob.empty()) blob[(window * 7919) % blob.size()] ^= static_cast<uint8_t>(window + 1);
  }
  std::vector<uint8_t> Save() const {
    std::vector<uint8_t> out{'V', 'L', 'T', 'S'};
    for (int i = 0; i < 8; ++i) out.push_back(static_cast<uint8_t>(counter >> (8 * i)));
    out.insert(out.end(), blob.begin(), blob.end());
    return out;
  }
  void Load(std::span<const uint8_t> bytes) {
    if (bytes.size() < 12) {
      throw std::runtime_error("test state too short: " + std::to_string(bytes.size()) +
                               " bytes, expected at least 12");
    }
    if (std::memcmp(bytes.data(), "VLTS", 4) != 0) {
      throw std::runtime_error("not a test state (bad magic)");
    }
    uint64_t c = 0;
    for (int i = 0; i < 8; ++i) c |= uint64_t{bytes[4 + static_cast<size_t>(i)]} << (8 * i);
    counter = c;
    blob.assign(bytes.begin() + 12, bytes.end());
  }
};

// The state after windows 0..n-1.
ModelState ModelAfter(uint64_t n, size_t blob_bytes) {
  ModelState s = ModelState::Initial(blob_bytes);
  for (uint64_t k = 0; k < n; ++k) s.Step(k);
  return s;
}

// A body-typed StepServer in a thread of this process, with its own participant. Its handler
// advances the ModelState and reports the counter as joint "counter" (position). It ends on
// Shutdown (or after 20 s without requests).
class InTestServer {
 public:
  InTestServer(const vt::TransportConfig& cfg, std::string name, uint64_t run_id, bool stateful,
               size_t blob_bytes = kBlobBytes) {
    thread_ = std::thread([=, this] {
      try {
        vt::Participant p(cfg, "vl_test_state_" + name);
        ModelState state = ModelState::Initial(blob_bytes);
        vt::StepServerOptions o;
        o.server = name;
        o.role = "test";
        o.run_id = run_id;
        o.config_sha256 = kConfigSha;
        o.idle_timeout = 20s;
        if (stateful) {
          o.save_state = [&state] { return state.Save(); };
          o.load_state = [&state](std::span<const uint8_t> bytes, uint64_t) { state.Load(bytes); };
        }
        vt::StepServer<msg::JointCommands, msg::JointState> server(
            p, o,
            [&state](const msg::StepRequest& req, const msg::JointCommands&, msg::JointState* out,
                     std::string*) {
              state.Step(req.window());
              out->sim_time_ns(req.t_start_ns() + req.duration_ns());
              out->joints().resize(1);
              out->joints()[0].joint("counter");
              out->joints()[0].position(static_cast<double>(state.counter));
              return msg::STEP_OK;
            });
        result_.set_value(server.Serve());
      } catch (const std::exception& e) {
        vt::ServeResult r;
        r.end = vt::ServeEnd::kTransportError;
        r.detail = std::string("in-test server threw: ") + e.what();
        result_.set_value(r);
      }
    });
  }
  ~InTestServer() {
    if (thread_.joinable()) thread_.join();
  }
  InTestServer(const InTestServer&) = delete;
  InTestServer& operator=(const InTestServer&) = delete;

  /// Waits for Serve() to return (after the test's Shutdown).
  vt::ServeResult Join() {
    thread_.join();
    return future_.get();
  }

 private:
  std::promise<vt::ServeResult> result_;
  std::future<vt::ServeResult> future_{result_.get_future()};
  std::thread thread_;
};

std::string ReadFile(const fs::path& p) {
  std::ifstream f(p);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

// Runs `f`, expects it to throw std::runtime_error, returns what().
template <class F>
std::string ErrorOf(F&& f) {
  try {
    f();
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "(no exception)";
}

double Ms(Clock::duration d) { return std::chrono::duration<double, std::milli>(d).count(); }

class StateOpsTest : public ::testing::TestWithParam<std::string> {
 protected:
  static void SetUpTestSuite() {
    // Samples between the test's participants go through the transport, as between processes.
    eprosima::fastrtps::LibrarySettingsAttributes library;
    library.intraprocess_delivery = eprosima::fastrtps::INTRAPROCESS_OFF;
    eprosima::fastrtps::xmlparser::XMLProfileManager::library_settings(library);
  }
  void SetUp() override {
    cfg_.domain_id = vt::DomainIdFromPid();
    cfg_.profiles_xml = VL_DDS_PROFILES_XML;
    cfg_.participant_profile = GetParam();
    run_id_ = 2000 + static_cast<uint64_t>(::getpid());
    run_dir_ = fs::temp_directory_path() / ("vl_state_ops_" + std::to_string(::getpid()));
    fs::create_directories(run_dir_);
  }
  void TearDown() override {
    participant_.reset();
    // The peers are gone (killed by the test, or stopped by ChildProcess's destructor with
    // SIGTERM, which they do not handle): what they left in /dev/shm goes (shm_cleanup.h)...
    shm_watch_.RemoveDead();
    // And the ports of this process's own domain that its writers re-created for a killed peer.
    vt::RemoveDeadDomainPorts(cfg_.domain_id);
    if (HasFailure()) {
      for (const auto& e : fs::directory_iterator(run_dir_)) {
        std::cout << "---- " << e.path().filename().string() << ":\n" << ReadFile(e.path());
      }
    }
    fs::remove_all(run_dir_);
  }

  vt::Participant& Orchestrator() {
    if (!participant_) participant_ = std::make_unique<vt::Participant>(cfg_, "vl_test_orch");
    return *participant_;
  }

  std::unique_ptr<vt::ChildProcess> StartPeer(const std::string& role, const std::string& name,
                                              std::vector<std::string> extra = {}) {
    vt::ChildSpec spec;
    spec.executable = VL_TEST_PEER;
    spec.args = {"--mode",    "serve",
                 "--role",    role,
                 "--name",    name,
                 "--domain",  std::to_string(cfg_.domain_id),
                 "--profile", cfg_.participant_profile,
                 "--run-id",  std::to_string(run_id_)};
    spec.args.insert(spec.args.end(), extra.begin(), extra.end());
    spec.stdout_file = run_dir_ / (name + ".out");
    spec.stderr_file = run_dir_ / (name + ".err");
    auto child = std::make_unique<vt::ChildProcess>(spec);
    shm_watch_.Add(child->pid());
    return child;
  }

  // Steps windows [from, to) and checks the counter against the model (which it advances).
  void StepAndCheck(vt::Barrier& barrier, Body& body, uint64_t from, uint64_t to,
                    ModelState* model) {
    for (uint64_t k = from; k < to; ++k) {
      const vt::BarrierResult r = barrier.Step(k);
      ASSERT_TRUE(r.ok) << r.detail;
      model->Step(k);
      ASSERT_EQ(body.output().joints().size(), 1u);
      EXPECT_EQ(body.output().joints()[0].position(), static_cast<double>(model->counter))
          << "window " << k;
      EXPECT_EQ(body.output().window(), k);
    }
  }

  vt::TransportConfig cfg_;
  uint64_t run_id_{0};
  fs::path run_dir_;
  std::unique_ptr<vt::Participant> participant_;
  vt::ShmOwnerWatch shm_watch_;  // the peers' files in /dev/shm
};

// Step 5 windows, save the state before window 5, load it into a fresh server, which then
// continues at window 5 exactly as the first one would have (counter and blob).
TEST_P(StateOpsTest, SavedStateResumesOnAFreshServer) {
  std::vector<uint8_t> saved;
  ModelState model = ModelState::Initial(kBlobBytes);
  {
    InTestServer server(cfg_, "body", run_id_, true);
    Body body(Orchestrator(), "body", run_id_);
    vt::Barrier barrier({&body});
    const vt::BarrierResult ready = barrier.WaitReady();
    ASSERT_TRUE(ready.ok) << ready.detail;
    StepAndCheck(barrier, body, 0, 5, &model);
    ASSERT_EQ(body.expected_window(), 5u);
    const auto t0 = Clock::now();
    saved = body.SaveState(5, 10s);
    std::cout << "[ timing ] " << GetParam() << ": SaveState of " << saved.size()
              << " bytes (in-process server): " << Ms(Clock::now() - t0) << " ms" << std::endl;
    const std::vector<uint8_t> expected = ModelAfter(5, kBlobBytes).Save();
    ASSERT_EQ(saved.size(), expected.size());
    EXPECT_TRUE(saved == expected) << "the reassembled chunks differ from the server's state";
    EXPECT_EQ(body.state_config_sha256(), kConfigSha);
    EXPECT_EQ(body.expected_window(), 5u);
    // Saving does not change the server: it steps on, and a second save sees the same state.
    EXPECT_TRUE(body.SaveState(5, 10s) == expected);
    EXPECT_TRUE(barrier.Shutdown("first server done").empty());
    EXPECT_EQ(server.Join().end, vt::ServeEnd::kShutdown);
  }

  // A fresh server of the next run (new run id), same name, starts from its initial state.
  const uint64_t run2 = run_id_ + 1;
  InTestServer server(cfg_, "body", run2, true);
  Body body(Orchestrator(), "body", run2);
  vt::Barrier barrier({&body});
  const vt::BarrierResult ready = barrier.WaitReady();
  ASSERT_TRUE(ready.ok) << ready.detail;
  EXPECT_EQ(barrier.next_window(), 0u);
  const vt::BarrierResult early = barrier.ResumeAt(5);
  EXPECT_FALSE(early.ok);
  EXPECT_NE(early.detail.find("server 'body' expects window 0"), std::string::npos) << early.detail;

  const auto t0 = Clock::now();
  body.LoadState(5, saved, 10s);
  std::cout << "[ timing ] " << GetParam() << ": LoadState of " << saved.size()
            << " bytes (in-process server): " << Ms(Clock::now() - t0) << " ms" << std::endl;
  EXPECT_EQ(body.expected_window(), 5u);
  EXPECT_EQ(body.state_config_sha256(), kConfigSha);
  const vt::BarrierResult resumed = barrier.ResumeAt(5);
  ASSERT_TRUE(resumed.ok) << resumed.detail;
  EXPECT_EQ(barrier.next_window(), 5u);
  StepAndCheck(barrier, body, 5, 10, &model);
  EXPECT_TRUE(body.SaveState(10, 10s) == ModelAfter(10, kBlobBytes).Save());
  EXPECT_TRUE(barrier.Shutdown("test done").empty());
  const vt::ServeResult end = server.Join();
  EXPECT_EQ(end.end, vt::ServeEnd::kShutdown) << end.detail;
  EXPECT_EQ(end.windows_done, 5u);
}

// SAVE is only possible for the window the server expects next; a refused save changes nothing.
TEST_P(StateOpsTest, SaveAtAnotherWindowIsRefusedWithAMessage) {
  InTestServer server(cfg_, "body", run_id_, true, 1000);
  Body body(Orchestrator(), "body", run_id_);
  vt::Barrier barrier({&body});
  ASSERT_TRUE(barrier.WaitReady().ok);
  ModelState model = ModelState::Initial(1000);
  StepAndCheck(barrier, body, 0, 2, &model);
  for (uint64_t w : {uint64_t{5}, uint64_t{1}}) {
    const std::string e = ErrorOf([&] { body.SaveState(w, 5s); });
    EXPECT_NE(e.find("SaveState(window " + std::to_string(w) + ") of server 'body' failed"),
              std::string::npos)
        << e;
    EXPECT_NE(e.find("STEP_REFUSED_OUT_OF_ORDER"), std::string::npos) << e;
    EXPECT_NE(e.find("it expects window 2 next"), std::string::npos) << e;
  }
  StepAndCheck(barrier, body, 2, 3, &model);
  EXPECT_TRUE(body.SaveState(3, 5s) == model.Save());
  EXPECT_TRUE(barrier.Shutdown("test done").empty());
  server.Join();
}

// load_state throws: the client reports the server's message, and the server keeps its state
// and its expected window and serves on. Also for a multi-chunk (5 MiB) rejected state.
TEST_P(StateOpsTest, RejectedLoadIsReportedAndTheServerServesOn) {
  InTestServer server(cfg_, "body", run_id_, true, 1000);
  Body body(Orchestrator(), "body", run_id_);
  vt::Barrier barrier({&body});
  ASSERT_TRUE(barrier.WaitReady().ok);
  ModelState model = ModelState::Initial(1000);
  StepAndCheck(barrier, body, 0, 2, &model);

  const std::string text = "this is not a state";
  std::string e = ErrorOf([&] {
    body.LoadState(7, std::span(reinterpret_cast<const uint8_t*>(text.data()), text.size()), 5s);
  });
  EXPECT_NE(e.find("LoadState(window 7, 19 bytes) of server 'body' failed"), std::string::npos)
      << e;
  EXPECT_NE(e.find("STEP_HANDLER_FAILED"), std::string::npos) << e;
  EXPECT_NE(e.find("not a test state (bad magic)"), std::string::npos) << e;
  EXPECT_EQ(body.expected_window(), 2u);

  e = ErrorOf([&] { body.LoadState(7, {}, 5s); });
  EXPECT_NE(e.find("test state too short: 0 bytes"), std::string::npos) << e;

  const std::vector<uint8_t> garbage(kBlobBytes, 0x5a);
  e = ErrorOf([&] { body.LoadState(7, garbage, 10s); });
  EXPECT_NE(e.find("not a test state (bad magic)"), std::string::npos) << e;
  EXPECT_NE(e.find(std::to_string(kBlobBytes) + " bytes"), std::string::npos) << e;

  StepAndCheck(barrier, body, 2, 4, &model);  // the state was not touched
  EXPECT_TRUE(body.SaveState(4, 5s) == model.Save());
  EXPECT_TRUE(barrier.Shutdown("test done").empty());
  const vt::ServeResult end = server.Join();
  EXPECT_EQ(end.end, vt::ServeEnd::kShutdown) << end.detail;
}

// Malformed or foreign state requests written directly on the topic: every one is answered
// with a refusal (never a crash, never a state change), and the server then serves normally.
TEST_P(StateOpsTest, BadStateRequestsAreRefused) {
  vt::Participant& p = Orchestrator();
  Body body(p, "body", run_id_);
  auto raw = p.MakeWriter<msg::StateRequest>(vt::topics::StateRequest("body"), "vl_state",
                                             vt::RunPartition(run_id_));
  auto replies = p.MakeReader<msg::StateReply>(vt::topics::StateReply("body"), "vl_state",
                                               vt::RunPartition(run_id_));
  vt::Barrier barrier({&body});
  InTestServer server(cfg_, "body", run_id_, true, 1000);
  ASSERT_TRUE(barrier.WaitReady().ok);
  const auto t0 = Clock::now();
  while (raw->matched_readers() == 0 || replies->matched_writers() == 0) {
    ASSERT_LT(Clock::now() - t0, 10s) << "raw state endpoints did not match";
    std::this_thread::sleep_for(5ms);
  }
  uint64_t id = 1000;
  const auto request = [&](msg::StateOp op, uint32_t chunk, uint32_t n_chunks, size_t bytes) {
    msg::StateRequest r;
    r.run_id(run_id_);
    r.server("body");
    r.request_id(++id);
    r.op(op);
    r.window(0);
    r.chunk(chunk);
    r.n_chunks(n_chunks);
    r.data().assign(bytes, 1);
    return r;
  };
  const auto expect_reply = [&](const msg::StateRequest& r, msg::StepStatus status,
                                const std::string& text) {
    ASSERT_TRUE(raw->Write(r));
    msg::StateReply reply;
    ASSERT_TRUE(replies->WaitTake(&reply, 5s)) << "no reply to request " << r.request_id();
    EXPECT_EQ(reply.request_id(), r.request_id());
    EXPECT_EQ(reply.status(), status) << reply.detail();
    EXPECT_EQ(reply.window(), 0u);
    EXPECT_EQ(reply.server(), "body");
    EXPECT_NE(reply.detail().find(text), std::string::npos) << reply.detail();
  };

  msg::StateRequest r = request(msg::STATE_SAVE, 0, 1, 0);
  r.run_id(run_id_ + 1);
  expect_reply(r, msg::STEP_REFUSED_WRONG_RUN, "refused by server 'body' of run");
  r = request(msg::STATE_SAVE, 0, 1, 0);
  r.server("brain");
  expect_reply(r, msg::STEP_REFUSED_WRONG_RUN, "server 'brain'");
  expect_reply(request(msg::STATE_LOAD, 0, 0, 10), msg::STEP_HANDLER_FAILED, "0 chunks");
  expect_reply(request(msg::STATE_LOAD, 0, 100000, 10), msg::STEP_HANDLER_FAILED, "100000 chunks");
  expect_reply(request(msg::STATE_LOAD, 3, 5, 10), msg::STEP_HANDLER_FAILED,
               "chunk 3 of 5 arrived without the chunks before it");
  expect_reply(request(msg::STATE_LOAD, 0, 1, vt::kStateChunkBytes + 1), msg::STEP_HANDLER_FAILED,
               "at most 262144");
  expect_reply(request(static_cast<msg::StateOp>(7), 0, 1, 0), msg::STEP_HANDLER_FAILED,
               "unknown operation 7");
  // A LOAD whose chunks skip one: refused once, its remaining chunks are ignored silently.
  msg::StateRequest first = request(msg::STATE_LOAD, 0, 4, 100);
  ASSERT_TRUE(raw->Write(first));
  msg::StateRequest skipped = first;
  skipped.chunk(2);
  expect_reply(skipped, msg::STEP_HANDLER_FAILED, "out of sequence (expected chunk 1 of 4");
  skipped.chunk(3);
  ASSERT_TRUE(raw->Write(skipped));
  msg::StateReply extra;
  EXPECT_FALSE(replies->WaitTake(&extra, 300ms)) << "second reply: " << extra.detail();

  ModelState model = ModelState::Initial(1000);
  StepAndCheck(barrier, body, 0, 3, &model);
  EXPECT_TRUE(body.SaveState(3, 5s) == model.Save());
  EXPECT_TRUE(barrier.Shutdown("test done").empty());
  const vt::ServeResult end = server.Join();
  EXPECT_EQ(end.end, vt::ServeEnd::kShutdown) << end.detail;
}

// A server without save_state/load_state (transport_test_peer without --state-bytes, its own
// process) answers both with a clear failure and serves on.
TEST_P(StateOpsTest, ServerWithoutStateSupportSaysSo) {
  auto proc = StartPeer("body", "body");
  Body body(Orchestrator(), "body", run_id_);
  body.WatchProcess(proc.get());
  vt::Barrier barrier({&body});
  ASSERT_TRUE(barrier.WaitReady().ok);
  ASSERT_TRUE(barrier.Step(0).ok);
  std::string e = ErrorOf([&] { body.SaveState(1, 5s); });
  EXPECT_NE(e.find("SaveState(window 1) of server 'body' failed: STEP_HANDLER_FAILED"),
            std::string::npos)
      << e;
  EXPECT_NE(e.find("server 'body' cannot save/restore state"), std::string::npos) << e;
  const std::vector<uint8_t> bytes(vt::kStateChunkBytes * 3 + 5, 7);
  e = ErrorOf([&] { body.LoadState(1, bytes, 5s); });
  EXPECT_NE(e.find("server 'body' cannot save/restore state"), std::string::npos) << e;
  ASSERT_TRUE(barrier.Step(1).ok);
  EXPECT_TRUE(barrier.Shutdown("test done").empty());
  const auto st = proc->WaitFor(5s);
  ASSERT_TRUE(st);
  EXPECT_TRUE(st->ok()) << st->Describe();
}

// No server at all: the client gives up after its timeout with a clear message.
TEST_P(StateOpsTest, ClientTimesOutWithoutServer) {
  Body ghost(Orchestrator(), "ghost", run_id_);
  auto t0 = Clock::now();
  std::string e = ErrorOf([&] { ghost.SaveState(0, 300ms); });
  auto elapsed = Clock::now() - t0;
  EXPECT_NE(e.find("SaveState(window 0) of server 'ghost' failed: timed out after 300 ms"),
            std::string::npos)
      << e;
  EXPECT_GE(elapsed, 300ms);
  EXPECT_LT(elapsed, 1s);
  t0 = Clock::now();
  e = ErrorOf([&] { ghost.LoadState(3, std::vector<uint8_t>(10, 1), 200ms); });
  elapsed = Clock::now() - t0;
  EXPECT_NE(
      e.find("LoadState(window 3, 10 bytes) of server 'ghost' failed: timed out after 200 ms"),
      std::string::npos)
      << e;
  EXPECT_LT(elapsed, 1s);
}

// The server process is killed: the next state request reports the exit (pidfd of the watched
// process) at once, not after the timeout.
TEST_P(StateOpsTest, KilledServerIsReportedByStateRequests) {
  auto proc = StartPeer("body", "body", {"--state-bytes", "1000"});
  Body body(Orchestrator(), "body", run_id_);
  body.WatchProcess(proc.get());
  vt::Barrier barrier({&body});
  ASSERT_TRUE(barrier.WaitReady().ok);
  ASSERT_TRUE(barrier.Step(0).ok);
  EXPECT_EQ(body.SaveState(1, 5s).size(), 1000u);
  ASSERT_EQ(::kill(proc->pid(), SIGKILL), 0);
  ASSERT_TRUE(proc->WaitFor(5s));
  const auto t0 = Clock::now();
  const std::string e = ErrorOf([&] { body.SaveState(1, 5s); });
  EXPECT_NE(e.find("SaveState(window 1) of server 'body' failed: server process exited: killed "
                   "by signal 9"),
            std::string::npos)
      << e;
  EXPECT_LT(Clock::now() - t0, 1s);
}

// Send and Wait are the two halves of Step: the caller may work in between; misuse is reported.
TEST_P(StateOpsTest, SendAndWaitSplitTheStep) {
  InTestServer server(cfg_, "body", run_id_, false, 0);
  Body body(Orchestrator(), "body", run_id_);
  vt::Barrier barrier({&body});
  ASSERT_TRUE(barrier.WaitReady().ok);
  ModelState model = ModelState::Initial(0);
  for (uint64_t k = 0; k < 3; ++k) {
    ASSERT_TRUE(barrier.Send(k).ok);
    std::this_thread::sleep_for(20ms);  // the orchestrator's own work
    const vt::BarrierResult r = barrier.Wait(k);
    ASSERT_TRUE(r.ok) << r.detail;
    model.Step(k);
    EXPECT_EQ(body.output().joints()[0].position(), static_cast<double>(model.counter));
  }
  StepAndCheck(barrier, body, 3, 5, &model);
  const vt::BarrierTimings& t = barrier.timings();
  EXPECT_EQ(t.send.count(), 5u);
  EXPECT_EQ(t.round_trip.count(), 5u);
  EXPECT_EQ(t.blocked.count(), 5u);
  EXPECT_GE(t.round_trip.max(), 20ms);  // includes the work between Send and Wait
  EXPECT_NE(barrier.TimingsJson().find("\"blocked\":"), std::string::npos);
  EXPECT_TRUE(barrier.Shutdown("test done").empty());
  server.Join();

  vt::Barrier misuse({&body});
  const vt::BarrierResult w = misuse.Wait(0);
  EXPECT_FALSE(w.ok);
  EXPECT_NE(w.detail.find("no window was sent"), std::string::npos) << w.detail;
}

TEST_P(StateOpsTest, SendTwiceIsRefused) {
  InTestServer server(cfg_, "body", run_id_, false, 0);
  Body body(Orchestrator(), "body", run_id_);
  vt::Barrier barrier({&body});
  ASSERT_TRUE(barrier.WaitReady().ok);
  ASSERT_TRUE(barrier.Send(0).ok);
  const vt::BarrierResult again = barrier.Send(1);
  EXPECT_FALSE(again.ok);
  EXPECT_NE(again.detail.find("window 0 was sent and not waited for"), std::string::npos)
      << again.detail;
  EXPECT_TRUE(barrier.Shutdown("test done").empty());
  server.Join();
}

// SaveState/LoadState round trips of a 5 MiB state with a server in its own process
// (transport_test_peer --state-bytes), as the orchestrator will do at a checkpoint. The timings
// are printed (docs/transport.md); the bound checked here is only a sanity bound.
TEST_P(StateOpsTest, StateTransferTimings) {
  auto proc = StartPeer("brain", "brain", {"--state-bytes", std::to_string(kBlobBytes)});
  vt::ServerClient<msg::BrainInput, msg::BrainOutput> brain(Orchestrator(), "brain", run_id_);
  brain.WatchProcess(proc.get());
  vt::Barrier barrier({&brain});
  ASSERT_TRUE(barrier.WaitReady().ok);
  ASSERT_TRUE(barrier.Step(0).ok);
  std::vector<uint8_t> bytes(kBlobBytes);
  for (size_t i = 0; i < bytes.size(); ++i) bytes[i] = static_cast<uint8_t>(i % 251);
  vt::LogHistogram save, load;
  Clock::duration first_save{}, first_load{};  // the first transfer on this connection
  constexpr int kRounds = 10;
  for (int i = 0; i < kRounds; ++i) {
    auto t0 = Clock::now();
    const std::vector<uint8_t> got = brain.SaveState(1, 10s);
    save.Record(Clock::now() - t0);
    if (i == 0) first_save = Clock::now() - t0;
    ASSERT_TRUE(got == bytes) << "round " << i;
    bytes[static_cast<size_t>(i) * 4099] ^= 0xff;  // each round loads a different state
    t0 = Clock::now();
    brain.LoadState(1, bytes, 10s);
    load.Record(Clock::now() - t0);
    if (i == 0) first_load = Clock::now() - t0;
  }
  std::cout << "[ timing ] {\"profile\":\"" << GetParam() << "\",\"state_bytes\":" << kBlobBytes
            << ",\"rounds\":" << kRounds << ",\"save_ms\":{\"first\":" << Ms(first_save)
            << ",\"median\":" << Ms(save.median()) << ",\"max\":" << Ms(save.max())
            << "},\"load_ms\":{\"first\":" << Ms(first_load) << ",\"median\":" << Ms(load.median())
            << ",\"max\":" << Ms(load.max()) << "}}" << std::endl;
  EXPECT_LT(save.max(), 5s);
  EXPECT_LT(load.max(), 5s);
  ASSERT_TRUE(barrier.Step(1).ok);
  EXPECT_TRUE(barrier.Shutdown("test done").empty());
  const auto st = proc->WaitFor(5s);
  ASSERT_TRUE(st);
  EXPECT_TRUE(st->ok()) << st->Describe();
}

INSTANTIATE_TEST_SUITE_P(Profiles, StateOpsTest, ::testing::Values("shm", "udp_loopback"),
                         [](const auto& info) { return info.param; });

}  // namespace
