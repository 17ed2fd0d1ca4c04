#include "orchestrator/recording/recorder.h"

#include <chrono>
#include <cstring>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "orchestrator/recording/idl_texts.h"
#include "orchestrator/roles.h"
#include "ros2/ros2_msgs.h"
#include "vorloop/version.h"

namespace vorloop::orchestrator::recording {

namespace {

uint64_t WallNs() {
  return static_cast<uint64_t>(std::chrono::duration_cast<std::chrono::nanoseconds>(
                                   std::chrono::system_clock::now().time_since_epoch())
                                   .count());
}

std::string ReadText(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  if (!in) throw std::runtime_error(p.string() + ": cannot read (for the recording's provenance)");
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

constexpr const char* kEventSchema =
    R"js({"type":"object","description":"vorloop event (checkpoint, control: pause, resume, )js"
    R"js(step, stop, swap; run end)",)js"
    R"js("properties":{"event":{"type":"string"},"window":{"type":"integer"}}})js";

/// Adds the lifetime of this object to *total (the recorder's share of the run's wall time).
class BusyTimer {
 public:
  explicit BusyTimer(std::chrono::nanoseconds* total)
      : total_(total), start_(std::chrono::steady_clock::now()) {}
  ~BusyTimer() { *total_ += std::chrono::steady_clock::now() - start_; }
  BusyTimer(const BusyTimer&) = delete;
  BusyTimer& operator=(const BusyTimer&) = delete;

 private:
  std::chrono::nanoseconds* total_;
  std::chrono::steady_clock::time_point start_;
};

}  // namespace

std::string InputTopic(const std::string& participant) { return "/" + participant + "/input"; }
std::string OutputTopic(const std::string& participant) { return "/" + participant + "/output"; }

bool ZeroRunId(std::vector<uint8_t>* cdr) {
  if (cdr->size() < 4) return false;
  // Encapsulation header: 2-byte representation id (big endian), 2 bytes options.
  const unsigned id = (static_cast<unsigned>((*cdr)[0]) << 8) | (*cdr)[1];
  std::size_t at = 0;
  switch (id) {
    case 0x0000:  // CDR_BE  (XCDR1)
    case 0x0001:  // CDR_LE
    case 0x0010:  // CDR2_BE (XCDR2, final)
    case 0x0011:  // CDR2_LE
      at = 4;
      break;
    case 0x0014:  // D_CDR2_BE (XCDR2, appendable: a 4-byte DHEADER first)
    case 0x0015:  // D_CDR2_LE
      at = 8;
      break;
    default:
      return false;
  }
  if (cdr->size() < at + 8) return false;
  std::memset(cdr->data() + at, 0, 8);
  return true;
}

struct Recorder::RosScratch {
  sensor_msgs::msg::JointState msg;
};

Recorder::Recorder(const std::filesystem::path& file, const std::vector<Link*>& links,
                   int64_t window_ns)
    : path_(file),
      window_ns_(window_ns),
      // Chunks of 64 KiB: one is compressed about every 6 windows, in Meanwhile while the
      // servers compute, instead of a trial's worth (4 MiB chunks: each trial end compressed
      // about 1 MB) at the trial end, between two windows (docs/recording.md "The recorder off the
      // critical path": 0.2 s less per 60-trial run, files 5 % larger).
      writer_(file, mcap::WriterOptions{"", "vorloop-mcap (" VL_SOFTWARE_VERSION ")", 64 * 1024,
                                        "zstd", 0}),
      ros_(std::make_unique<RosScratch>()) {
  for (Link* l : links) {
    Port p;
    const KeyValueMap meta{{"participant", l->name()}, {"role", l->role()}};
    p.input_channel =
        writer_.AddChannel(SchemaFor(l->input_type()), InputTopic(l->name()), "cdr", meta);
    p.output_channel =
        writer_.AddChannel(SchemaFor(l->output_type()), OutputTopic(l->name()), "cdr", meta);
    if (dynamic_cast<TypedLink<msg::JointCommands, msg::JointState>*>(l) != nullptr)
      p.ros_channel =
          writer_.AddChannel(SchemaFor(kRos2JointStateType), kRos2JointsTopic, "cdr",
                             {{"participant", l->name()}, {"ros_topic", "/icub/joints"}});
    ports_.push_back(p);
  }
  const uint16_t ev =
      writer_.AddSchema("vorloop.Event", "jsonschema", std::string_view(kEventSchema));
  events_channel_ = writer_.AddChannel(ev, kEventsTopic, "json");
}

Recorder::~Recorder() = default;

uint16_t Recorder::SchemaFor(const std::string& type) {
  for (const auto& [name, id] : schemas_)
    if (name == type) return id;
  uint16_t id = 0;
  if (type.rfind("vorloop::msg::", 0) == 0)
    id = writer_.AddSchema(type, "omgidl", std::string_view(kVorloopMsgsIdl));
  else if (type == kRos2JointStateType)
    id = writer_.AddSchema(type, "omgidl", std::string_view(kRos2JointStateIdl));
  // Other types (test fakes) have no IDL: channels without a schema (schema id 0).
  schemas_.emplace_back(type, id);
  return id;
}

void Recorder::WriteMessage(uint16_t channel, uint64_t window, std::span<const uint8_t> data) {
  writer_.Write(channel, static_cast<uint32_t>(window), window * static_cast<uint64_t>(window_ns_),
                WallNs(), data);
}

void Recorder::AfterStep(uint64_t window, const std::vector<Link*>& links) {
  const BusyTimer timer(&busy_);
  if (closed_) throw std::logic_error(path_.string() + ": recording already closed");
  if (links.size() != ports_.size())
    throw std::logic_error(path_.string() + ": the recording was made for another set of links");
  WritePending();  // normally done in Meanwhile already
  pending_inputs_.resize(links.size());
  for (std::size_t i = 0; i < links.size(); ++i) {
    Link* l = links[i];
    std::string why;
    // clear(): the encoder's resize then zero-fills, so CDR padding bytes are 0 rather than what
    // the buffer held before (Fast CDR skips padding): the bytes depend only on the message.
    std::vector<uint8_t>& in = pending_inputs_[i];
    in.clear();
    if (!l->EncodeInput(&in, &why))
      throw std::runtime_error(path_.string() + ": cannot encode the input of '" + l->name() +
                               "' in window " + std::to_string(window) + ": " + why);
    ZeroRunId(&in);
  }
  pending_window_ = window;
  pending_links_ = &links;
}

void Recorder::Meanwhile() {
  const BusyTimer timer(&busy_);
  WritePending();
}

void Recorder::WritePending() {
  if (pending_links_ == nullptr) return;
  const std::vector<Link*>& links = *pending_links_;
  pending_links_ = nullptr;
  const uint64_t window = pending_window_;
  for (std::size_t i = 0; i < links.size(); ++i) {
    Link* l = links[i];
    std::string why;
    WriteMessage(ports_[i].input_channel, window, pending_inputs_[i]);
    cdr_.clear();
    if (!l->EncodeOutput(&cdr_, &why))
      throw std::runtime_error(path_.string() + ": cannot encode the output of '" + l->name() +
                               "' in window " + std::to_string(window) + ": " + why);
    ZeroRunId(&cdr_);
    WriteMessage(ports_[i].output_channel, window, cdr_);
    if (ports_[i].ros_channel != 0) {
      // The ROS 2 view the body server publishes on /icub/joints, from the same output.
      const auto* body = static_cast<TypedLink<msg::JointCommands, msg::JointState>*>(l);
      const msg::JointState& s = body->output();
      sensor_msgs::msg::JointState& r = ros_->msg;
      r.header().stamp().sec(static_cast<int32_t>(s.sim_time_ns() / 1'000'000'000));
      r.header().stamp().nanosec(static_cast<uint32_t>(s.sim_time_ns() % 1'000'000'000));
      const std::size_t n = s.joints().size();
      r.name().resize(n);
      r.position().resize(n);
      r.velocity().resize(n);
      r.effort().resize(n);
      for (std::size_t j = 0; j < n; ++j) {
        const msg::JointSample& q = s.joints()[j];
        if (r.name()[j] != q.joint()) r.name()[j] = q.joint();
        r.position()[j] = q.position();
        r.velocity()[j] = q.velocity();
        r.effort()[j] = q.effort();
      }
      cdr_.clear();
      if (!tf::EncodeCdr(r, &cdr_, &why))
        throw std::runtime_error(path_.string() + ": cannot encode /icub/joints in window " +
                                 std::to_string(window) + ": " + why);
      WriteMessage(ports_[i].ros_channel, window, cdr_);
    }
  }
}

void Recorder::Event(uint64_t window, std::string_view json) {
  const BusyTimer timer(&busy_);
  WritePending();
  WriteMessage(
      events_channel_, window,
      std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(json.data()), json.size()));
}

void Recorder::AddProvenance(const Provenance& p) {
  KeyValueMap values = p.values;
  values["command_line"] = p.command_line;
  values["experiment_config"] = p.experiment_config.string();
  for (const Provenance::File& f : p.files) values["file:" + f.name] = f.path.string();
  writer_.AddMetadata("provenance", values);
  const uint64_t now = WallNs();
  const auto attach = [&](const std::string& name, const std::filesystem::path& file,
                          const char* media) {
    const std::string text = ReadText(file);
    writer_.AddAttachment(
        0, now, name, media,
        std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(text.data()), text.size()));
  };
  attach("experiment_config.yaml", p.experiment_config, "application/yaml");
  for (const Provenance::File& f : p.files)
    attach(f.name, f.path, f.path.extension() == ".urdf" ? "application/xml" : "application/yaml");
}

void Recorder::Flush() {
  const BusyTimer timer(&busy_);
  WritePending();
  writer_.Flush(false);
}

void Recorder::Close() {
  const BusyTimer timer(&busy_);
  closed_ = true;
  WritePending();
  writer_.Close();
}

uint64_t Recorder::message_count() const { return writer_.message_count(); }
uint64_t Recorder::bytes_written() const { return writer_.bytes_written(); }

}  // namespace vorloop::orchestrator::recording
