// Lockstep protocol over real Fast DDS between real processes (transport_test_peer), once per
// participant profile (shared memory, UDP loopback). Each test process uses its own DDS domain
// (derived from its PID) and run id, so parallel ctest runs do not cross-talk.
#include <signal.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include <fastdds/rtps/transport/shared_mem/SharedMemTransportDescriptor.h>
#include <fastrtps/utils/IPLocator.h>
#include <fastrtps/xmlparser/XMLProfileManager.h>
#include <fastdds/dds/subscriber/qos/DataReaderQos.hpp>

#include "common/transport/barrier.h"
#include "common/transport/shm_cleanup.h"
#include "common/transport/step_server.h"
#include "common/transport/transport_config.h"

namespace vt = vorloop::transport;
namespace msg = vorloop::msg;
namespace fs = std::filesystem;
using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

namespace {

std::string ReadFile(const fs::path& p) {
  std::ifstream f(p);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

class LockstepTest : public ::testing::TestWithParam<std::string> {
 protected:
  void SetUp() override {
    cfg_.domain_id = vt::DomainIdFromPid();
    cfg_.profiles_xml = VL_DDS_PROFILES_XML;
    cfg_.participant_profile = GetParam();
    run_id_ = 1000 + static_cast<uint64_t>(::getpid());
    run_dir_ = fs::temp_directory_path() / ("vl_transport_" + std::to_string(::getpid()));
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

  std::unique_ptr<vt::ChildProcess> StartPeer(const std::string& mode, const std::string& role,
                                              const std::string& name,
                                              std::vector<std::string> extra = {}) {
    vt::ChildSpec spec;
    spec.executable = VL_TEST_PEER;
    spec.args = {"--mode",    mode,
                 "--name",    name,
                 "--domain",  std::to_string(cfg_.domain_id),
                 "--profile", cfg_.participant_profile,
                 "--run-id",  std::to_string(run_id_)};
    if (!role.empty()) spec.args.insert(spec.args.end(), {"--role", role});
    spec.args.insert(spec.args.end(), extra.begin(), extra.end());
    spec.stdout_file = run_dir_ / (name + "_" + mode + ".out");
    spec.stderr_file = run_dir_ / (name + "_" + mode + ".err");
    auto child = std::make_unique<vt::ChildProcess>(spec);
    shm_watch_.Add(child->pid());
    return child;
  }

  /// A lost step and a lost result are re-sent and answered once each (the test below);
  /// `extra`: more flags of the serving peer.
  void ExpectResendsAnsweredOnce(const std::vector<std::string>& extra);

  vt::TransportConfig cfg_;
  uint64_t run_id_{0};
  fs::path run_dir_;
  std::unique_ptr<vt::Participant> participant_;
  vt::ShmOwnerWatch shm_watch_;  // the peers' files in /dev/shm
};

// The next result on `r` that is not the answer to a join probe: Barrier::WaitReady's probes are
// answered to every reader of the output topic in the run partition, raw test readers included.
template <class Result>
bool WaitTakeSkippingProbes(vt::Reader<Result>& r, Result* out, std::chrono::nanoseconds timeout) {
  const auto deadline = Clock::now() + timeout;
  for (;;) {
    const auto left = deadline - Clock::now();
    if (left <= 0s || !r.WaitTake(out, left)) return false;
    if (out->reply().window() != vt::topics::kJoinProbeWindow) return true;
  }
}

// Fills the brain input of window k with values that depend on k.
void FillBrainInput(uint64_t k, msg::BrainInput* in) {
  in->devices().resize(2);
  in->devices()[0].device("mf");
  in->devices()[0].rates_hz() = {1.0 * k, 2.5, 100.0};
  in->devices()[1].device("cf");
  in->devices()[1].rates_hz() = {25.0, 0.5 * k};
  in->spikes().clear();
  for (uint32_t j = 0; j < 5; ++j) {
    msg::InjectedSpike s;
    s.tick(static_cast<uint32_t>((j + k) % 20));
    s.pop(static_cast<uint16_t>(j % 2 == 0 ? 3 : 1));
    s.index(static_cast<uint32_t>(10 * j + k));
    in->spikes().push_back(s);
  }
}

// The test peer's brain rule (see test_peer.cpp), recomputed from the input.
void ExpectBrainOutput(uint64_t k, const msg::BrainInput& in, const msg::BrainOutput& out) {
  ASSERT_EQ(out.window(), k);
  ASSERT_EQ(out.readout_names().size(), in.devices().size());
  for (size_t i = 0; i < in.devices().size(); ++i) {
    double sum = 0;
    for (double r : in.devices()[i].rates_hz()) sum += r;
    EXPECT_EQ(out.readout_names()[i], in.devices()[i].device());
    EXPECT_DOUBLE_EQ(out.readout_values()[i], sum + static_cast<double>(k));
  }
  std::map<uint16_t, std::vector<msg::InjectedSpike>> by_pop;
  for (const auto& s : in.spikes()) by_pop[s.pop()].push_back(s);
  ASSERT_EQ(out.populations().size(), by_pop.size());
  size_t p = 0;
  for (const auto& [pop, spikes] : by_pop) {
    const msg::PopulationSpikes& ps = out.populations()[p++];
    EXPECT_EQ(ps.pop(), pop);
    EXPECT_EQ(ps.population(), "pop" + std::to_string(pop));
    ASSERT_EQ(ps.tick().size(), spikes.size());
    ASSERT_EQ(ps.index().size(), spikes.size());
    ASSERT_EQ(ps.multiplicity().size(), spikes.size());
    for (size_t j = 0; j < spikes.size(); ++j) {
      EXPECT_EQ(ps.tick()[j], spikes[j].tick());
      EXPECT_EQ(ps.index()[j], spikes[j].index() + 1);
      EXPECT_EQ(ps.multiplicity()[j], 1 + spikes[j].index() % 2);
    }
  }
}

void FillJointCommands(uint64_t k, msg::JointCommands* in) {
  in->commands().resize(3);
  const char* names[] = {"neck_yaw", "eye_left_yaw", "eye_right_yaw"};
  const msg::JointMode modes[] = {msg::JOINT_VELOCITY, msg::JOINT_POSITION, msg::JOINT_TORQUE};
  for (size_t i = 0; i < 3; ++i) {
    in->commands()[i].joint(names[i]);
    in->commands()[i].mode(modes[i]);
    in->commands()[i].value(0.25 * static_cast<double>(i) - 0.01 * static_cast<double>(k));
  }
}

void ExpectJointState(uint64_t k, const msg::JointCommands& in, const msg::JointState& out) {
  ASSERT_EQ(out.window(), k);
  EXPECT_EQ(out.sim_time_ns(), (k + 1) * 10'000'000ull);
  ASSERT_EQ(out.joints().size(), in.commands().size());
  for (size_t i = 0; i < in.commands().size(); ++i) {
    const auto& c = in.commands()[i];
    const auto& j = out.joints()[i];
    EXPECT_EQ(j.joint(), c.joint());
    EXPECT_DOUBLE_EQ(j.position(), c.value() + static_cast<double>(k));
    EXPECT_DOUBLE_EQ(j.velocity(), 2.0 * c.value());
    EXPECT_DOUBLE_EQ(j.effort(), static_cast<double>(c.mode()));
  }
}

TEST_P(LockstepTest, RoundTripOfEveryMessageType) {
  auto brain_proc = StartPeer("serve", "brain", "brain");
  auto body_proc = StartPeer("serve", "body", "body");
  vt::Participant& p = Orchestrator();
  auto ros = p.MakeReader<sensor_msgs::msg::JointState>(vt::topics::kRos2Joints, "vl_observer");
  EXPECT_EQ(vt::DdsTypeName<sensor_msgs::msg::JointState>(), "sensor_msgs::msg::dds_::JointState_");
  EXPECT_EQ(std::string(ros->raw()->get_topicdescription()->get_type_name()),
            "sensor_msgs::msg::dds_::JointState_");

  vt::ServerClient<msg::BrainInput, msg::BrainOutput> brain(p, "brain", run_id_);
  vt::ServerClient<msg::JointCommands, msg::JointState> body(p, "body", run_id_);
  brain.WatchProcess(brain_proc.get());
  body.WatchProcess(body_proc.get());
  vt::Barrier barrier({&brain, &body});
  const vt::BarrierResult ready = barrier.WaitReady();
  ASSERT_TRUE(ready.ok) << ready.detail;
  EXPECT_EQ(brain.hello().pid(), brain_proc->pid());
  EXPECT_EQ(body.hello().pid(), body_proc->pid());
  EXPECT_EQ(brain.hello().role(), "brain");
  EXPECT_EQ(brain.hello().config_sha256(), std::string(64, 'b'));
  EXPECT_EQ(body.hello().state(), msg::SERVER_READY);
  EXPECT_EQ(brain.hello().next_window(), 0u);

  constexpr uint64_t kWindows = 20;
  for (uint64_t k = 0; k < kWindows; ++k) {
    FillBrainInput(k, &brain.next_input());
    FillJointCommands(k, &body.next_input());
    const vt::BarrierResult r = barrier.Step(k);
    ASSERT_TRUE(r.ok) << r.detail;
    ExpectBrainOutput(k, brain.next_input(), brain.output());
    ExpectJointState(k, body.next_input(), body.output());
    EXPECT_EQ(brain.output().run_id(), run_id_);

    sensor_msgs::msg::JointState js;
    ASSERT_TRUE(ros->WaitTake(&js, 2s)) << "no ROS 2 joint state for window " << k;
    ASSERT_EQ(js.name().size(), 3u);
    EXPECT_EQ(js.name()[0], "neck_yaw");
    EXPECT_EQ(js.header().frame_id(), "icub");
    EXPECT_EQ(static_cast<uint64_t>(js.header().stamp().sec()) * 1'000'000'000ull +
                  js.header().stamp().nanosec(),
              body.output().sim_time_ns());
    EXPECT_DOUBLE_EQ(js.position()[1], body.output().joints()[1].position());
  }
  EXPECT_EQ(barrier.timings().round_trip.count(), kWindows);
  EXPECT_EQ(barrier.timings().wait[1].count(), kWindows);

  EXPECT_TRUE(barrier.Shutdown("test done").empty());
  const auto b = brain_proc->WaitFor(5s);
  const auto d = body_proc->WaitFor(5s);
  ASSERT_TRUE(b && d);
  EXPECT_TRUE(b->ok()) << b->Describe();
  EXPECT_TRUE(d->ok()) << d->Describe();
}

// Every lockstep endpoint is in the run's partition: endpoints of another run, or of a tool in the
// default partition, on the same topics and domain never match (so they can neither inject
// samples nor hold back the run's reliable writers), while the run itself proceeds.
TEST_P(LockstepTest, EndpointsOutsideTheRunPartitionNeverMatch) {
  vt::Participant& p = Orchestrator();
  vt::ServerClient<msg::BrainInput, msg::BrainOutput> brain(p, "brain", run_id_);
  auto tool_result = p.MakeReader<msg::BrainStepResult>(vt::topics::Output("brain"));
  auto tool_step = p.MakeWriter<msg::BrainStep>(vt::topics::Input("brain"));
  auto other_result = p.MakeReader<msg::BrainStepResult>(vt::topics::Output("brain"), {},
                                                         vt::RunPartition(run_id_ + 1));
  auto other_hello = p.MakeReader<msg::ServerHello>(vt::topics::Hello("brain"), "vl_latched",
                                                    vt::RunPartition(run_id_ + 1));
  vt::Barrier barrier({&brain});
  auto proc = StartPeer("serve", "brain", "brain");
  const vt::BarrierResult ready = barrier.WaitReady();
  ASSERT_TRUE(ready.ok) << ready.detail;
  for (uint64_t k = 0; k < 5; ++k) {
    FillBrainInput(k, &brain.next_input());
    const vt::BarrierResult r = barrier.Step(k);
    ASSERT_TRUE(r.ok) << r.detail;
  }
  EXPECT_EQ(tool_result->matched_writers(), 0);
  EXPECT_EQ(tool_step->matched_readers(), 0);
  EXPECT_EQ(other_result->matched_writers(), 0);
  EXPECT_EQ(other_hello->matched_writers(), 0);
  msg::BrainStepResult ignored;
  EXPECT_FALSE(tool_result->Take(&ignored));
  EXPECT_FALSE(other_result->Take(&ignored));
  EXPECT_TRUE(barrier.Shutdown("test done").empty());
  const auto st = proc->WaitFor(5s);
  ASSERT_TRUE(st);
  EXPECT_TRUE(st->ok()) << st->Describe();
}

// Issue 13 defect 2: a reliable reader inside the run's partition that never acknowledges (a
// frozen tool) must not hold back the barrier. The stuck reader is keep-all with room for one
// sample and never takes: Fast DDS refuses further samples into its full history and never
// acknowledges them. It is in a second participant with intraprocess delivery off, so that its
// (missing) acknowledgements travel as between processes. With keep-all step writers (256
// samples, 1 s max_blocking_time), window 256's write blocked 1 s and failed; with keep-last
// writers every window is as fast as without it.
TEST_P(LockstepTest, ReaderInThePartitionThatNeverAcknowledgesDoesNotHoldBackTheBarrier) {
  eprosima::fastrtps::LibrarySettingsAttributes library;
  library.intraprocess_delivery = eprosima::fastrtps::INTRAPROCESS_OFF;
  eprosima::fastrtps::xmlparser::XMLProfileManager::library_settings(library);
  vt::Participant& p = Orchestrator();
  vt::ServerClient<msg::BrainInput, msg::BrainOutput> brain(p, "brain", run_id_);
  vt::Participant tool(cfg_, "vl_test_stuck_tool");
  // Creates the topics and the partition's subscriber in the tool's participant.
  auto tool_results = tool.MakeReader<msg::BrainStepResult>(vt::topics::Output("brain"), {},
                                                            vt::RunPartition(run_id_));
  auto tool_steps =
      tool.MakeReader<msg::BrainStep>(vt::topics::Input("brain"), {}, vt::RunPartition(run_id_));
  vt::dds::DataReaderQos stuck_qos = vt::dds::DATAREADER_QOS_DEFAULT;
  stuck_qos.reliability().kind = vt::dds::RELIABLE_RELIABILITY_QOS;
  stuck_qos.durability().kind = vt::dds::VOLATILE_DURABILITY_QOS;
  stuck_qos.history().kind = vt::dds::KEEP_ALL_HISTORY_QOS;
  stuck_qos.resource_limits().max_samples = 1;
  stuck_qos.resource_limits().max_instances = 1;
  stuck_qos.resource_limits().max_samples_per_instance = 1;
  stuck_qos.resource_limits().allocated_samples = 1;
  struct StuckReaders {  // deleted before the tool's participant, also when an ASSERT fails
    std::vector<std::pair<vt::dds::Subscriber*, vt::dds::DataReader*>> readers;
    ~StuckReaders() {
      for (const auto& [sub, r] : readers) sub->delete_datareader(r);
    }
  } stuck_readers;
  auto& stuck = stuck_readers.readers;
  for (vt::dds::DataReader* r : {tool_results->raw(), tool_steps->raw()}) {
    vt::dds::Subscriber* sub = const_cast<vt::dds::Subscriber*>(r->get_subscriber());
    vt::dds::DataReader* s = sub->create_datareader(
        const_cast<vt::dds::TopicDescription*>(r->get_topicdescription()), stuck_qos);
    ASSERT_NE(s, nullptr);
    stuck.emplace_back(sub, s);
  }
  vt::Barrier barrier({&brain});
  auto proc = StartPeer("serve", "brain", "brain");
  const vt::BarrierResult ready = barrier.WaitReady();
  ASSERT_TRUE(ready.ok) << ready.detail;
  // Both stuck readers matched the run's writers (else the test would prove nothing).
  const auto match_deadline = Clock::now() + 5s;
  vt::dds::SubscriptionMatchedStatus m0, m1;
  do {
    stuck[0].second->get_subscription_matched_status(m0);
    stuck[1].second->get_subscription_matched_status(m1);
    if (m0.current_count > 0 && m1.current_count > 0) break;
    std::this_thread::sleep_for(10ms);
  } while (Clock::now() < match_deadline);
  ASSERT_GT(m0.current_count, 0) << "stuck reader of the results never matched the server";
  ASSERT_GT(m1.current_count, 0) << "stuck reader of the steps never matched the orchestrator";
  constexpr uint64_t kWindows = 400;  // more than a keep-all history of 256 samples holds
  Clock::duration slowest{0};
  for (uint64_t k = 0; k < kWindows; ++k) {
    FillBrainInput(k, &brain.next_input());
    const auto t0 = Clock::now();
    const vt::BarrierResult r = barrier.Step(k);
    slowest = std::max(slowest, Clock::now() - t0);
    ASSERT_TRUE(r.ok) << "window " << k << ": " << r.detail;
  }
  // A blocked write waits max_blocking_time (1 s); a window here takes about a millisecond.
  EXPECT_LT(slowest, 500ms) << "a step waited for the reader that never acknowledges";
  EXPECT_TRUE(barrier.Shutdown("test done").empty());
  const auto st = proc->WaitFor(5s);
  ASSERT_TRUE(st);
  EXPECT_TRUE(st->ok()) << st->Describe();
}

// Issue 13, defect 3: an intruder in the run partition that has every endpoint of a server
// (hello writer announcing READY for this run, step reader, result writer, state and shutdown
// endpoints) but is not one must not make the barrier ready: before, WaitReady returned at once
// and window 0 went to the intruder only. Readiness now needs the answer to a join probe, which
// only the real server gives; the run then proceeds normally.
TEST_P(LockstepTest, IntruderInTheRunPartitionCannotMakeAServerReady) {
  vt::Participant& p = Orchestrator();
  vt::ServerClient<msg::BrainInput, msg::BrainOutput> brain(p, "brain", run_id_);
  vt::Barrier barrier({&brain});

  // The intruder's endpoints are on the test's own participant (endpoints of one participant
  // match each other): a second participant in this process can get a participant id beyond
  // the initial peers' range of udp_loopback after the earlier tests and would not be found.
  vt::Participant& intruder = p;
  const std::string part = vt::RunPartition(run_id_);
  auto i_hello =
      intruder.MakeWriter<msg::ServerHello>(vt::topics::Hello("brain"), "vl_latched", part);
  auto i_step = intruder.MakeReader<msg::BrainStep>(vt::topics::Input("brain"), {}, part);
  auto i_result = intruder.MakeWriter<msg::BrainStepResult>(vt::topics::Output("brain"), {}, part);
  auto i_state_request = intruder.MakeReader<msg::StateRequest>(
      vt::topics::StateRequest("brain"), intruder.config().state_reader_profile, part);
  auto i_state_reply = intruder.MakeWriter<msg::StateReply>(
      vt::topics::StateReply("brain"), intruder.config().state_writer_profile, part);
  auto i_shutdown = intruder.MakeReader<msg::Shutdown>(vt::topics::kShutdown, {}, part);
  msg::ServerHello h;
  h.run_id(run_id_);
  h.server("brain");
  h.role("brain");
  h.state(msg::SERVER_READY);
  h.next_window(0);
  ASSERT_TRUE(i_hello->Write(h));
  const auto t0 = Clock::now();
  while (i_step->matched_writers() == 0 || i_result->matched_readers() == 0 ||
         i_state_request->matched_writers() == 0 || i_state_reply->matched_readers() == 0 ||
         i_shutdown->matched_writers() == 0) {
    ASSERT_LT(Clock::now() - t0, 10s) << "the intruder's endpoints did not match";
    std::this_thread::sleep_for(5ms);
  }

  // WaitReady in another thread (the barrier is used by one thread at a time: joined below);
  // the server is started from this thread (PR_SET_PDEATHSIG follows the forking thread).
  std::atomic<bool> done{false};
  vt::BarrierResult ready;
  std::thread waiter([&] {
    ready = barrier.WaitReady();
    done = true;
  });
  std::this_thread::sleep_for(1500ms);
  const bool fooled = done.load();
  auto proc = fooled ? nullptr : StartPeer("serve", "brain", "brain");
  waiter.join();
  ASSERT_FALSE(fooled) << "WaitReady returned before the server was started: " << ready.detail;
  ASSERT_TRUE(ready.ok) << ready.detail;
  for (uint64_t k = 0; k < 5; ++k) {
    FillBrainInput(k, &brain.next_input());
    const vt::BarrierResult r = barrier.Step(k);
    ASSERT_TRUE(r.ok) << r.detail;
    ExpectBrainOutput(k, brain.next_input(), brain.output());
  }
  // The intruder's reader did get the probes (it is in the partition): counted, not trusted.
  msg::BrainStep step;
  int probes = 0;
  while (i_step->Take(&step)) probes += step.request().window() == vt::topics::kJoinProbeWindow;
  EXPECT_GT(probes, 1) << "the barrier should have probed the intruder-only path repeatedly";
  EXPECT_TRUE(barrier.Shutdown("test done").empty());
  const auto st = proc->WaitFor(5s);
  ASSERT_TRUE(st);
  EXPECT_TRUE(st->ok()) << st->Describe();
}

// Raw steps for the wrong window, run or server are refused (nothing is simulated, the result's
// output is empty); a repeated past window is refused too. The server then still serves the
// expected window normally.
TEST_P(LockstepTest, OutOfOrderRequestIsRefused) {
  // All our endpoints exist before the server starts, so that the server discovers them together
  // (its result writer waits only until it sees one reader of its topic).
  vt::Participant& p = Orchestrator();
  vt::ServerClient<msg::BrainInput, msg::BrainOutput> brain(p, "brain", run_id_);
  // The test's own endpoints on the same topics: the orchestrator would never send these steps.
  auto raw_step =
      p.MakeWriter<msg::BrainStep>(vt::topics::Input("brain"), {}, vt::RunPartition(run_id_));
  auto raw_result = p.MakeReader<msg::BrainStepResult>(vt::topics::Output("brain"), {},
                                                       vt::RunPartition(run_id_));
  vt::Barrier barrier({&brain});
  auto proc = StartPeer("serve", "brain", "brain");
  ASSERT_TRUE(barrier.WaitReady().ok);

  const auto t0 = Clock::now();
  while (raw_result->matched_writers() == 0 || raw_step->matched_readers() == 0) {
    ASSERT_LT(Clock::now() - t0, 10s) << "raw endpoints did not match";
    std::this_thread::sleep_for(5ms);
  }
  msg::BrainStep step;
  FillBrainInput(5, &step.input());
  step.request().run_id(run_id_);
  step.request().window(5);
  step.request().server("brain");
  ASSERT_TRUE(raw_step->Write(step));
  msg::BrainStepResult result;
  ASSERT_TRUE(WaitTakeSkippingProbes(*raw_result, &result, 5s));
  EXPECT_EQ(result.reply().status(), msg::STEP_REFUSED_OUT_OF_ORDER);
  EXPECT_EQ(result.reply().window(), 5u);
  EXPECT_EQ(result.reply().expected_window(), 0u);
  EXPECT_EQ(result.reply().server(), "brain");
  EXPECT_NE(result.reply().detail().find("expected window 0"), std::string::npos)
      << result.reply().detail();
  EXPECT_EQ(result.output().window(), 5u);
  EXPECT_TRUE(result.output().readout_names().empty()) << "a refused step was simulated";
  EXPECT_TRUE(result.output().populations().empty());

  step.request().run_id(run_id_ + 1);  // another run's request
  step.request().window(0);
  ASSERT_TRUE(raw_step->Write(step));
  ASSERT_TRUE(WaitTakeSkippingProbes(*raw_result, &result, 5s));
  EXPECT_EQ(result.reply().status(), msg::STEP_REFUSED_WRONG_RUN);
  // Addressed to another server. (Window 7: the barrier's reader sees this result too, and a
  // refusal for the run and window it is waiting for would fail its step.)
  step.request().run_id(run_id_);
  step.request().window(7);
  step.request().server("body");
  ASSERT_TRUE(raw_step->Write(step));
  ASSERT_TRUE(WaitTakeSkippingProbes(*raw_result, &result, 5s));
  EXPECT_EQ(result.reply().status(), msg::STEP_REFUSED_WRONG_RUN);
  EXPECT_NE(result.reply().detail().find("server 'body'"), std::string::npos)
      << result.reply().detail();

  for (uint64_t k = 0; k < 3; ++k) {
    FillBrainInput(k, &brain.next_input());
    const vt::BarrierResult r = barrier.Step(k);
    ASSERT_TRUE(r.ok) << r.detail;
    ExpectBrainOutput(k, brain.next_input(), brain.output());
  }
  // The raw reader also saw the three results of the barrier's windows.
  for (uint64_t k = 0; k < 3; ++k) {
    ASSERT_TRUE(WaitTakeSkippingProbes(*raw_result, &result, 5s));
    EXPECT_EQ(result.reply().status(), msg::STEP_OK);
    EXPECT_EQ(result.reply().window(), k);
    EXPECT_EQ(result.reply().expected_window(), k + 1);
  }
  step.request().server("brain");  // a replay of window 1
  step.request().window(1);
  ASSERT_TRUE(raw_step->Write(step));
  ASSERT_TRUE(WaitTakeSkippingProbes(*raw_result, &result, 5s));
  EXPECT_EQ(result.reply().status(), msg::STEP_REFUSED_OUT_OF_ORDER);
  EXPECT_EQ(result.reply().expected_window(), 3u);

  FillBrainInput(3, &brain.next_input());
  const vt::BarrierResult r = barrier.Step(3);
  ASSERT_TRUE(r.ok) << r.detail;
  ExpectBrainOutput(3, brain.next_input(), brain.output());
  EXPECT_TRUE(barrier.Shutdown("test done").empty());
  const auto st = proc->WaitFor(5s);
  ASSERT_TRUE(st);
  EXPECT_TRUE(st->ok()) << st->Describe();
}

// The step sample carries the window's input: a server answers each raw step with the output
// of exactly that input, and reports its compute time; the reply and the output of one result
// belong to the same window.
TEST_P(LockstepTest, EachStepIsAnsweredWithTheOutputOfItsOwnInput) {
  auto proc = StartPeer("serve", "brain", "brain");
  vt::Participant& p = Orchestrator();
  auto hello = p.MakeReader<msg::ServerHello>(vt::topics::Hello("brain"), "vl_latched",
                                              vt::RunPartition(run_id_));
  auto raw_step =
      p.MakeWriter<msg::BrainStep>(vt::topics::Input("brain"), {}, vt::RunPartition(run_id_));
  auto raw_result = p.MakeReader<msg::BrainStepResult>(vt::topics::Output("brain"), {},
                                                       vt::RunPartition(run_id_));
  msg::ServerHello h;
  ASSERT_TRUE(hello->WaitTake(&h, 20s)) << "no hello";
  const auto t0 = Clock::now();
  while (raw_result->matched_writers() == 0 || raw_step->matched_readers() == 0) {
    ASSERT_LT(Clock::now() - t0, 10s) << "raw endpoints did not match";
    std::this_thread::sleep_for(5ms);
  }
  for (uint64_t k = 0; k < 4; ++k) {
    msg::BrainStep step;
    FillBrainInput(k, &step.input());
    step.input().run_id(run_id_);
    step.input().window(k);
    step.request().run_id(run_id_);
    step.request().server("brain");
    step.request().window(k);
    step.request().duration_ns(10'000'000);
    ASSERT_TRUE(raw_step->Write(step));
    msg::BrainStepResult result;
    ASSERT_TRUE(raw_result->WaitTake(&result, 5s));
    EXPECT_EQ(result.reply().status(), msg::STEP_OK) << result.reply().detail();
    EXPECT_EQ(result.reply().window(), k);
    EXPECT_EQ(result.reply().run_id(), run_id_);
    EXPECT_GT(result.reply().compute_ns(), 0u);
    EXPECT_EQ(result.output().run_id(), run_id_);
    ExpectBrainOutput(k, step.input(), result.output());
  }
}

// kill -9 of one server mid-run: the barrier reports it at once (pidfd), with name and window,
// long before the reply timeout; the other server is then stopped cleanly.
TEST_P(LockstepTest, KilledServerIsReportedWithNameAndWindow) {
  auto brain_proc = StartPeer("serve", "brain", "brain");
  auto body_proc = StartPeer("serve", "body", "body");
  vt::Participant& p = Orchestrator();
  vt::ServerClient<msg::BrainInput, msg::BrainOutput> brain(p, "brain", run_id_);
  vt::ServerClient<msg::JointCommands, msg::JointState> body(p, "body", run_id_);
  brain.WatchProcess(brain_proc.get());
  body.WatchProcess(body_proc.get());
  vt::Barrier barrier({&brain, &body});
  ASSERT_TRUE(barrier.WaitReady().ok);
  for (uint64_t k = 0; k < 3; ++k) {
    FillBrainInput(k, &brain.next_input());
    FillJointCommands(k, &body.next_input());
    ASSERT_TRUE(barrier.Step(k).ok);
  }
  ASSERT_EQ(::kill(body_proc->pid(), SIGKILL), 0);
  const auto t0 = Clock::now();
  const vt::BarrierResult r = barrier.Step(3);
  const auto elapsed = Clock::now() - t0;
  ASSERT_FALSE(r.ok);
  EXPECT_EQ(r.server, "body");
  EXPECT_EQ(r.window, 3u);
  EXPECT_NE(r.detail.find("signal 9"), std::string::npos) << r.detail;
  EXPECT_NE(r.detail.find("STEP_OK for window 2"), std::string::npos) << r.detail;
  EXPECT_LT(elapsed, 1s) << r.detail;  // the reply timeout is 5 s
  const auto pending = barrier.Shutdown("body died");
  EXPECT_TRUE(pending.empty());
  const auto st = brain_proc->WaitFor(5s);
  ASSERT_TRUE(st);
  EXPECT_TRUE(st->ok()) << st->Describe();
}

// A lost sample (best-effort step readers with the shm profile: Participant::StepReaderProfile)
// costs a re-send, not the run: the server ignores the first request of window 2 and computes
// window 4 without publishing its first result; the barrier re-sends both steps, the server
// answers the repeated window 4 with the same result without computing it again, and every
// window gets the output of its own input. The server computed 8 windows for 8 steps.
void LockstepTest::ExpectResendsAnsweredOnce(const std::vector<std::string>& extra) {
  std::vector<std::string> args = {"--drop-request-of", "2", "--drop-result-of", "4"};
  args.insert(args.end(), extra.begin(), extra.end());
  auto proc = StartPeer("serve", "brain", "brain", args);
  vt::Participant& p = Orchestrator();
  vt::ServerClient<msg::BrainInput, msg::BrainOutput> brain(p, "brain", run_id_);
  brain.WatchProcess(proc.get());
  vt::Barrier barrier({&brain});
  ASSERT_TRUE(barrier.WaitReady().ok);
  for (uint64_t k = 0; k < 8; ++k) {
    FillBrainInput(k, &brain.next_input());
    const auto t0 = Clock::now();
    ASSERT_TRUE(barrier.Send(k).ok);
    // The caller may change the next input while the window is in flight: a re-send repeats
    // what was sent, not this.
    FillBrainInput(k + 100, &brain.next_input());
    const vt::BarrierResult r = barrier.Wait(k);
    ASSERT_TRUE(r.ok) << r.detail;
    const auto elapsed = Clock::now() - t0;
    msg::BrainInput sent;
    FillBrainInput(k, &sent);
    ExpectBrainOutput(k, sent, brain.output());
    // Windows 2 and 4 waited for one re-send (20 ms); the others for none.
    if (k == 2 || k == 4) {
      EXPECT_GE(elapsed, 20ms) << "window " << k;
    }
  }
  EXPECT_EQ(barrier.timings().resends[0], 2u);
  EXPECT_NE(barrier.TimingsJson().find("\"resends\":{\"brain\":2}"), std::string::npos)
      << barrier.TimingsJson();
  EXPECT_TRUE(barrier.Shutdown("test done").empty());
  const auto b = proc->WaitFor(5s);
  ASSERT_TRUE(b);
  EXPECT_TRUE(b->ok()) << b->Describe();
  EXPECT_NE(ReadFile(run_dir_ / "brain_serve.out").find("after 8 windows"), std::string::npos)
      << ReadFile(run_dir_ / "brain_serve.out");
}

TEST_P(LockstepTest, ALostStepOrResultIsReSentAndEachWindowIsComputedOnce) {
  ExpectResendsAnsweredOnce({});
}

// The same with the steps answered by the Serve thread (StepServerOptions::
// answer_in_receive_thread off) instead of the receive thread's listener.
TEST_P(LockstepTest, TheServeThreadAnswersAsTheReceiveThreadDoes) {
  ExpectResendsAnsweredOnce({"--answer-in-receive-thread", "0"});
}

TEST_P(LockstepTest, LateServerIsReportedAfterTheReplyTimeout) {
  auto proc = StartPeer("serve", "body", "body", {"--work-us", "1500000"});
  vt::Participant& p = Orchestrator();
  vt::ServerClient<msg::JointCommands, msg::JointState> body(p, "body", run_id_);
  body.WatchProcess(proc.get());
  vt::BarrierOptions opts;
  opts.reply_timeout = 300ms;
  vt::Barrier barrier({&body}, opts);
  ASSERT_TRUE(barrier.WaitReady().ok);
  FillJointCommands(0, &body.next_input());
  const auto t0 = Clock::now();
  const vt::BarrierResult r = barrier.Step(0);
  const auto elapsed = Clock::now() - t0;
  ASSERT_FALSE(r.ok);
  EXPECT_EQ(r.server, "body");
  EXPECT_NE(r.detail.find("did not complete window 0 within 300 ms"), std::string::npos)
      << r.detail;
  EXPECT_NE(r.detail.find("no reply yet"), std::string::npos) << r.detail;
  EXPECT_GE(elapsed, 300ms);
  EXPECT_LT(elapsed, 1200ms);
  EXPECT_FALSE(barrier.Step(1).ok);  // a failed barrier stays failed
}

TEST_P(LockstepTest, HandlerFailureIsReportedWithItsDetail) {
  auto proc = StartPeer("serve", "brain", "brain", {"--fail-at-window", "2"});
  vt::Participant& p = Orchestrator();
  vt::ServerClient<msg::BrainInput, msg::BrainOutput> brain(p, "brain", run_id_);
  brain.WatchProcess(proc.get());
  vt::Barrier barrier({&brain});
  ASSERT_TRUE(barrier.WaitReady().ok);
  ASSERT_TRUE(barrier.Step(0).ok);
  ASSERT_TRUE(barrier.Step(1).ok);
  const vt::BarrierResult r = barrier.Step(2);
  ASSERT_FALSE(r.ok);
  EXPECT_EQ(r.server, "brain");
  EXPECT_EQ(r.window, 2u);
  EXPECT_NE(r.detail.find("STEP_HANDLER_FAILED for window 2"), std::string::npos) << r.detail;
  EXPECT_NE(r.detail.find("test failure injected at window 2"), std::string::npos) << r.detail;
}

// The orchestrator's participant goes away cleanly: the server exits by itself (code 3).
TEST_P(LockstepTest, ServerExitsWhenItsOrchestratorLeaves) {
  auto proc = StartPeer("serve", "brain", "brain");
  {
    vt::ServerClient<msg::BrainInput, msg::BrainOutput> brain(Orchestrator(), "brain", run_id_);
    vt::Barrier barrier({&brain});
    ASSERT_TRUE(barrier.WaitReady().ok);
    ASSERT_TRUE(barrier.Step(0).ok);
  }
  const auto t0 = Clock::now();
  participant_.reset();
  const auto st = proc->WaitFor(8s);
  ASSERT_TRUE(st) << "server still running 8 s after its orchestrator left";
  EXPECT_EQ(st->code, 3) << st->Describe();
  EXPECT_LT(Clock::now() - t0, 5s);
}

// The orchestrator process is killed with SIGKILL (no goodbye): the server notices through DDS
// liveliness / participant lease and exits by itself (code 3).
TEST_P(LockstepTest, ServerExitsWhenItsOrchestratorIsKilled) {
  auto server = StartPeer("serve", "brain", "brain");
  auto client = StartPeer("client", "", "brain", {"--windows", "3"});
  const fs::path client_out = run_dir_ / "brain_client.out";
  const auto t0 = Clock::now();
  while (ReadFile(client_out).find("stepped 3") == std::string::npos) {
    ASSERT_FALSE(client->Poll().has_value()) << "client exited early";
    ASSERT_LT(Clock::now() - t0, 20s) << "client did not step 3 windows";
    std::this_thread::sleep_for(20ms);
  }
  ASSERT_EQ(::kill(client->pid(), SIGKILL), 0);
  const auto t_kill = Clock::now();
  const auto st = server->WaitFor(10s);
  ASSERT_TRUE(st) << "server still running 10 s after its orchestrator was killed";
  EXPECT_EQ(st->code, 3) << st->Describe();
  EXPECT_LT(Clock::now() - t_kill, 5s);
  EXPECT_NE(ReadFile(run_dir_ / "brain_serve.out").find("orchestrator lost"), std::string::npos);
}

// No orchestrator ever shows up: the idle timeout ends the server (code 4).
TEST_P(LockstepTest, ServerWithoutOrchestratorExitsAfterIdleTimeout) {
  auto proc = StartPeer("serve", "brain", "brain", {"--idle-timeout-ms", "400"});
  const auto st = proc->WaitFor(10s);
  ASSERT_TRUE(st);
  EXPECT_EQ(st->code, 4) << st->Describe();
}

INSTANTIATE_TEST_SUITE_P(Profiles, LockstepTest, ::testing::Values("shm", "udp_loopback"),
                         [](const auto& info) { return info.param; });

}  // namespace

namespace {

TEST(Participant, UnknownProfileNamesTheProfileAndTheFile) {
  vt::TransportConfig cfg;
  cfg.domain_id = vt::DomainIdFromPid();
  cfg.profiles_xml = VL_DDS_PROFILES_XML;
  cfg.participant_profile = "udp_multicast";
  try {
    vt::Participant p(cfg, "vl_test_bad_profile");
    FAIL() << "expected DdsError";
  } catch (const vt::DdsError& e) {
    EXPECT_NE(std::string(e.what()).find("'udp_multicast'"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("vorloop_profiles.xml"), std::string::npos) << e.what();
  }
}

TEST(Participant, BadDomainAndMissingXmlAreRejected) {
  vt::TransportConfig cfg;
  cfg.profiles_xml = VL_DDS_PROFILES_XML;
  cfg.domain_id = 233;
  EXPECT_THROW(vt::Participant(cfg, "vl_test"), vt::DdsError);
  cfg.domain_id = 1;
  cfg.profiles_xml = "/nonexistent/profiles.xml";
  try {
    vt::Participant p(cfg, "vl_test");
    FAIL() << "expected DdsError";
  } catch (const vt::DdsError& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/profiles.xml"), std::string::npos);
  }
}

// TransportConfig::step_reader_profile overrides the XML's "vl_step.<participant profile>".
TEST(Participant, AnExplicitStepReaderProfileIsUsed) {
  vt::TransportConfig cfg;
  cfg.domain_id = vt::DomainIdFromPid();
  cfg.profiles_xml = VL_DDS_PROFILES_XML;
  cfg.participant_profile = "shm";
  cfg.step_reader_profile = "vl_reliable";
  vt::Participant p(cfg, "vl_test_step_profile");
  EXPECT_EQ(p.StepReaderProfile(), "vl_reliable");
}

TEST(Participant, UnknownEndpointProfileIsReported) {
  vt::TransportConfig cfg;
  cfg.domain_id = vt::DomainIdFromPid();
  cfg.profiles_xml = VL_DDS_PROFILES_XML;
  vt::Participant p(cfg, "vl_test_bad_endpoint");
  try {
    auto w = p.MakeWriter<msg::BrainStep>("vl/x/input", "vl_best_effort");
    FAIL() << "expected DdsError";
  } catch (const vt::DdsError& e) {
    EXPECT_NE(std::string(e.what()).find("'vl_best_effort'"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("vl/x/input"), std::string::npos) << e.what();
  }
}

// The XML profiles are applied, not silently ignored: a profile that failed to apply would leave
// Fast DDS's defaults (builtin transports that multicast on every interface, 3 s heartbeat).
TEST(Participant, ProfilesFromXmlAreApplied) {
  for (const char* profile : {"shm", "udp_loopback"}) {
    vt::TransportConfig cfg;
    cfg.domain_id = vt::DomainIdFromPid();
    cfg.profiles_xml = VL_DDS_PROFILES_XML;
    cfg.participant_profile = profile;
    vt::Participant p(cfg, "vl_test_qos");
    const auto pq = p.raw()->get_qos();
    EXPECT_FALSE(pq.transport().use_builtin_transports) << profile;
    const bool shm = std::string(profile) == "shm";
    // shm: user data over shared memory (first, so it is chosen for peers on this host),
    // discovery over UDP on 127.0.0.1 only (docs/faults.md, the wedged shared-memory listener).
    ASSERT_EQ(pq.transport().user_transports.size(), shm ? 2u : 1u) << profile;
    if (shm) {
      EXPECT_NE(std::dynamic_pointer_cast<eprosima::fastdds::rtps::SharedMemTransportDescriptor>(
                    pq.transport().user_transports[0]),
                nullptr);
    }
    const auto& meta = pq.wire_protocol().builtin.metatrafficUnicastLocatorList;
    ASSERT_EQ(meta.size(), 1u) << profile;
    EXPECT_EQ(meta.begin()->kind, LOCATOR_KIND_UDPv4) << profile;
    EXPECT_EQ(eprosima::fastrtps::rtps::IPLocator::toIPv4string(*meta.begin()), "127.0.0.1");
    EXPECT_TRUE(pq.wire_protocol().builtin.metatrafficMulticastLocatorList.empty()) << profile;
    EXPECT_EQ(pq.wire_protocol().builtin.discovery_config.leaseDuration.seconds, 3);
    auto w = p.MakeWriter<msg::BodyStep>("vl/qos/input");
    const auto wq = w->raw()->get_qos();
    EXPECT_EQ(wq.reliability().kind, vt::dds::RELIABLE_RELIABILITY_QOS);
    // Step topics: keep-last (a tool in the run's partition never makes a write wait),
    // transient-local writers for late tools, volatile participant readers.
    EXPECT_EQ(wq.history().kind, vt::dds::KEEP_LAST_HISTORY_QOS);
    EXPECT_EQ(wq.history().depth, 100);  // 1 s of windows for a late tool (docs/interop.md)
    EXPECT_EQ(wq.durability().kind, vt::dds::TRANSIENT_LOCAL_DURABILITY_QOS);
    auto r = p.MakeReader<msg::BodyStep>("vl/qos/input");
    EXPECT_EQ(r->raw()->get_qos().durability().kind, vt::dds::VOLATILE_DURABILITY_QOS);
    EXPECT_EQ(r->raw()->get_qos().reliability().kind, vt::dds::RELIABLE_RELIABILITY_QOS);
    // The participants' own step readers: best effort on one host over shared memory (the
    // writers above stay reliable for tools), reliable over UDP.
    EXPECT_EQ(p.StepReaderProfile(), shm ? "vl_step.shm" : "vl_reliable") << profile;
    auto sr_step = p.MakeReader<msg::BodyStep>("vl/qos/input2", p.StepReaderProfile());
    EXPECT_EQ(sr_step->raw()->get_qos().reliability().kind,
              shm ? vt::dds::BEST_EFFORT_RELIABILITY_QOS : vt::dds::RELIABLE_RELIABILITY_QOS);
    EXPECT_EQ(sr_step->raw()->get_qos().durability().kind, vt::dds::VOLATILE_DURABILITY_QOS);
    EXPECT_EQ(wq.reliable_writer_qos().times.heartbeatPeriod.seconds, 0);
    EXPECT_EQ(wq.reliable_writer_qos().times.heartbeatPeriod.nanosec, 10'000'000u);
    EXPECT_EQ(wq.liveliness().lease_duration.seconds, 1);
    auto h = p.MakeWriter<msg::ServerHello>("vl/qos/hello", "vl_latched");
    EXPECT_EQ(h->raw()->get_qos().durability().kind, vt::dds::TRANSIENT_LOCAL_DURABILITY_QOS);
    auto sw = p.MakeWriter<msg::StateReply>("vl/qos/state_reply", "vl_state");
    const auto sq = sw->raw()->get_qos();
    EXPECT_EQ(sq.reliability().kind, vt::dds::RELIABLE_RELIABILITY_QOS);
    EXPECT_EQ(sq.history().kind, vt::dds::KEEP_ALL_HISTORY_QOS);
    EXPECT_EQ(sq.resource_limits().max_samples, 64);
    EXPECT_EQ(sq.endpoint().history_memory_policy,
              eprosima::fastrtps::rtps::DYNAMIC_REUSABLE_MEMORY_MODE);
    auto sr = p.MakeReader<msg::StateRequest>("vl/qos/state_request", "vl_state");
    EXPECT_EQ(sr->raw()->get_qos().reliability().kind, vt::dds::RELIABLE_RELIABILITY_QOS);
    // Observer topics: keep-last (a write never waits for a slow reader), and a tool that
    // starts late is answered within 100 ms.
    auto ow = p.MakeWriter<sensor_msgs::msg::JointState>("rt/qos/joints", "vl_observer");
    EXPECT_EQ(ow->raw()->get_qos().history().kind, vt::dds::KEEP_LAST_HISTORY_QOS);
    EXPECT_EQ(ow->raw()->get_qos().history().depth, 100);
    EXPECT_EQ(ow->raw()->get_qos().reliability().kind, vt::dds::RELIABLE_RELIABILITY_QOS);
    EXPECT_EQ(ow->raw()->get_qos().durability().kind, vt::dds::TRANSIENT_LOCAL_DURABILITY_QOS);
    EXPECT_EQ(pq.wire_protocol().builtin.discovery_config.leaseDuration_announcementperiod.seconds,
              0);
    EXPECT_EQ(pq.wire_protocol().builtin.discovery_config.leaseDuration_announcementperiod.nanosec,
              100'000'000u);
  }
}

}  // namespace
