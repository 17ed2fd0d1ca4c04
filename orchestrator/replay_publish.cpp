// `orchestrator replay REC --publish` (docs/recording.md, "Publish"): the recorded messages played
// onto a DDS domain by a plain publisher, for outside tools (ROS 2 tools, Foxglove bridges, DDS
// scripts) to watch as if the run were live: the same topic and type names as a live run
// (rt/icub/joints, rt/clock in the default partition; vl/<participant>/input and /output as the
// lockstep envelopes in the recorded run's partition), paced by log time against the wall clock.
//
// Every writer uses the observer QoS (vl_observer: keep-last, so a write never waits for a
// reader): a slow or stuck tool loses the oldest samples, never slows the publisher.
#include <fnmatch.h>

#include <chrono>
#include <cstdio>
#include <memory>
#include <thread>

#include "common/transport/dds.h"
#include "common/transport/topics.h"
#include "orchestrator/recording/recorder.h"
#include "orchestrator/replay.h"
#include "ros2/ros2_msgs.h"
#include "transfer_functions/host/cdr_codec.h"
#include "vorloop/vorloop_msgs.h"

namespace vorloop::orchestrator {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

bool TopicSelected(const std::vector<std::string>& patterns, const std::string& topic) {
  if (patterns.empty()) return true;
  for (const std::string& p : patterns)
    if (p == topic || ::fnmatch(p.c_str(), topic.c_str(), 0) == 0) return true;
  return false;
}

namespace {

/// One recorded channel and the DDS writer that plays it.
class Channel {
 public:
  virtual ~Channel() = default;
  /// Publishes the recorded message of window k if there is one. False (with *why) if the
  /// recorded bytes do not decode; a write refused by DDS is counted, not an error.
  virtual bool Publish(uint64_t k, std::string* why) = 0;
  virtual int matched() const = 0;
  virtual bool WaitAcknowledged(std::chrono::nanoseconds t) = 0;
  uint64_t written{0}, refused{0};
  std::string topic, dds_topic;
};

template <class Msg>
class Typed : public Channel {
 public:
  Typed(transport::Participant& p, const std::string& dds_topic_name, const std::string& partition)
      : writer_(p.MakeWriter<Msg>(dds_topic_name, "vl_observer", partition)) {
    dds_topic = dds_topic_name;
  }
  int matched() const override { return writer_->matched_readers(); }
  bool WaitAcknowledged(std::chrono::nanoseconds t) override {
    return writer_->WaitAcknowledged(t);
  }

 protected:
  void Write() {
    if (writer_->Write(msg_))
      ++written;
    else
      ++refused;
  }
  std::unique_ptr<transport::Writer<Msg>> writer_;
  Msg msg_;
};

/// A recorded payload type as its lockstep envelope (BrainStep, BodyStepResult, ...).
template <class Env, bool kIsInput>
class EnvelopeChannel final : public Typed<Env> {
 public:
  EnvelopeChannel(transport::Participant& p, const RecordedRun& rec, const std::string& topic_name,
                  const std::string& participant, uint64_t run_id, uint64_t window_ns)
      : Typed<Env>(p,
                   kIsInput ? transport::topics::Input(participant)
                            : transport::topics::Output(participant),
                   transport::RunPartition(run_id)),
        rec_(rec),
        participant_(participant),
        run_id_(run_id),
        window_ns_(window_ns) {
    this->topic = topic_name;
  }
  bool Publish(uint64_t k, std::string* why) override {
    const std::vector<uint8_t>* b = rec_.Find(this->topic, k);
    if (b == nullptr) return true;
    Env& m = this->msg_;
    auto& payload = Payload(m);
    if (!tf::DecodeCdr(*b, &payload, why)) return false;
    payload.run_id(run_id_);  // recorded as 0 (docs/recording.md); live samples carry the run's
    if constexpr (kIsInput) {
      m.request().run_id(run_id_);
      m.request().window(k);
      m.request().server(participant_);
      m.request().t_start_ns(k * window_ns_);
      m.request().duration_ns(window_ns_);
    } else {
      m.reply().run_id(run_id_);
      m.reply().window(k);
      m.reply().server(participant_);
      m.reply().status(msg::STEP_OK);
      m.reply().expected_window(k + 1);
      m.reply().compute_ns(0);  // not recorded
    }
    this->Write();
    return true;
  }

 private:
  static auto& Payload(Env& m) {
    if constexpr (kIsInput)
      return m.input();
    else
      return m.output();
  }
  const RecordedRun& rec_;
  std::string participant_;
  uint64_t run_id_, window_ns_;
};

/// /icub/joints as rt/icub/joints (sensor_msgs/msg/JointState, default partition).
class JointsChannel final : public Typed<sensor_msgs::msg::JointState> {
 public:
  JointsChannel(transport::Participant& p, const RecordedRun& rec)
      : Typed(p, std::string(transport::topics::kRos2Joints), ""), rec_(rec) {
    topic = recording::kRos2JointsTopic;
  }
  bool Publish(uint64_t k, std::string* why) override {
    const std::vector<uint8_t>* b = rec_.Find(topic, k);
    if (b == nullptr) return true;
    if (!tf::DecodeCdr(*b, &msg_, why)) return false;
    Write();
    return true;
  }

 private:
  const RecordedRun& rec_;
};

/// rt/clock (rosgraph_msgs/msg/Clock): not recorded; derived as a live run publishes it, the
/// simulated time at the end of window k, (k+1) * window_ns. Selected as topic "/clock".
class ClockChannel final : public Typed<rosgraph_msgs::msg::Clock> {
 public:
  ClockChannel(transport::Participant& p, uint64_t window_ns)
      : Typed(p, std::string(transport::topics::kRos2Clock), ""), window_ns_(window_ns) {
    topic = "/clock";
  }
  bool Publish(uint64_t k, std::string*) override {
    const uint64_t t = (k + 1) * window_ns_;
    msg_.clock().sec(static_cast<int32_t>(t / 1'000'000'000));
    msg_.clock().nanosec(static_cast<uint32_t>(t % 1'000'000'000));
    Write();
    return true;
  }

 private:
  uint64_t window_ns_;
};

std::string Number(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%g", v);
  return b;
}

uint64_t ProvenanceNumber(const RecordedRun& rec, const char* key) {
  const auto it = rec.provenance.find(key);
  if (it == rec.provenance.end())
    throw std::runtime_error(rec.file.string() + ": provenance has no \"" + key + "\"");
  try {
    return std::stoull(it->second);
  } catch (const std::exception&) {
    throw std::runtime_error(rec.file.string() + ": provenance \"" + key + "\" = \"" + it->second +
                             "\", expected an unsigned integer");
  }
}

}  // namespace

int PublishMain(const PublishArgs& a, std::ostream& err) {
  if (a.participant_profile != "udp_loopback" && a.participant_profile != "shm") {
    err << "error: --profile " << a.participant_profile
        << ": --publish uses only profiles that stay on this host (udp_loopback, shm)\n";
    return 2;
  }
  RecordedRun rec;
  uint64_t run_id = 0, window_ns = 0;
  try {
    rec = LoadRecordedRun(a.recording);
    run_id = ProvenanceNumber(rec, "run_id");
    window_ns = ProvenanceNumber(rec, "window_ns");
    if (window_ns == 0) throw std::runtime_error(a.recording.string() + ": window_ns is 0");
  } catch (const std::exception& e) {
    err << "error: " << e.what() << "\n";
    return 2;
  }
  const uint64_t first = std::max<uint64_t>(rec.first_window, static_cast<uint64_t>(a.from));
  const uint64_t end =
      a.to < 0 ? rec.end_window : std::min<uint64_t>(rec.end_window, static_cast<uint64_t>(a.to));

  transport::TransportConfig tc;
  tc.domain_id = a.domain_id;
  tc.profiles_xml = a.profiles_xml;
  tc.participant_profile = a.participant_profile;
  std::unique_ptr<transport::Participant> participant;
  std::vector<std::unique_ptr<Channel>> channels;
  std::string skipped;
  try {
    participant = std::make_unique<transport::Participant>(tc, "vorloop replay --publish");
    for (const auto& [topic, type] : rec.types) {
      if (!TopicSelected(a.topics, topic)) continue;
      const auto slash = topic.find('/', 1);
      const std::string name = slash == std::string::npos ? "" : topic.substr(1, slash - 1);
      const bool input = topic == recording::InputTopic(name);
      const bool output = topic == recording::OutputTopic(name);
      if (topic == recording::kRos2JointsTopic)
        channels.push_back(std::make_unique<JointsChannel>(*participant, rec));
      else if (input && type == "vorloop::msg::BrainInput")
        channels.push_back(std::make_unique<EnvelopeChannel<msg::BrainStep, true>>(
            *participant, rec, topic, name, run_id, window_ns));
      else if (input && type == "vorloop::msg::JointCommands")
        channels.push_back(std::make_unique<EnvelopeChannel<msg::BodyStep, true>>(
            *participant, rec, topic, name, run_id, window_ns));
      else if (output && type == "vorloop::msg::BrainOutput")
        channels.push_back(std::make_unique<EnvelopeChannel<msg::BrainStepResult, false>>(
            *participant, rec, topic, name, run_id, window_ns));
      else if (output && type == "vorloop::msg::JointState")
        channels.push_back(std::make_unique<EnvelopeChannel<msg::BodyStepResult, false>>(
            *participant, rec, topic, name, run_id, window_ns));
      else
        skipped += (skipped.empty() ? "" : ", ") + topic + " (" + type + ")";
    }
    if (TopicSelected(a.topics, "/clock"))
      channels.push_back(std::make_unique<ClockChannel>(*participant, window_ns));
  } catch (const std::exception& e) {
    err << "error: --publish: " << e.what() << "\n";
    return 1;
  }
  if (channels.empty()) {
    err << "error: --publish: no recorded topic is selected by --topic (see orchestrator inspect "
        << a.recording.string() << ")\n";
    return 2;
  }
  if (!a.quiet) {
    err << "orchestrator replay --publish: " << a.recording.string() << " windows " << first << ".."
        << end << " on DDS domain " << a.domain_id << " (profile " << a.participant_profile
        << "), partition " << transport::RunPartition(run_id) << ", rate "
        << (a.rate > 0 ? Number(a.rate) : std::string("as fast as possible")) << ":";
    for (const auto& c : channels) err << " " << c->dds_topic;
    err << "\n";
    if (!skipped.empty()) err << "  not published (no DDS type for them): " << skipped << "\n";
  }
  // Volatile topics: a tool that is already listening gets window 0 only once it has matched.
  const auto wait_end = Clock::now() + std::chrono::milliseconds(a.wait_ms);
  const auto any_matched = [&] {
    for (const auto& c : channels)
      if (c->matched() > 0) return true;
    return false;
  };
  while (!any_matched() && Clock::now() < wait_end)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  if (any_matched())  // a tool's other readers are discovered within its next announcements
    std::this_thread::sleep_for(std::chrono::milliseconds(250));
  else if (!a.quiet)
    err << "  no reader matched within " << a.wait_ms << " ms; publishing anyway\n";

  const auto start = Clock::now();
  std::string why;
  for (uint64_t k = first; k < end; ++k) {
    if (a.rate > 0) {
      const double due_ns = static_cast<double>((k - first) * window_ns) / a.rate;
      std::this_thread::sleep_until(start + std::chrono::nanoseconds(static_cast<int64_t>(due_ns)));
    }
    for (const auto& c : channels)
      if (!c->Publish(k, &why)) {
        err << "error: " << a.recording.string() << ": " << c->topic << " window " << k
            << " does not decode: " << why << "\n";
        return 2;
      }
  }
  // Let matched readers have the last samples before the participant goes away.
  for (const auto& c : channels) static_cast<void>(c->WaitAcknowledged(std::chrono::seconds(1)));
  const double seconds = std::chrono::duration<double>(Clock::now() - start).count();
  uint64_t written = 0, refused = 0;
  for (const auto& c : channels) {
    written += c->written;
    refused += c->refused;
  }
  if (!a.quiet) {
    err << "orchestrator replay --publish: " << written << " samples of " << (end - first)
        << " windows in " << seconds << " s";
    if (refused > 0) err << ", " << refused << " refused by DDS";
    err << "\n";
  }
  return 0;
}

}  // namespace vorloop::orchestrator
