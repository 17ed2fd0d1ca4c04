// The run's recording: DIR/recording.mcap (docs/recording.md). Every window the participants
// stepped, the Recorder writes each link's input (the step request and input that
// went to the participant) and output (its reply) as CDR, plus the ROS 2 JointState view of the
// body's output; checkpoints become events. Provenance (configs, URDF, seeds, plugin hashes,
// versions, command line) goes into metadata records and attachments at the start.
//
// Channels (one per topic; schema = the IDL text of idl/, encoding "omgidl", messages "cdr"):
//   /<participant>/input    the link's input type, e.g. vorloop::msg::BrainInput
//   /<participant>/output   the link's output type, e.g. vorloop::msg::JointState
//   /icub/joints            sensor_msgs::msg::JointState (body participants only)
//   /vorloop/events         control events as JSON (schema encoding "jsonschema")
// log time = simulated time of the window (k * window_ns), publish time = wall time (ns since the
// epoch), sequence = k.
//
// The recorded CDR is what Link::EncodeInput/EncodeOutput produce - the payload the DDS envelope
// carries - with one field normalised: run_id is written as 0 (it is random per run and never
// enters the simulation), so a recording depends only on the config and the seed, not on the
// launcher or the run (the run's run_id is in the "run" metadata record).
//
// Threads: the loop thread only. Errors (I/O, encoding) throw std::runtime_error naming the file;
// the run then ends "aborted".
#pragma once

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "common/mcap/mcap.h"
#include "orchestrator/participants.h"

namespace vorloop::orchestrator::recording {

inline constexpr const char* kRecordingFile = "recording.mcap";
inline constexpr const char* kEventsTopic = "/vorloop/events";
inline constexpr const char* kRos2JointsTopic = "/icub/joints";
inline constexpr const char* kRos2JointStateType = "sensor_msgs::msg::JointState";

std::string InputTopic(const std::string& participant);
std::string OutputTopic(const std::string& participant);

/// Sets the leading run_id (uint64) of a vorloop::msg payload to 0 in place. Knows the
/// encapsulations XCDR1 (CDR_LE/BE) and XCDR2 (CDR2, D_CDR2 with its DHEADER); leaves other or too
/// short payloads unchanged and returns false for them.
bool ZeroRunId(std::vector<uint8_t>* cdr);

using mcap::KeyValueMap;

/// What the recording says about where it came from (metadata "provenance", attachments).
struct Provenance {
  std::string command_line;
  std::filesystem::path experiment_config;  // its text becomes an attachment
  struct File {
    std::string name;  // attachment name, e.g. "participants/brain/config.yaml"
    std::filesystem::path path;
  };
  std::vector<File> files;  // participant configs, URDF
  KeyValueMap values;       // seed, trials, plugin SHA-256s, versions, git revision, run_id...
};
class Recorder final : public StepTap {
 public:
  /// Creates `file` and one channel per link port (and /icub/joints for body links).
  Recorder(const std::filesystem::path& file, const std::vector<Link*>& links, int64_t window_ns);
  ~Recorder() override;

  void AddProvenance(const Provenance& p);
  /// StepTap: records window `window`'s inputs and outputs (plus /icub/joints). Only the inputs
  /// are encoded here, on the loop's critical path (the transfer functions overwrite them next);
  /// the outputs are encoded and everything is written in Meanwhile(), while the servers compute
  /// the next window, or by the next Event, Flush or Close, whichever comes first. The file's
  /// records are the same, in the same order.
  void AfterStep(uint64_t window, const std::vector<Link*>& links) override;
  /// StepTap: writes the window that AfterStep saw.
  void Meanwhile() override;
  /// An event on /vorloop/events at window `window` (JSON object text), after the messages of
  /// every window recorded so far.
  void Event(uint64_t window, std::string_view json);
  /// Writes the open chunk to the file (no fsync): called at every trial end.
  void Flush();
  /// Finishes the file (summary, footer), with the last window AfterStep saw. Further calls are
  /// errors.
  void Close();

  const std::filesystem::path& path() const { return path_; }
  uint64_t message_count() const;
  uint64_t bytes_written() const;
  /// Wall time spent in the recorder so far (encoding, writing, compressing, flushing).
  std::chrono::nanoseconds busy() const { return busy_; }

 private:
  struct Port {
    uint16_t input_channel{0}, output_channel{0}, ros_channel{0};  // 0 = none
  };
  uint16_t SchemaFor(const std::string& type);
  void WriteMessage(uint16_t channel, uint64_t window, std::span<const uint8_t> data);
  /// Writes the window AfterStep left pending (its inputs encoded, its outputs still in the
  /// links), if any.
  void WritePending();

  std::filesystem::path path_;
  int64_t window_ns_;
  mcap::Writer writer_;
  std::vector<std::pair<std::string, uint16_t>> schemas_;
  std::vector<Port> ports_;  // per link, in LinkSet order
  uint16_t events_channel_{0};
  std::vector<uint8_t> cdr_;  // reused: no allocation per window in steady state
  // The window AfterStep saw and has not written yet (pending_links_ null: none): its links and
  // their encoded inputs (per link, reused).
  uint64_t pending_window_{0};
  const std::vector<Link*>* pending_links_{nullptr};
  std::vector<std::vector<uint8_t>> pending_inputs_;
  struct RosScratch;
  std::unique_ptr<RosScratch> ros_;
  bool closed_{false};
  std::chrono::nanoseconds busy_{0};
};

}  // namespace vorloop::orchestrator::recording
