// The transfer functions of a run: plugins loaded in config order and wired to the four streams
// of the loop by port name:
//
//   inputs  (window k, just simulated)        outputs (act during window k+1)
//   "joint_state"  <- body   JointState        "commands" -> body   JointCommands (merged)
//   "brain_output" <- brain  BrainOutput       "rates"    -> brain  DeviceRates  (one device each)
//
// Port types are checked when binding (a mismatch names the plugin, the port and both types).
// Run() encodes each input once, steps every plugin in order and merges the outputs: the commands
// of all plugins are concatenated, every "rates" output becomes one device of the BrainInput.
// No plugin reads another's output of the same window (spec 1.2: their order is irrelevant).
//
// Threads: the orchestrator's loop thread only. Run() does not throw; after the first window it
// does not allocate unless message sizes grow (decoding into reused message objects).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "orchestrator/experiment_config.h"
#include "transfer_functions/host/plugin_host.h"
#include "vorloop/vorloop_msgs.h"

namespace vorloop::orchestrator {

class TfChain {
 public:
  /// Loads, creates and binds every plugin. Throws tf::PluginError naming the plugin (and port).
  explicit TfChain(const std::vector<PluginSpec>& plugins, tf::LogSink log = tf::LogToStderr);

  /// Evaluates all TFs on window `window`'s outputs at TF time `t_ns` (spec 1.2: the start of
  /// that window) and writes the inputs of window + 1. Returns false with error() naming the
  /// plugin, the window and the cause.
  [[nodiscard]] bool Run(uint64_t run_id, uint64_t window, int64_t t_ns,
                         const msg::JointState& joint_state, const msg::BrainOutput& brain_output,
                         msg::JointCommands* next_commands, msg::BrainInput* next_brain_input);

  const std::string& error() const { return error_; }
  std::size_t size() const { return entries_.size(); }
  /// "name (id version)" of every plugin, for summary.json.
  std::vector<std::string> Describe() const;

 private:
  enum class Stream { kJointState, kBrainOutput, kCommands, kRates };
  struct Entry {
    std::unique_ptr<tf::PluginInstance> instance;
    std::vector<Stream> inputs;   // Bind order
    std::vector<Stream> outputs;  // Bind order
  };
  std::vector<Entry> entries_;
  std::vector<uint8_t> joint_state_cdr_, brain_output_cdr_;
  msg::JointCommands commands_scratch_;
  std::string error_;
};

}  // namespace vorloop::orchestrator
