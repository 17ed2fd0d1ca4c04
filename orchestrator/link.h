// A participant as the loop sees it: a Link carries window k's input to one participant and its
// output back, whatever the participant is (a child process over DDS, an engine in this process,
// later a server on another host or a recording). The loop holds a list of links (LinkSet) and
// steps them all; it does not know how many there are or what they simulate.
//
// Ports: a link publishes one output message type (what the participant produced in window k)
// and reads one input message type (what it simulates window k+1 with). Transfer functions bind
// to them by IDL type name (orchestrator/tf_chain.h): an input port reads a link's output as CDR,
// an output port's message is merged into a link's input (e.g. DeviceRates become one device of
// the brain's BrainInput, JointCommands are appended to the body's commands).
//
// State: SaveState/LoadState carry the participant's complete state between two windows as
// opaque bytes (common/state/state_io.h), over the step protocol for DDS links, so checkpoints
// work the same for every launcher.
//
// Threads: the orchestrator's loop thread only.
#pragma once

#include <chrono>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

namespace vorloop::transport {
class ChildProcess;
class ServerLink;
}  // namespace vorloop::transport

namespace vorloop::orchestrator {

class Link {
 public:
  virtual ~Link() = default;
  Link(const Link&) = delete;
  Link& operator=(const Link&) = delete;

  const std::string& name() const { return name_; }
  const std::string& role() const { return role_; }

  // --- ports -----------------------------------------------------------------------------------
  /// IDL type name of the participant's output (e.g. "vorloop::msg::JointState").
  virtual const char* output_type() const = 0;
  /// IDL type name of the participant's input message (e.g. "vorloop::msg::JointCommands").
  virtual const char* input_type() const = 0;
  /// Whether TF outputs of IDL type `type` can be merged into this link's input.
  virtual bool Accepts(const std::string& type) const = 0;
  /// The last output as CDR bytes (reuses the vector's capacity). False with *why on failure.
  virtual bool EncodeOutput(std::vector<uint8_t>* cdr, std::string* why) const = 0;
  /// Starts assembling the next input: clears what the TFs write (commands, device rates).
  virtual void ClearInput() = 0;
  /// Merges one TF output of IDL type `type` into the next input. False with *why if malformed.
  virtual bool MergeInput(const std::string& type, std::span<const uint8_t> cdr,
                          std::string* why) = 0;
  /// Ends assembling the next input (drops what was not written again this window).
  virtual void FinishInput() = 0;
  /// The next input as CDR (the orchestrator's checkpoint keeps it) and back.
  virtual bool EncodeInput(std::vector<uint8_t>* cdr, std::string* why) const = 0;
  virtual bool DecodeInput(std::span<const uint8_t> cdr, std::string* why) = 0;

  // --- stepping --------------------------------------------------------------------------------
  /// A DDS link: its server is stepped by the LinkSet's barrier (nullptr for local links).
  virtual transport::ServerLink* server_link() { return nullptr; }
  /// A local link simulates window `window` now, in the caller's thread. False with *detail.
  virtual bool StepLocal(uint64_t window, uint64_t duration_ns, std::string* detail) = 0;
  /// Compute time of the last window (the server's report for DDS links), for the barrier stats.
  virtual std::chrono::nanoseconds last_compute() const = 0;

  // --- state and identity ----------------------------------------------------------------------
  /// The participant's complete state before window `window` (the next one it simulates).
  virtual std::vector<uint8_t> SaveState(uint64_t window) = 0;
  /// Replaces the participant's state; it then expects window `window`. Throws with a message.
  virtual void LoadState(uint64_t window, std::span<const uint8_t> bytes) = 0;
  /// Hex SHA-256 of the config the participant loaded.
  virtual std::string config_sha256() const = 0;
  /// Where the participant runs, for messages ("in-process", "local pid 1234").
  virtual std::string where() const = 0;
  /// The local process of this participant, if it has one (stopped and reaped by the LinkSet).
  virtual transport::ChildProcess* process() { return nullptr; }
  /// Called once at the end of the run (after the DDS shutdown): final files such as weights.
  virtual void Finish() {}

 protected:
  Link(std::string name, std::string role) : name_(std::move(name)), role_(std::move(role)) {}

 private:
  std::string name_, role_;
};

}  // namespace vorloop::orchestrator
