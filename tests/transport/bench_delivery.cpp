// bench_delivery: the bare Fast DDS request/reply round trip between two processes on one host,
// for the four ways Fast DDS 2.9 can deliver a sample there, measured in the same run in
// alternating blocks (so that the load of the machine hits all alike), next to the futex floor:
//
//   reliable_shm        RELIABLE, shared-memory transport (what every vorloop step topic uses)
//   reliable_datasharing RELIABLE, data-sharing delivery (the writer's pool mapped by the reader)
//   best_effort_shm     BEST_EFFORT, shared-memory transport
//   best_effort_datasharing BEST_EFFORT, data-sharing delivery
//   best_effort_shm_listener, best_effort_datasharing_listener: the two best-effort ones with the
//                       pong answering from its reader's listener, i.e. in Fast DDS's receive
//                       thread, without the wake-up of a thread waiting in a WaitSet
//
//   bench_delivery [--windows N] [--block B] [--payload D]
//
// Each variant has its own topic pair; a pong process (this binary, --pong) answers every ping
// on the variant's pong topic (WaitSet wake-up, take, write), as bench_barrier's bare ping-pong
// does, or for the _listener variants from on_data_available (take, write). All QoS other than
// reliability and data sharing come from the project's `vl_reliable` profiles
// (configs/dds/vorloop_profiles.xml), the participant from its `shm` profile, with the histories
// bounded (keep-last 16) so that data sharing can preallocate its pool. The message is
// bench_ping.idl's bounded BenchPing with D doubles (default 300). Prints one JSON object; exit
// code 0 once measured, 2 if the bench itself failed. Nobody spins.
#include <fastrtps/types/TypesBase.h>
#include <unistd.h>
#include <fastdds/dds/core/condition/WaitSet.hpp>
#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/DataReaderListener.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/Topic.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>

#include <array>
#include <chrono>
#include <cstdint>
#include <filesystem>
#include <iostream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "bench_ping/bench_pingPubSubTypes.h"
#include "common/transport/child_process.h"
#include "common/transport/histogram.h"
#include "common/transport/transport_config.h"
#include "tests/transport/floor_peer.h"

namespace fdds = eprosima::fastdds::dds;
namespace vt = vorloop::transport;
namespace fs = std::filesystem;
using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;
using ReturnCode_t = eprosima::fastrtps::types::ReturnCode_t;

namespace {

constexpr uint64_t kStopWindow = UINT64_MAX;

struct Variant {
  const char* name;
  bool reliable;
  bool data_sharing;
  bool listener;  // the pong answers from its reader's listener
};
constexpr std::array<Variant, 6> kVariants{
    {{"reliable_shm", true, false, false},
     {"reliable_datasharing", true, true, false},
     {"best_effort_shm", false, false, false},
     {"best_effort_datasharing", false, true, false},
     {"best_effort_shm_listener", false, false, true},
     {"best_effort_datasharing_listener", false, true, true}}};

// The pong side of a _listener variant: takes every ping in Fast DDS's receive thread and writes
// it back at once.
class EchoListener : public fdds::DataReaderListener {
 public:
  void Bind(fdds::DataWriter* writer) { writer_ = writer; }
  void on_data_available(fdds::DataReader* reader) override {
    BenchPing m;
    fdds::SampleInfo info;
    while (reader->take_next_sample(&m, &info) == ReturnCode_t::RETCODE_OK) {
      if (info.valid_data && m.window() != kStopWindow) writer_->write(&m);
    }
  }

 private:
  fdds::DataWriter* writer_{nullptr};
};

// One participant with a writer and a reader per variant: ping → pong on the bench side, the
// reverse on the pong side. Everything is deleted in the destructor, in Fast DDS's order.
class Endpoints {
 public:
  Endpoints(int domain, bool pong) {
    auto* factory = fdds::DomainParticipantFactory::get_instance();
    if (factory->load_XML_profiles_file(VL_DDS_PROFILES_XML) != ReturnCode_t::RETCODE_OK) {
      throw std::runtime_error(std::string("cannot load the DDS profiles ") + VL_DDS_PROFILES_XML);
    }
    participant_ = factory->create_participant_with_profile(domain, "shm");
    if (participant_ == nullptr) throw std::runtime_error("cannot create the participant 'shm'");
    type_.register_type(participant_);
    publisher_ = participant_->create_publisher(fdds::PUBLISHER_QOS_DEFAULT);
    subscriber_ = participant_->create_subscriber(fdds::SUBSCRIBER_QOS_DEFAULT);
    if (publisher_ == nullptr || subscriber_ == nullptr) {
      throw std::runtime_error("cannot create the publisher or subscriber");
    }
    for (size_t i = 0; i < kVariants.size(); ++i) {
      const Variant& v = kVariants[i];
      const std::string ping = std::string("vl_bench_delivery/") + v.name + "/ping";
      const std::string pong_topic = std::string("vl_bench_delivery/") + v.name + "/pong";
      fdds::Topic* out = participant_->create_topic(pong ? pong_topic : ping, type_.get_type_name(),
                                                    fdds::TOPIC_QOS_DEFAULT);
      fdds::Topic* in = participant_->create_topic(pong ? ping : pong_topic, type_.get_type_name(),
                                                   fdds::TOPIC_QOS_DEFAULT);
      if (out == nullptr || in == nullptr) throw std::runtime_error("cannot create the topics");
      topics_.push_back(out);
      topics_.push_back(in);
      fdds::DataWriterQos wq;
      fdds::DataReaderQos rq;
      if (publisher_->get_datawriter_qos_from_profile("vl_reliable", wq) !=
              ReturnCode_t::RETCODE_OK ||
          subscriber_->get_datareader_qos_from_profile("vl_reliable", rq) !=
              ReturnCode_t::RETCODE_OK) {
        throw std::runtime_error("profile 'vl_reliable' not found in " +
                                 std::string(VL_DDS_PROFILES_XML));
      }
      wq.history().kind = fdds::KEEP_LAST_HISTORY_QOS;
      wq.history().depth = 16;
      wq.resource_limits().max_samples = 16;
      wq.resource_limits().max_instances = 1;
      wq.resource_limits().max_samples_per_instance = 16;
      wq.durability().kind = fdds::VOLATILE_DURABILITY_QOS;
      rq.history().kind = fdds::KEEP_LAST_HISTORY_QOS;
      rq.history().depth = 16;
      rq.resource_limits() = wq.resource_limits();
      const auto kind =
          v.reliable ? fdds::RELIABLE_RELIABILITY_QOS : fdds::BEST_EFFORT_RELIABILITY_QOS;
      wq.reliability().kind = kind;
      rq.reliability().kind = kind;
      if (v.data_sharing) {
        wq.data_sharing().on("");
        rq.data_sharing().on("");
      } else {
        wq.data_sharing().off();
        rq.data_sharing().off();
      }
      writers_[i] = publisher_->create_datawriter(out, wq);
      const bool echo = pong && v.listener;
      if (writers_[i] != nullptr) echo_[i].Bind(writers_[i]);
      readers_[i] = echo ? subscriber_->create_datareader(in, rq, &echo_[i],
                                                          fdds::StatusMask::data_available())
                         : subscriber_->create_datareader(in, rq);
      if (writers_[i] == nullptr || readers_[i] == nullptr) {
        throw std::runtime_error(std::string("cannot create the endpoints of variant ") + v.name);
      }
      if (echo) continue;
      readers_[i]->get_statuscondition().set_enabled_statuses(fdds::StatusMask::data_available());
      waitset_.attach_condition(readers_[i]->get_statuscondition());
      attached_[i] = true;
    }
  }
  ~Endpoints() {
    if (participant_ == nullptr) return;
    for (size_t i = 0; i < readers_.size(); ++i) {
      if (readers_[i] != nullptr && attached_[i])
        waitset_.detach_condition(readers_[i]->get_statuscondition());
    }
    // No listener call may run while the readers are deleted.
    for (fdds::DataReader* r : readers_) {
      if (r != nullptr) r->set_listener(nullptr);
    }
    participant_->delete_contained_entities();
    fdds::DomainParticipantFactory::get_instance()->delete_participant(participant_);
  }
  Endpoints(const Endpoints&) = delete;
  Endpoints& operator=(const Endpoints&) = delete;

  bool AllMatched() {
    for (size_t i = 0; i < kVariants.size(); ++i) {
      fdds::PublicationMatchedStatus w;
      fdds::SubscriptionMatchedStatus r;
      writers_[i]->get_publication_matched_status(w);
      readers_[i]->get_subscription_matched_status(r);
      if (w.current_count == 0 || r.current_count == 0) return false;
    }
    return true;
  }
  bool Write(size_t variant, BenchPing& m) { return writers_[variant]->write(&m); }
  /// Takes the next valid sample of `variant` (variant < 0: of any variant, whose index is
  /// returned in *which). False after `timeout` without one.
  bool Take(int variant, BenchPing* m, size_t* which, std::chrono::milliseconds timeout) {
    const auto deadline = Clock::now() + timeout;
    for (;;) {
      for (size_t i = 0; i < kVariants.size(); ++i) {
        if (variant >= 0 && static_cast<size_t>(variant) != i) continue;
        fdds::SampleInfo info;
        while (readers_[i]->take_next_sample(m, &info) == ReturnCode_t::RETCODE_OK) {
          if (!info.valid_data) continue;
          *which = i;
          return true;
        }
      }
      const auto left = deadline - Clock::now();
      if (left <= 0s) return false;
      fdds::ConditionSeq active;
      const auto ns = std::chrono::duration_cast<std::chrono::nanoseconds>(left).count();
      waitset_.wait(active, eprosima::fastrtps::Duration_t(static_cast<int32_t>(ns / 1000000000),
                                                           static_cast<uint32_t>(ns % 1000000000)));
    }
  }

 private:
  fdds::TypeSupport type_{new BenchPingPubSubType()};
  fdds::DomainParticipant* participant_{nullptr};
  fdds::Publisher* publisher_{nullptr};
  fdds::Subscriber* subscriber_{nullptr};
  std::vector<fdds::Topic*> topics_;
  std::array<fdds::DataWriter*, kVariants.size()> writers_{};
  std::array<fdds::DataReader*, kVariants.size()> readers_{};
  std::array<EchoListener, kVariants.size()> echo_;
  std::array<bool, kVariants.size()> attached_{};
  fdds::WaitSet waitset_;
};

int Pong(int domain) {
  Endpoints e(domain, /*pong=*/true);
  BenchPing m;
  size_t which = 0;
  while (e.Take(-1, &m, &which, 30000ms)) {
    if (m.window() == kStopWindow) return 0;
    if (!e.Write(which, m)) return 5;
  }
  return 4;  // idle: the bench went away
}

int Measure(int windows, int block, int payload, const fs::path& self) {
  const int domain = vt::DomainIdFromPid();
  // Before any DDS participant of this process exists (the floor peer is fork()ed).
  vorloop::bench::FloorPeer futex_peer(vorloop::bench::FloorKind::kFutex);
  const fs::path dir =
      fs::temp_directory_path() / ("vl_bench_delivery_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  vt::ChildSpec spec;
  spec.executable = self;
  spec.args = {"--pong", "--domain", std::to_string(domain)};
  spec.stdout_file = dir / "pong.out";
  spec.stderr_file = dir / "pong.err";
  vt::ChildProcess pong(spec);
  Endpoints e(domain, /*pong=*/false);
  const auto t0 = Clock::now();
  while (!e.AllMatched()) {
    if (Clock::now() - t0 > 20s) throw std::runtime_error("the pong did not match within 20 s");
    std::this_thread::sleep_for(5ms);
  }
  BenchPing m, reply;
  m.payload().assign(static_cast<size_t>(payload), 1.0);
  vt::LogHistogram floor;
  std::array<vt::LogHistogram, kVariants.size()> rtt;
  uint64_t k = 0;
  const int warmup = 100;
  for (int done = -warmup; done < windows;) {
    const int n = done < 0 ? warmup : std::min(block, windows - done);
    for (int i = 0; i < n; ++i) {
      const auto s = Clock::now();
      if (!futex_peer.Round()) throw std::runtime_error("floor peer round trip failed");
      if (done >= 0) floor.Record(Clock::now() - s);
    }
    for (size_t v = 0; v < kVariants.size(); ++v) {
      for (int i = 0; i < n; ++i, ++k) {
        m.window(k);
        const auto s = Clock::now();
        if (!e.Write(v, m))
          throw std::runtime_error(std::string("write failed: ") + kVariants[v].name);
        size_t which = 0;
        // A best-effort ping written before the pong's reader has matched our writer is dropped
        // (matching is not symmetric in time): in the warm-up, a ping without a reply within
        // 100 ms is written again. Afterwards a lost sample fails the bench, naming its variant.
        int attempts = 0;
        reply.window(kStopWindow);
        do {
          const bool warm = done < 0 && attempts < 50;
          if (e.Take(static_cast<int>(v), &reply, &which, warm ? 100ms : 5000ms)) continue;
          if (!warm) {
            throw std::runtime_error(std::string("no reply within 5 s for window ") +
                                     std::to_string(k) + " of " + kVariants[v].name);
          }
          ++attempts;
          if (!e.Write(v, m)) {
            throw std::runtime_error(std::string("write failed: ") + kVariants[v].name);
          }
        } while (reply.window() != k);
        if (done >= 0) rtt[v].Record(Clock::now() - s);
      }
    }
    done += n;
  }
  m.window(kStopWindow);
  e.Write(0, m);
  if (!pong.WaitFor(5s)) std::cerr << "bench_delivery: the pong did not stop within 5 s\n";
  fs::remove_all(dir);
  std::string json = "{\"windows\":" + std::to_string(windows) +
                     ",\"payload_doubles\":" + std::to_string(payload) +
                     ",\"floor_futex_rtt\":" + floor.ToJson();
  for (size_t v = 0; v < kVariants.size(); ++v) {
    json += std::string(",\"") + kVariants[v].name + "\":" + rtt[v].ToJson();
  }
  std::cout << json << "}" << std::endl;
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    std::vector<std::string> args(argv + 1, argv + argc);
    int windows = 3000, block = 250, payload = 300, domain = -1;
    bool pong = false;
    for (size_t i = 0; i < args.size(); ++i) {
      const auto value = [&]() -> int {
        if (i + 1 >= args.size()) throw std::invalid_argument(args[i] + " needs a value");
        return std::stoi(args[++i]);
      };
      if (args[i] == "--pong") {
        pong = true;
      } else if (args[i] == "--domain") {
        domain = value();
      } else if (args[i] == "--windows") {
        windows = value();
      } else if (args[i] == "--block") {
        block = value();
      } else if (args[i] == "--payload") {
        payload = value();
      } else {
        throw std::invalid_argument("unknown argument '" + args[i] +
                                    "' (expected --windows N, --block B, --payload D)");
      }
    }
    if (windows < 1 || block < 1 || payload < 0 || payload > 512) {
      throw std::invalid_argument("--windows and --block must be >= 1, --payload 0..512");
    }
    if (pong) return Pong(domain);
    return Measure(windows, block, payload, fs::read_symlink("/proc/self/exe"));
  } catch (const std::exception& e) {
    std::cerr << "bench_delivery: " << e.what() << std::endl;
    return 2;
  }
}
