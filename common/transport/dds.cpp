#include "common/transport/dds.h"

#include "common/transport/security.h"

#include <limits>
#include <mutex>

#include <fastrtps/xmlparser/XMLProfileManager.h>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/log/Log.hpp>

namespace vorloop::transport {
namespace {

[[noreturn]] void Fail(const std::string& message) {
  dds::Log::Flush();  // Fast DDS logs asynchronously: print its reason before ours
  throw DdsError(message);
}

// Fast DDS 2.9.1's DomainParticipantFactory is a static shared instance whose destructor, run at
// the process's exit, sleeps 100 ms before stopping Fast DDS's log thread
// (DomainParticipantFactory.cpp: `sleep_for(milliseconds(100))`), long after every participant of
// ours was deleted: every vorloop process spent about 100 ms at exit (strace: the orchestrator's
// 100 ms clock_nanosleep right before exit_group, a 100 ms gap in each server), and the
// orchestrator waits for its local servers' exits. One
// reference that is never released keeps that destructor from running. What it would still do
// is free Fast DDS's type factories and stop the log thread, which Fast DDS's own log resources
// also do at exit; our participants are deleted by ~Participant either way.
void KeepTheFactoryUntilExit() {
  static const auto* const keep = new std::shared_ptr<dds::DomainParticipantFactory>(
      dds::DomainParticipantFactory::get_shared_instance());
  static_cast<void>(keep);
}

// The XML file is parsed once per process; later loads of the same file are no-ops (loading it
// again makes Fast DDS log an error for every profile already defined). Participants may be
// created in several threads (e.g. a test's in-process server), hence the lock.
void LoadProfiles(const std::filesystem::path& xml) {
  static std::mutex mutex;
  static std::set<std::string> loaded;
  const std::lock_guard<std::mutex> lock(mutex);
  const std::string key = std::filesystem::absolute(xml).lexically_normal().string();
  if (loaded.count(key) != 0) return;
  if (!std::filesystem::exists(xml)) {
    Fail("DDS profiles file '" + xml.string() + "' does not exist");
  }
  auto* factory = dds::DomainParticipantFactory::get_instance();
  if (factory->load_XML_profiles_file(key) != ReturnCode::RETCODE_OK) {
    Fail("DDS profiles file '" + xml.string() +
         "' could not be parsed as Fast DDS 2.9 XML profiles (see the Fast DDS error above)");
  }
  loaded.insert(key);
  // Intraprocess delivery off, whatever the XML says: a lobby server's two participants (lobby and
  // run) deadlocked in Fast DDS 2.9 when both matched endpoints at once (the orchestrator has two
  // as well, run and control). Each participant's discovery
  // delivered its announcements straight into the other's listener while holding its own PDP
  // mutex, and the listener needs the other's PDP mutex. Caught with backtraces in a loop of
  // ASan runs of Attach.Refusals... (docs/transport.md, "A deadlock of two participants in one
  // process"). The samples then go through the SHM or UDP transport, as between processes.
  eprosima::fastrtps::LibrarySettingsAttributes library =
      eprosima::fastrtps::xmlparser::XMLProfileManager::library_settings();
  library.intraprocess_delivery = eprosima::fastrtps::INTRAPROCESS_OFF;
  eprosima::fastrtps::xmlparser::XMLProfileManager::library_settings(library);
}

}  // namespace

std::string RunPartition(uint64_t run_id) { return "vorloop.run." + std::to_string(run_id); }

Duration ToDdsDuration(std::chrono::nanoseconds d) {
  if (d <= std::chrono::nanoseconds::zero()) return Duration(0, 0);
  const int64_t ns = d.count();
  const int64_t sec = ns / 1'000'000'000;
  if (sec >= std::numeric_limits<int32_t>::max()) return eprosima::fastrtps::c_TimeInfinite;
  return Duration(static_cast<int32_t>(sec), static_cast<uint32_t>(ns % 1'000'000'000));
}

Participant::Participant(const TransportConfig& cfg, std::string_view name) : cfg_(cfg) {
  if (cfg.domain_id < 0 || cfg.domain_id > 232) {
    Fail("DDS domain id " + std::to_string(cfg.domain_id) +
         " is out of range [0, 232] (higher ids overflow the RTPS port numbers)");
  }
  KeepTheFactoryUntilExit();
  LoadProfiles(cfg.profiles_xml);
  auto* factory = dds::DomainParticipantFactory::get_instance();
  dds::DomainParticipantQos qos;
  if (factory->get_participant_qos_from_profile(cfg.participant_profile, qos) !=
      ReturnCode::RETCODE_OK) {
    Fail("DDS participant profile '" + cfg.participant_profile + "' is not defined in '" +
         cfg.profiles_xml.string() + "' (expected e.g. 'shm' or 'udp_loopback')");
  }
  qos.name(std::string(name));
  if (!cfg.security_dir.empty()) ApplySecurity(cfg.security_dir, cfg.security_identity, &qos);
  if (cfg.peer_lease.count() > 0) {
    auto& discovery = qos.wire_protocol().builtin.discovery_config;
    discovery.leaseDuration = ToDdsDuration(cfg.peer_lease);
    // Announce at least 4 times per lease, but not more often than the profile does.
    const Duration quarter = ToDdsDuration(cfg.peer_lease / 4);
    if (quarter < discovery.leaseDuration_announcementperiod)
      discovery.leaseDuration_announcementperiod = quarter;
  }
  participant_ = factory->create_participant(static_cast<dds::DomainId_t>(cfg.domain_id), qos);
  if (participant_ == nullptr) {
    Fail("could not create DDS participant '" + std::string(name) + "' on domain " +
         std::to_string(cfg.domain_id) + " with profile '" + cfg.participant_profile + "'" +
         (cfg.security_dir.empty()
              ? std::string()
              : " and DDS-Security identity '" + cfg.security_identity + "' of '" +
                    cfg.security_dir.string() +
                    "' (Fast DDS refuses a governance or permissions file whose signature, "
                    "subject or validity does not match; see its log above)"));
  }
  step_reader_profile_ = cfg.step_reader_profile;
  if (step_reader_profile_.empty()) {
    // Fast DDS answers "is this profile defined?" only through a Subscriber (or Publisher).
    const std::string own = "vl_step." + cfg.participant_profile;
    dds::DataReaderQos probe;
    dds::Subscriber* sub = participant_->create_subscriber(dds::SUBSCRIBER_QOS_DEFAULT);
    const bool defined = sub != nullptr &&
                         sub->get_datareader_qos_from_profile(own, probe) == ReturnCode::RETCODE_OK;
    if (sub != nullptr) participant_->delete_subscriber(sub);
    step_reader_profile_ = defined ? own : cfg.reader_profile;
  }
}

Participant::~Participant() {
  participant_->delete_contained_entities();
  dds::DomainParticipantFactory::get_instance()->delete_participant(participant_);
}

dds::Topic* Participant::GetTopic(std::string_view topic, dds::TypeSupport type) {
  const auto it = topics_.find(topic);
  if (it != topics_.end()) {
    if (it->second->get_type_name() != type.get_type_name()) {
      Fail("DDS topic '" + std::string(topic) + "' already has type '" +
           it->second->get_type_name() + "', not '" + type.get_type_name() + "'");
    }
    return it->second;
  }
  const std::string type_name = type.get_type_name();
  if (types_.count(type_name) == 0) {
    if (type.register_type(participant_) != ReturnCode::RETCODE_OK) {
      Fail("could not register DDS type '" + type_name + "'");
    }
    types_.insert(type_name);
  }
  dds::Topic* t = participant_->create_topic(std::string(topic), type_name, dds::TOPIC_QOS_DEFAULT);
  if (t == nullptr) Fail("could not create DDS topic '" + std::string(topic) + "'");
  topics_.emplace(std::string(topic), t);
  return t;
}

dds::Publisher* Participant::PublisherFor(std::string_view partition) {
  const auto it = publishers_.find(partition);
  if (it != publishers_.end()) return it->second;
  dds::PublisherQos qos = dds::PUBLISHER_QOS_DEFAULT;
  if (!partition.empty()) qos.partition().push_back(std::string(partition).c_str());
  dds::Publisher* pub = participant_->create_publisher(qos);
  if (pub == nullptr) {
    Fail("could not create a DDS publisher in partition '" + std::string(partition) +
         "' of participant '" + participant_->get_qos().name().to_string() + "'");
  }
  publishers_.emplace(std::string(partition), pub);
  return pub;
}

dds::Subscriber* Participant::SubscriberFor(std::string_view partition) {
  const auto it = subscribers_.find(partition);
  if (it != subscribers_.end()) return it->second;
  dds::SubscriberQos qos = dds::SUBSCRIBER_QOS_DEFAULT;
  if (!partition.empty()) qos.partition().push_back(std::string(partition).c_str());
  dds::Subscriber* sub = participant_->create_subscriber(qos);
  if (sub == nullptr) {
    Fail("could not create a DDS subscriber in partition '" + std::string(partition) +
         "' of participant '" + participant_->get_qos().name().to_string() + "'");
  }
  subscribers_.emplace(std::string(partition), sub);
  return sub;
}

dds::DataWriter* Participant::CreateWriter(dds::Topic* topic, std::string_view profile,
                                           std::string_view partition) {
  const std::string p(profile.empty() ? cfg_.writer_profile : profile);
  dds::Publisher* publisher = PublisherFor(partition);
  dds::DataWriterQos qos;
  if (publisher->get_datawriter_qos_from_profile(p, qos) != ReturnCode::RETCODE_OK) {
    Fail("DDS data_writer profile '" + p + "' (topic '" + topic->get_name() +
         "') is not defined in '" + cfg_.profiles_xml.string() + "'");
  }
  if (cfg_.peer_lease.count() > 0) {
    qos.liveliness().lease_duration = ToDdsDuration(cfg_.peer_lease);
    const Duration quarter = ToDdsDuration(cfg_.peer_lease / 4);
    if (quarter < qos.liveliness().announcement_period)
      qos.liveliness().announcement_period = quarter;
  }
  dds::DataWriter* w = publisher->create_datawriter(topic, qos);
  if (w == nullptr) {
    Fail("could not create DDS writer on topic '" + topic->get_name() + "' with profile '" + p +
         "' (inconsistent QoS? see the Fast DDS error above)");
  }
  return w;
}

dds::DataReader* Participant::CreateReader(dds::Topic* topic, std::string_view profile,
                                           std::string_view partition) {
  const std::string p(profile.empty() ? cfg_.reader_profile : profile);
  dds::Subscriber* subscriber = SubscriberFor(partition);
  dds::DataReaderQos qos;
  if (subscriber->get_datareader_qos_from_profile(p, qos) != ReturnCode::RETCODE_OK) {
    Fail("DDS data_reader profile '" + p + "' (topic '" + topic->get_name() +
         "') is not defined in '" + cfg_.profiles_xml.string() + "'");
  }
  // A reader requests no lease (any offered lease is compatible); it still notices a writer that
  // stays silent for the writer's own lease.
  if (cfg_.peer_lease.count() > 0)
    qos.liveliness().lease_duration = eprosima::fastrtps::c_TimeInfinite;
  dds::DataReader* r = subscriber->create_datareader(topic, qos);
  if (r == nullptr) {
    Fail("could not create DDS reader on topic '" + topic->get_name() + "' with profile '" + p +
         "' (inconsistent QoS? see the Fast DDS error above)");
  }
  return r;
}

void Participant::DeleteWriter(dds::DataWriter* w) {
  const_cast<dds::Publisher*>(w->get_publisher())->delete_datawriter(w);
}
void Participant::DeleteReader(dds::DataReader* r) {
  const_cast<dds::Subscriber*>(r->get_subscriber())->delete_datareader(r);
}

}  // namespace vorloop::transport
