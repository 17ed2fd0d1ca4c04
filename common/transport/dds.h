// RAII over Fast DDS 2.9: one participant per process, typed writers and readers, QoS from XML.
//
// Every entity is null-checked at creation: a null entity throws DdsError naming the entity, the
// topic and the QoS profile, after Log::Flush(): Fast DDS logs from its own thread, so without the
// flush its reason (e.g. which QoS is inconsistent) would be printed after ours or not at all when
// the process exits. Destructors delete the contained entities.
//
// Threads: a Participant and the readers/writers made from it belong to one thread (the thread that
// runs the server loop or the barrier). Readers are waited on with WaitSets in the owning thread.
// The one listener is the step server's (step_server.h, "Threads"): it answers step requests in
// Fast DDS's receive thread, under the server's own mutex.
#pragma once

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <set>
#include <stdexcept>
#include <string>
#include <string_view>

#include <fastdds/rtps/common/Time_t.h>
#include <fastrtps/types/TypesBase.h>
#include <fastdds/dds/core/condition/StatusCondition.hpp>
#include <fastdds/dds/core/condition/WaitSet.hpp>
#include <fastdds/dds/core/status/StatusMask.hpp>
#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/Topic.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>

#include "common/transport/msg_traits.h"

namespace vorloop::transport {

namespace dds = eprosima::fastdds::dds;
using Duration = eprosima::fastrtps::Duration_t;
using ReturnCode = eprosima::fastrtps::types::ReturnCode_t;

/// Any failure to set up DDS (bad profile, inconsistent QoS, null entity). what() is complete.
class DdsError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Where and how a process joins the DDS domain.
struct TransportConfig {
  int domain_id{0};  // 0..232 (higher ids overflow the RTPS port formula; ROS 2 advises <= 101)
  std::filesystem::path profiles_xml;  // Fast DDS XML profiles (configs/dds/vorloop_profiles.xml)
  std::string participant_profile{"shm"};  // <participant profile_name=...> in profiles_xml
  std::string writer_profile{"vl_reliable"};
  std::string reader_profile{"vl_reliable"};
  // The participant's own readers of the step topics (vl/<server>/input in a server,
  // vl/<server>/output in the orchestrator). "" = "vl_step.<participant_profile>" if profiles_xml
  // defines that data_reader profile, else reader_profile (see Participant::StepReaderProfile).
  std::string step_reader_profile;
  std::string latched_writer_profile{"vl_latched"};  // for ServerHello (late joiners get it)
  std::string latched_reader_profile{"vl_latched"};
  std::string state_writer_profile{"vl_state"};  // vl/<server>/state_* (saved state, chunked)
  std::string state_reader_profile{"vl_state"};
  // DDS-Security (common/transport/security.h): "" = off; else the directory made by
  // scripts/make_security.sh and the participant's identity in it ("orchestrator", "brain", ...).
  std::filesystem::path security_dir;
  std::string security_identity;
  // Topics for outside tools (rt/icub/joints, rt/clock): writes never block the loop.
  std::string observer_writer_profile{"vl_observer"};
  /// How long a silent peer still counts as present (0 = the profiles' leases). If set, it
  /// replaces the participant lease (discovery) and every writer's liveliness lease, and every
  /// reader accepts any writer lease: a process that is frozen (SIGSTOP, swapped out, a debugger)
  /// for less than this is not declared gone by its peers. The orchestrator sets it from
  /// barrier_timeout_ms, in its own participant and in its servers' (--peer-lease-ms).
  std::chrono::milliseconds peer_lease{0};
};

/// The DDS partition of run `run_id`: "vorloop.run.<run_id>" (decimal). Every lockstep endpoint of
/// the run (vl/... topics) is in it; tools that want to watch those topics join it
/// (docs/interop.md).
std::string RunPartition(uint64_t run_id);

/// Converts a DDS duration to nanoseconds and back (saturating at DDS's "infinite").
Duration ToDdsDuration(std::chrono::nanoseconds d);

/// The DDS type name that a message type registers (e.g. "vorloop::msg::StepRequest").
template <class Msg>
std::string DdsTypeName() {
  typename MsgTraits<Msg>::PubSubType t;
  return t.getName();
}

template <class Msg>
class Writer;
template <class Msg>
class Reader;

/// One DomainParticipant with one Publisher and one Subscriber. Topics and types are created on
/// first use and shared by all writers/readers of the participant. Writers and readers must be
/// destroyed before their Participant.
class Participant {
 public:
  /// Loads cfg.profiles_xml, creates the participant from cfg.participant_profile on
  /// cfg.domain_id. `name` is announced in discovery (shows up in tools and recordings).
  Participant(const TransportConfig& cfg, std::string_view name);
  ~Participant();
  Participant(const Participant&) = delete;
  Participant& operator=(const Participant&) = delete;

  /// Typed writer/reader on `topic` with a <data_writer>/<data_reader> profile of the XML file
  /// (an empty profile name selects cfg.writer_profile / cfg.reader_profile), in DDS partition
  /// `partition` (empty = the default partition, where ROS 2 and other tools look).
  /// The lockstep endpoints (vl/...) live in the run's partition, RunPartition(run_id): only
  /// endpoints of the same run match them, so a reader of another run or an outside tool can
  /// neither receive their samples nor apply back-pressure to their reliable writers.
  template <class Msg>
  std::unique_ptr<Writer<Msg>> MakeWriter(std::string_view topic, std::string_view profile = {},
                                          std::string_view partition = {}) {
    dds::Topic* t = GetTopic(topic, TypeSupportFor<Msg>());
    return std::unique_ptr<Writer<Msg>>(new Writer<Msg>(this, CreateWriter(t, profile, partition)));
  }
  template <class Msg>
  std::unique_ptr<Reader<Msg>> MakeReader(std::string_view topic, std::string_view profile = {},
                                          std::string_view partition = {}) {
    dds::Topic* t = GetTopic(topic, TypeSupportFor<Msg>());
    return std::unique_ptr<Reader<Msg>>(new Reader<Msg>(this, CreateReader(t, profile, partition)));
  }

  /// The data_reader profile of this participant's step-topic readers: cfg.step_reader_profile,
  /// or if that is empty "vl_step.<participant_profile>" when the XML defines it (the `shm`
  /// profile's is best effort: configs/dds/vorloop_profiles.xml), else cfg.reader_profile.
  /// Resolved once, in the constructor. Writers of those topics always use cfg.writer_profile.
  const std::string& StepReaderProfile() const { return step_reader_profile_; }

  const TransportConfig& config() const { return cfg_; }
  dds::DomainParticipant* raw() { return participant_; }

 private:
  template <class Msg>
  friend class Writer;
  template <class Msg>
  friend class Reader;

  // Our endpoints announce neither the TypeObject nor the TypeInformation: matching is by type
  // name (as with ROS 2's rmw_fastrtps). Two Fast DDS 2.9 defects, both reproduced here:
  //  - with the TypeObject in discovery data, Fast DDS builds a DynamicType for every discovered
  //    endpoint in its receive thread (PDP::check_and_notify_type_discovery) while our thread
  //    registers types in the same unsynchronized TypeObjectFactory: a server segfaulted in
  //    TypeIdentifier::_d() (gdb backtrace, two servers on UDP);
  //  - with TypeInformation, the orchestrator's vl/body/output reader never matched the body's
  //    writer of the same type in bench_barrier (20 s; other topics matched), presumably because
  //    the type hashes depend on what else each process registered.
  // The TypeObjects are still generated (-typeobject) and registered locally. A recorder records
  // the serialized CDR bytes of each sample with its topic and type name, which needs neither.
  template <class Msg>
  static dds::TypeSupport TypeSupportFor() {
    dds::TypeSupport ts(new typename MsgTraits<Msg>::PubSubType());
    ts->auto_fill_type_object(false);
    ts->auto_fill_type_information(false);
    return ts;
  }
  dds::Topic* GetTopic(std::string_view topic, dds::TypeSupport type);
  dds::DataWriter* CreateWriter(dds::Topic* topic, std::string_view profile,
                                std::string_view partition);
  dds::DataReader* CreateReader(dds::Topic* topic, std::string_view profile,
                                std::string_view partition);
  // One Publisher and one Subscriber per partition ("" = default), created on first use.
  dds::Publisher* PublisherFor(std::string_view partition);
  dds::Subscriber* SubscriberFor(std::string_view partition);
  void DeleteWriter(dds::DataWriter* w);
  void DeleteReader(dds::DataReader* r);

  TransportConfig cfg_;
  std::string step_reader_profile_;  // see StepReaderProfile()
  dds::DomainParticipant* participant_{nullptr};
  std::map<std::string, dds::Publisher*, std::less<>> publishers_;
  std::map<std::string, dds::Subscriber*, std::less<>> subscribers_;
  std::map<std::string, dds::Topic*, std::less<>> topics_;
  std::set<std::string, std::less<>> types_;
};

/// Typed DataWriter. Write() does not throw and does not allocate beyond what Fast DDS does.
template <class Msg>
class Writer {
 public:
  ~Writer() { owner_->DeleteWriter(writer_); }
  Writer(const Writer&) = delete;
  Writer& operator=(const Writer&) = delete;

  /// Publishes one sample. False if DDS refused it (e.g. a reliable history that stayed full for
  /// max_blocking_time); the caller reports that as a transport failure.
  bool Write(const Msg& m) { return writer_->write(const_cast<Msg*>(&m)); }
  /// Number of readers currently matched (discovery state; cheap, takes a Fast DDS mutex).
  int matched_readers() const {
    dds::PublicationMatchedStatus s;
    writer_->get_publication_matched_status(s);
    return s.current_count;
  }
  /// Waits until every sample written so far is acknowledged by all matched readers.
  bool WaitAcknowledged(std::chrono::nanoseconds timeout) {
    return writer_->wait_for_acknowledgments(ToDdsDuration(timeout)) == ReturnOk();
  }
  /// Triggers on publication_matched (enabled by default) for WaitSets.
  dds::StatusCondition& condition() { return writer_->get_statuscondition(); }
  dds::DataWriter* raw() { return writer_; }

 private:
  friend class Participant;
  static ReturnCode ReturnOk() { return ReturnCode::RETCODE_OK; }
  Writer(Participant* owner, dds::DataWriter* w) : owner_(owner), writer_(w) {
    writer_->get_statuscondition().set_enabled_statuses(dds::StatusMask::publication_matched());
  }
  Participant* owner_;
  dds::DataWriter* writer_;
};

/// Typed DataReader (with a private WaitSet for WaitTake). Samples are taken (removed) one at a
/// time; DDS notifications without data (dispose/unregister) are skipped.
template <class Msg>
class Reader {
 public:
  ~Reader() {
    if (waitset_) waitset_->detach_condition(reader_->get_statuscondition());
    owner_->DeleteReader(reader_);
  }
  Reader(const Reader&) = delete;
  Reader& operator=(const Reader&) = delete;

  /// Takes the next sample if there is one (non-blocking). Hot path: no throw, no lock of ours.
  bool Take(Msg* out) {
    dds::SampleInfo info;
    while (reader_->take_next_sample(out, &info) == ReturnCode::RETCODE_OK) {
      if (info.valid_data) return true;
    }
    return false;
  }
  /// Takes the next sample, waiting up to `timeout` for one. False on timeout.
  bool WaitTake(Msg* out, std::chrono::nanoseconds timeout) {
    if (!waitset_) {  // created on first use: readers waited on elsewhere never attach it
      waitset_ = std::make_unique<dds::WaitSet>();
      waitset_->attach_condition(reader_->get_statuscondition());
    }
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    for (;;) {
      if (Take(out)) return true;
      const auto left = deadline - std::chrono::steady_clock::now();
      if (left <= std::chrono::nanoseconds::zero()) return false;
      dds::ConditionSeq active;
      waitset_->wait(active, ToDdsDuration(left));
      ClearDiscoveryStatus();  // else a matched/liveliness change keeps the WaitSet awake
    }
  }
  /// Number of writers currently matched, and how many of them are alive (liveliness QoS).
  /// Reading these statuses also clears their "changed" flags in the StatusCondition.
  int matched_writers() const {
    dds::SubscriptionMatchedStatus s;
    reader_->get_subscription_matched_status(s);
    return s.current_count;
  }
  int alive_writers() const {
    dds::LivelinessChangedStatus s;
    reader_->get_liveliness_changed_status(s);
    return s.alive_count;
  }
  /// Triggers on data_available, subscription_matched and liveliness_changed (unless WakeOn()
  /// chose otherwise), for callers that wait on several readers in one WaitSet. After a wake-up,
  /// drain with Take() until false and read matched_writers()/alive_writers(), or the condition
  /// stays triggered.
  dds::StatusCondition& condition() { return reader_->get_statuscondition(); }
  dds::DataReader* raw() { return reader_; }
  /// Chooses what wakes a WaitSet that waits on condition(): data, discovery changes, or both.
  /// Called with the same mask it is cheap; the owner thread uses it to avoid wake-ups for
  /// samples it does not need yet.
  void WakeOn(bool data, bool discovery) {
    dds::StatusMask m = dds::StatusMask::none();
    if (data) m << dds::StatusMask::data_available();
    if (discovery)
      m << dds::StatusMask::subscription_matched() << dds::StatusMask::liveliness_changed();
    reader_->get_statuscondition().set_enabled_statuses(m);
  }
  void ClearDiscoveryStatus() {
    static_cast<void>(matched_writers());
    static_cast<void>(alive_writers());
  }

 private:
  friend class Participant;
  Reader(Participant* owner, dds::DataReader* r) : owner_(owner), reader_(r) { WakeOn(true, true); }
  Participant* owner_;
  dds::DataReader* reader_;
  std::unique_ptr<dds::WaitSet> waitset_;
};

}  // namespace vorloop::transport
