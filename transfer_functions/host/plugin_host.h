// Host side of the TF plugin ABI (abi/vorloop_tf.h): loading, checking, binding and stepping.
//
// Type-agnostic: ports carry an IDL type name and CDR bytes; the host never decodes them (see
// host/cdr_codec.h to convert to and from the fastddsgen-generated types).
//
// Threads: one PluginLibrary may be shared by several PluginInstances; each PluginInstance is used
// by one thread at a time (the orchestrator's loop thread). Construction, Bind and destruction are
// [setup] (may allocate and throw PluginError); Step is [loop]: it allocates and throws nothing on
// success, and on failure returns false with last_error() set (building that message allocates).
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "transfer_functions/abi/vorloop_tf.h"

namespace vorloop::tf {

/// Every refusal or failure of a plugin; what() names the plugin and, where relevant, the port.
class PluginError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// RAII over dlopen. Loads a private copy of the file (a unique temporary path, removed right after
/// dlopen with RTLD_NOW | RTLD_LOCAL), so that the same file can be loaded again after it has been
/// rebuilt (hot swap) and two versions never share static state. Checks the entry symbol, the ABI
/// version, the table and, if `expected_id` is not empty, the plugin id.
class PluginLibrary {
 public:
  explicit PluginLibrary(const std::filesystem::path& file, std::string_view expected_id = {});
  ~PluginLibrary();
  PluginLibrary(const PluginLibrary&) = delete;
  PluginLibrary& operator=(const PluginLibrary&) = delete;

  const vl_tf_plugin& table() const { return *table_; }
  std::string_view id() const { return table_->id; }
  std::string_view version() const { return table_->version; }
  const std::filesystem::path& file() const { return file_; }

 private:
  std::filesystem::path file_;
  void* handle_{nullptr};
  const vl_tf_plugin* table_{nullptr};
};

enum class PortDirection { kInput, kOutput };

/// A port as the plugin declared it.
struct PortInfo {
  std::string name;
  std::string type_name;
  PortDirection direction{PortDirection::kInput};
  std::size_t max_size{0};  ///< outputs: buffer size in bytes
};

/// What the host connects to a port: the port's name and the IDL type name the host will pass
/// (inputs) or expects (outputs).
struct PortBinding {
  std::string name;
  std::string type_name;
};

/// Receives the messages plugins log. `plugin` is the instance name given to PluginInstance.
using LogSink = std::function<void(int32_t level, std::string_view plugin, std::string_view msg)>;
/// Writes "[tf <plugin>] <LEVEL>: <msg>" to stderr.
void LogToStderr(int32_t level, std::string_view plugin, std::string_view msg);

/// One instance of a plugin, named for messages (e.g. the experiment config's plugin name).
/// Not movable: the plugin holds a pointer to it (the host context).
class PluginInstance {
 public:
  /// [setup] Creates the instance with `params` (YAML/JSON text) and reads its ports. Throws
  /// PluginError naming the plugin and the reason the plugin logged.
  PluginInstance(std::shared_ptr<const PluginLibrary> library, std::string name,
                 std::string_view params, std::string_view params_origin,
                 LogSink log = LogToStderr);
  ~PluginInstance();
  PluginInstance(const PluginInstance&) = delete;
  PluginInstance& operator=(const PluginInstance&) = delete;

  const std::string& name() const { return name_; }
  const PluginLibrary& library() const { return *library_; }
  const std::vector<PortInfo>& ports() const { return ports_; }

  /// [setup] Binds ports by name. `inputs[i]` is what the host will pass as Step input i;
  /// `outputs[j]` is what it will read as Output(j). Every plugin port must be bound exactly once,
  /// with the same direction and the same type name. Throws PluginError naming the plugin, the
  /// port and both types on a mismatch.
  void Bind(std::span<const PortBinding> inputs, std::span<const PortBinding> outputs);

  /// [loop] Steps the plugin on the CDR bytes of window `window` (inputs in Bind order).
  /// Returns false if the plugin reported an error or broke the contract; last_error() then says
  /// which plugin, which window and why. After a VL_TF_FATAL the instance refuses further steps.
  [[nodiscard]] bool Step(uint64_t run_id, uint64_t window, int64_t t_ns,
                          std::span<const std::span<const uint8_t>> inputs);

  /// CDR bytes of output j (Bind order) written by the last successful Step.
  std::span<const uint8_t> Output(std::size_t j) const;

  const std::string& last_error() const { return last_error_; }

 private:
  static void LogCallback(void* ctx, int32_t level, const char* message);
  [[noreturn]] void Fail(const std::string& what) const;
  bool StepFailed(uint64_t window, const std::string& what);
  std::string Describe() const;  // "plugin 'name' (id x.y.z, file f)"

  std::shared_ptr<const PluginLibrary> library_;
  std::string name_;
  LogSink log_;
  vl_tf_host host_{};
  void* instance_{nullptr};
  std::vector<PortInfo> ports_;
  std::string last_logged_error_;
  std::string last_error_;
  bool fatal_{false};

  // Set by Bind: host order -> the plugin's input/output slot, and the buffers handed to step.
  bool bound_{false};
  std::vector<std::size_t> input_slot_;
  std::vector<std::size_t> output_slot_;
  std::vector<vl_tf_input> in_;
  std::vector<vl_tf_output> out_;
  std::vector<std::vector<uint8_t>> out_storage_;
};

}  // namespace vorloop::tf
