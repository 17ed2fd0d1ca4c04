// Host side of the TF plugin ABI (abi/vorloop_tf.h): loading, checking, binding and stepping.
//
// Type-agnostic: ports carry an IDL type name and CDR bytes; the host never decodes them (see
// host/cdr_codec.h to convert to and from the fastddsgen-generated types).
//
// Threads: one PluginLibrary may be shared by several PluginInstances; each PluginInstance is used
// by one thread at a time (the orchestrator's loop thread). Construction, Bind and destruction are
// [setup] (may allocate and throw PluginError); Step is [loop]: it allocates and throws nothing on
// success, and on failure returns false with last_error() set (building that message allocates).
// SaveState and LoadState are [setup]: between steps only.
//
// ABI versions: the host implements VL_TF_ABI_VERSION (1.1) and accepts plugins of the same major
// and any minor; it reads a plugin's table only up to its struct_size, so 1.0 plugins (no
// get_extension) load and run unchanged and simply have no extensions.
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

/// "1.1" for VL_TF_ABI_MAKE_VERSION(1, 1).
std::string FormatAbiVersion(uint32_t abi_version);

/// RAII over dlopen. Loads a private copy of the file (a unique temporary path, removed right after
/// dlopen with RTLD_NOW | RTLD_LOCAL), so that the same file can be loaded again after it has been
/// rebuilt (hot swap) and two versions never share static state. Checks the entry symbol, the ABI
/// major, the table and, if `expected_id` is not empty, the plugin id; then asks the plugin (if its
/// table has get_extension) for the extensions this host knows, and checks them.
class PluginLibrary {
 public:
  explicit PluginLibrary(const std::filesystem::path& file, std::string_view expected_id = {});
  ~PluginLibrary();
  PluginLibrary(const PluginLibrary&) = delete;
  PluginLibrary& operator=(const PluginLibrary&) = delete;

  /// The plugin's table as far as this host knows it: the fields beyond the plugin's struct_size
  /// are zero (a 1.0 plugin's get_extension is null here), so every field may be read.
  const vl_tf_plugin& table() const { return table_; }
  std::string_view id() const { return table_.id; }
  std::string_view version() const { return table_.version; }
  const std::filesystem::path& file() const { return file_; }

  /// The ABI version the plugin declares, VL_TF_ABI_MAKE_VERSION(major, minor) (1 = 1.0).
  uint32_t abi_version() const { return table_.abi_version; }
  uint32_t abi_major() const { return VL_TF_ABI_MAJOR_OF(table_.abi_version); }
  uint32_t abi_minor() const { return VL_TF_ABI_MINOR_OF(table_.abi_version); }
  /// The version the host speaks with this plugin (vl_tf_host.abi_version): the lower minor of the
  /// two.
  uint32_t negotiated_abi_version() const;

  /// [setup] The plugin's table for extension `id`, or null: if the plugin does not implement it,
  /// or if its table is too short to have get_extension (then the plugin is never asked).
  const void* extension(std::string_view id) const;
  /// The plugin's VL_TF_EXT_STATE table (both functions checked non-null), or null.
  const vl_tf_state_extension* state_extension() const { return state_; }
  /// True if the plugin implements VL_TF_EXT_STATELESS.
  bool declares_stateless() const { return stateless_; }

 private:
  std::filesystem::path file_;
  void* handle_{nullptr};
  vl_tf_plugin table_{};
  const vl_tf_state_extension* state_{nullptr};
  bool stateless_{false};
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
  /// The ABI version the plugin declares (see PluginLibrary::abi_version).
  uint32_t abi_version() const { return library_->abi_version(); }

  /// What a checkpoint can do with this instance:
  ///   has_state_extension()  its state can be saved and loaded (VL_TF_EXT_STATE);
  ///   declares_stateless()   it keeps no state, nothing needs saving (VL_TF_EXT_STATELESS);
  ///   neither                its state is unknown (every 1.0 plugin): refuse to checkpoint.
  bool has_state_extension() const { return library_->state_extension() != nullptr; }
  bool declares_stateless() const { return library_->declares_stateless(); }
  bool can_save_state() const { return has_state_extension() || declares_stateless(); }

  /// [setup] The instance's state, as the plugin's save_state writes it; empty for a stateless
  /// plugin. Throws PluginError naming the instance and the cause (what the plugin logged) if the
  /// plugin fails, or if its state is unknown (!can_save_state()).
  std::vector<uint8_t> SaveState();

  /// [setup] Replaces the instance's state by `state` from SaveState of an instance of the same
  /// plugin with the same params. A stateless plugin accepts only an empty state. Throws
  /// PluginError naming the instance and the cause (what the plugin logged) if the plugin refuses
  /// the bytes (the plugin then keeps its previous state) or if its state is unknown.
  void LoadState(std::span<const uint8_t> state);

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

  /// [setup] Forgets the plugin's instance without calling destroy, for an instance whose step
  /// crashed with a signal (its memory cannot be trusted, destroy could crash again). Its library
  /// stays loaded until the process exits; the instance refuses every further call.
  void Abandon();

 private:
  static void LogCallback(void* ctx, int32_t level, const char* message);
  void RequireKnownState(const char* action) const;
  std::string LoggedCause() const;  // ": <what the plugin logged>", or empty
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
