#include "transfer_functions/host/plugin_host.h"

#include <dlfcn.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <cstring>
#include <limits>
#include <set>
#include <sstream>
#include <system_error>
#include <vector>

namespace vorloop::tf {

namespace fs = std::filesystem;

namespace {

const char* LevelName(int32_t level) {
  switch (level) {
    case VL_TF_LOG_DEBUG:
      return "debug";
    case VL_TF_LOG_INFO:
      return "info";
    case VL_TF_LOG_WARNING:
      return "warning";
    case VL_TF_LOG_ERROR:
      return "error";
    default:
      return "log";
  }
}

const char* StatusName(vl_tf_status s) {
  switch (s) {
    case VL_TF_OK:
      return "VL_TF_OK";
    case VL_TF_WARNING:
      return "VL_TF_WARNING";
    case VL_TF_ERROR:
      return "VL_TF_ERROR";
    case VL_TF_FATAL:
      return "VL_TF_FATAL";
    default:
      return "an unknown status";
  }
}

// A private copy per load: glibc caches dlopen by path (and by inode), so reloading a rebuilt file
// at the same path would return the already loaded old code.
fs::path PrivateCopy(const fs::path& file) {
  static std::atomic<unsigned> counter{0};
  const fs::path dir = fs::temp_directory_path() / ("vorloop-tf-" + std::to_string(::getpid()));
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec)
    throw PluginError("cannot create the plugin copy directory " + dir.string() + ": " +
                      ec.message());
  const fs::path copy = dir / (file.stem().string() + "-" + std::to_string(counter++) + ".so");
  fs::copy_file(file, copy, fs::copy_options::overwrite_existing, ec);
  if (ec)
    throw PluginError("cannot copy plugin " + file.string() + " to " + copy.string() + ": " +
                      ec.message());
  return copy;
}

std::string PortList(const std::vector<PortInfo>& ports, PortDirection d) {
  std::string s;
  for (const PortInfo& p : ports) {
    if (p.direction != d) continue;
    if (!s.empty()) s += ", ";
    s += "'" + p.name + "' (" + p.type_name + ")";
  }
  return s.empty() ? "none" : s;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// PluginLibrary

PluginLibrary::PluginLibrary(const fs::path& file, std::string_view expected_id) : file_(file) {
  if (!fs::is_regular_file(file_))
    throw PluginError("TF plugin " + file_.string() + ": no such file");
  const fs::path copy = PrivateCopy(file_);
  handle_ = ::dlopen(copy.c_str(), RTLD_NOW | RTLD_LOCAL);
  std::error_code ec;
  fs::remove(copy, ec);  // the mapping stays valid; nothing is left behind in the temp dir
  fs::remove(copy.parent_path(), ec);  // fails harmlessly while other copies are being made
  if (handle_ == nullptr)
    throw PluginError("TF plugin " + file_.string() + ": dlopen failed: " + ::dlerror());

  const auto fail = [&](const std::string& what) {
    ::dlclose(handle_);
    handle_ = nullptr;
    throw PluginError("TF plugin " + file_.string() + ": " + what);
  };
  ::dlerror();
  void* sym = ::dlsym(handle_, VL_TF_ENTRY_SYMBOL);
  if (sym == nullptr) fail("not a vorloop TF plugin: it does not export '" VL_TF_ENTRY_SYMBOL "'");
  const auto entry = reinterpret_cast<vl_tf_entry_fn>(sym);
  const vl_tf_plugin* const table = entry(VL_TF_ABI_VERSION_MAJOR);
  if (table == nullptr)
    fail("refused to work with this host: vl_tf_entry(" + std::to_string(VL_TF_ABI_VERSION_MAJOR) +
         ") returned NULL (this host implements TF ABI version " +
         FormatAbiVersion(VL_TF_ABI_VERSION) + ")");
  // abi_version and struct_size are the first two fields of every version of the table.
  const std::string id = table->id != nullptr ? table->id : "";
  if (VL_TF_ABI_MAJOR_OF(table->abi_version) != VL_TF_ABI_VERSION_MAJOR)
    fail("plugin '" + id + "' was built for TF ABI version " +
         FormatAbiVersion(table->abi_version) + ", but this host implements version " +
         FormatAbiVersion(VL_TF_ABI_VERSION) + " (it accepts " +
         std::to_string(VL_TF_ABI_VERSION_MAJOR) + ".x); rebuild it against this vorloop_tf.h");
  if (table->struct_size < VL_TF_PLUGIN_SIZE_1_0)
    fail("plugin '" + id + "' has a function table of " + std::to_string(table->struct_size) +
         " bytes; TF ABI version 1.0 already needs " + std::to_string(VL_TF_PLUGIN_SIZE_1_0));
  // Copy only what the plugin's table has: a 1.0 table ends before get_extension, and reading past
  // it would read whatever the plugin's linker put next.
  std::memcpy(&table_, table, VL_TF_PLUGIN_SIZE_1_0);
  if (table->struct_size >= offsetof(vl_tf_plugin, get_extension) + sizeof table_.get_extension)
    table_.get_extension = table->get_extension;
  if (id.empty()) fail("the plugin table has no id");
  if (table_.version == nullptr) fail("plugin '" + id + "' has no version string");
  if (table_.create == nullptr || table_.get_ports == nullptr || table_.step == nullptr ||
      table_.destroy == nullptr)
    fail("plugin '" + id + "' leaves a function of its table null");
  if (!expected_id.empty() && id != expected_id)
    fail("plugin id is '" + id + "', expected '" + std::string(expected_id) + "'");

  state_ = static_cast<const vl_tf_state_extension*>(extension(VL_TF_EXT_STATE));
  stateless_ = extension(VL_TF_EXT_STATELESS) != nullptr;
  if (state_ != nullptr && (state_->save_state == nullptr || state_->load_state == nullptr))
    fail("plugin '" + id +
         "' implements the extension " VL_TF_EXT_STATE " but leaves save_state or load_state null");
  if (state_ != nullptr && stateless_)
    fail("plugin '" + id +
         "' implements both " VL_TF_EXT_STATE " and " VL_TF_EXT_STATELESS
         "; a plugin either keeps state or does not");
}

uint32_t PluginLibrary::negotiated_abi_version() const {
  return VL_TF_ABI_MAKE_VERSION(VL_TF_ABI_VERSION_MAJOR,
                                std::min<uint32_t>(VL_TF_ABI_VERSION_MINOR, abi_minor()));
}

const void* PluginLibrary::extension(std::string_view id) const {
  if (table_.get_extension == nullptr) return nullptr;
  const std::string text(id);  // NUL-terminated for the C side
  return table_.get_extension(text.c_str());
}

PluginLibrary::~PluginLibrary() {
  if (handle_ != nullptr) ::dlclose(handle_);
}

std::string FormatAbiVersion(uint32_t abi_version) {
  return std::to_string(VL_TF_ABI_MAJOR_OF(abi_version)) + "." +
         std::to_string(VL_TF_ABI_MINOR_OF(abi_version));
}

// ---------------------------------------------------------------------------------------------
// PluginInstance

void LogToStderr(int32_t level, std::string_view plugin, std::string_view msg) {
  std::fprintf(stderr, "[tf %.*s] %s: %.*s\n", static_cast<int>(plugin.size()), plugin.data(),
               LevelName(level), static_cast<int>(msg.size()), msg.data());
}

PluginInstance::PluginInstance(std::shared_ptr<const PluginLibrary> library, std::string name,
                               std::string_view params, std::string_view params_origin, LogSink log)
    : library_(std::move(library)), name_(std::move(name)), log_(std::move(log)) {
  if (!library_) throw PluginError("TF plugin '" + name_ + "': no library");
  host_.abi_version = library_->negotiated_abi_version();
  host_.ctx = this;
  host_.log = &PluginInstance::LogCallback;

  const std::string params_text(params);
  const std::string origin(params_origin);
  const vl_tf_status s =
      library_->table().create(&host_, params_text.c_str(), origin.c_str(), &instance_);
  if (s != VL_TF_OK && s != VL_TF_WARNING) {
    instance_ = nullptr;
    Fail(std::string("create failed (") + StatusName(s) + ")" +
         (last_logged_error_.empty() ? "" : ": " + last_logged_error_));
  }
  if (instance_ == nullptr) Fail("create returned success but no instance");

  const vl_tf_port* ports = nullptr;
  std::size_t n = 0;
  try {
    if (library_->table().get_ports(instance_, &ports, &n) != VL_TF_OK ||
        (n > 0 && ports == nullptr))
      Fail("get_ports failed" + (last_logged_error_.empty() ? "" : ": " + last_logged_error_));
    std::set<std::string> names;
    for (std::size_t i = 0; i < n; ++i) {
      const vl_tf_port& p = ports[i];
      if (p.name == nullptr || p.type_name == nullptr || p.name[0] == '\0' ||
          p.type_name[0] == '\0')
        Fail("port " + std::to_string(i) + " has no name or no type name");
      if (p.direction != VL_TF_INPUT && p.direction != VL_TF_OUTPUT)
        Fail("port '" + std::string(p.name) + "' has an invalid direction " +
             std::to_string(p.direction));
      if (!names.insert(p.name).second)
        Fail("port name '" + std::string(p.name) + "' is declared twice");
      if (p.direction == VL_TF_OUTPUT && p.max_size == 0)
        Fail("output port '" + std::string(p.name) + "' declares max_size 0");
      // The host allocates max_size bytes per output: a table asking for gigabytes is refused
      // here rather than failing in the allocator (found by tests/fuzz, target tf_ports).
      constexpr uint32_t kMaxOutputBytes = 64u << 20;
      if (p.direction == VL_TF_OUTPUT && p.max_size > kMaxOutputBytes)
        Fail("output port '" + std::string(p.name) + "' declares max_size " +
             std::to_string(p.max_size) + " bytes; at most " + std::to_string(kMaxOutputBytes) +
             " (64 MiB)");
      ports_.push_back(PortInfo{
          p.name, p.type_name,
          p.direction == VL_TF_INPUT ? PortDirection::kInput : PortDirection::kOutput, p.max_size});
    }
  } catch (...) {
    library_->table().destroy(instance_);
    instance_ = nullptr;
    throw;
  }
}

PluginInstance::~PluginInstance() {
  if (instance_ != nullptr) library_->table().destroy(instance_);
}

namespace {
// Instances that crashed and their libraries, kept for the life of the process: code of a crashed
// library may still be referenced (atexit handlers, thread-locals), so it must never be unmapped,
// and the instance cannot be destroyed safely. Held here rather than leaked, so that they stay
// reachable (leak checkers do not report them). Threads: the orchestrator's loop thread.
struct AbandonedPlugin {
  std::shared_ptr<const PluginLibrary> library;
  void* instance;
};
std::vector<AbandonedPlugin>& AbandonedPlugins() {
  static auto* kept = new std::vector<AbandonedPlugin>;  // never destroyed (see above)
  return *kept;
}
}  // namespace

void PluginInstance::Abandon() {
  AbandonedPlugins().push_back({library_, instance_});
  instance_ = nullptr;
  fatal_ = true;
}

void PluginInstance::LogCallback(void* ctx, int32_t level, const char* message) {
  auto* self = static_cast<PluginInstance*>(ctx);
  const std::string_view msg = message != nullptr ? message : "";
  // Called from plugin code through a C function pointer: nothing may propagate out of here.
  try {
    if (level >= VL_TF_LOG_ERROR) self->last_logged_error_.assign(msg);
    if (self->log_) self->log_(level, self->name_, msg);
  } catch (...) {
  }
}

std::string PluginInstance::LoggedCause() const {
  return last_logged_error_.empty() ? "" : ": " + last_logged_error_;
}

std::string PluginInstance::Describe() const {
  return "TF plugin '" + name_ + "' (" + std::string(library_->id()) + " " +
         std::string(library_->version()) + ", " + library_->file().string() + ")";
}

void PluginInstance::Fail(const std::string& what) const {
  throw PluginError(Describe() + ": " + what);
}

void PluginInstance::Bind(std::span<const PortBinding> inputs,
                          std::span<const PortBinding> outputs) {
  std::vector<std::size_t> input_slot, output_slot;
  std::vector<bool> bound(ports_.size(), false);
  const auto bind = [&](const PortBinding& b, PortDirection d, std::vector<std::size_t>* slots) {
    const char* const dir = d == PortDirection::kInput ? "input" : "output";
    std::size_t slot = 0;  // index among the plugin's ports of this direction
    for (std::size_t i = 0; i < ports_.size(); ++i) {
      const PortInfo& p = ports_[i];
      if (p.name != b.name) {
        if (p.direction == d) ++slot;
        continue;
      }
      if (p.direction != d)
        Fail(std::string("port '") + b.name + "' is an " +
             (p.direction == PortDirection::kInput ? "input" : "output") +
             ", but the host binds it as an " + dir);
      if (p.type_name != b.type_name)
        Fail(std::string(dir) + " port '" + b.name + "' has type '" + p.type_name +
             "', but the host binds it to type '" + b.type_name + "'");
      if (bound[i]) Fail(std::string(dir) + " port '" + b.name + "' is bound twice");
      bound[i] = true;
      slots->push_back(slot);
      return;
    }
    Fail(std::string("has no ") + dir + " port '" + b.name + "'; its " + dir +
         "s: " + PortList(ports_, d));
  };
  for (const PortBinding& b : inputs) bind(b, PortDirection::kInput, &input_slot);
  for (const PortBinding& b : outputs) bind(b, PortDirection::kOutput, &output_slot);
  for (std::size_t i = 0; i < ports_.size(); ++i)
    if (!bound[i])
      Fail(std::string(ports_[i].direction == PortDirection::kInput ? "input" : "output") +
           " port '" + ports_[i].name + "' (" + ports_[i].type_name + ") is not bound by the host");

  input_slot_ = std::move(input_slot);
  output_slot_ = std::move(output_slot);
  in_.assign(input_slot_.size(), vl_tf_input{nullptr, 0});
  out_storage_.clear();
  out_.clear();
  for (const PortInfo& p : ports_) {
    if (p.direction != PortDirection::kOutput) continue;
    out_storage_.emplace_back(p.max_size);
  }
  for (std::vector<uint8_t>& buffer : out_storage_)
    out_.push_back(vl_tf_output{buffer.data(), buffer.size(), 0});
  bound_ = true;
}

bool PluginInstance::StepFailed(uint64_t window, const std::string& what) {
  last_error_ = Describe() + ": step of window " + std::to_string(window) + " " + what;
  return false;
}

bool PluginInstance::Step(uint64_t run_id, uint64_t window, int64_t t_ns,
                          std::span<const std::span<const uint8_t>> inputs) {
  if (!bound_) return StepFailed(window, "refused: Bind was not called");
  if (fatal_) return StepFailed(window, "refused: the plugin reported VL_TF_FATAL before");
  if (inputs.size() != input_slot_.size())
    return StepFailed(window, "refused: " + std::to_string(inputs.size()) + " inputs given, " +
                                  std::to_string(input_slot_.size()) + " bound");
  for (std::size_t i = 0; i < inputs.size(); ++i)
    in_[input_slot_[i]] = vl_tf_input{inputs[i].data(), inputs[i].size()};
  for (vl_tf_output& o : out_) o.size = 0;
  last_logged_error_.clear();  // keeps its capacity: no allocation on the success path

  const vl_tf_step_io io{run_id, window, t_ns, in_.data(), in_.size(), out_.data(), out_.size()};
  const vl_tf_status s = library_->table().step(instance_, &io);
  if (s == VL_TF_FATAL) fatal_ = true;
  if (s != VL_TF_OK && s != VL_TF_WARNING)
    return StepFailed(window, std::string("failed with ") + StatusName(s) +
                                  (last_logged_error_.empty() ? "" : ": " + last_logged_error_));
  std::size_t j = 0;
  for (const PortInfo& p : ports_) {
    if (p.direction != PortDirection::kOutput) continue;
    const vl_tf_output& o = out_[j++];
    if (o.size == 0) return StepFailed(window, "did not write output '" + p.name + "'");
    if (o.size > o.capacity)
      return StepFailed(window, "wrote " + std::to_string(o.size) + " bytes to output '" + p.name +
                                    "', more than its max_size " + std::to_string(o.capacity));
  }
  return true;
}

// ---------------------------------------------------------------------------------------------
// State

namespace {

// The vl_tf_ostream behind SaveState: a growable buffer. Called from plugin code through a C
// function pointer, so nothing may propagate out of it.
struct StateSink {
  std::vector<uint8_t> bytes;
  bool refused{false};  // a write returned -1

  static int64_t Write(void* ctx, const void* data, uint64_t size) {
    auto* self = static_cast<StateSink*>(ctx);
    if (size == 0) return 0;
    if (data == nullptr || size > static_cast<uint64_t>(std::numeric_limits<int64_t>::max()) ||
        size > self->bytes.max_size() - self->bytes.size()) {
      self->refused = true;
      return -1;
    }
    try {
      const auto* p = static_cast<const uint8_t*>(data);
      self->bytes.insert(self->bytes.end(), p, p + size);
    } catch (...) {
      self->refused = true;
      return -1;
    }
    return static_cast<int64_t>(size);
  }
};

}  // namespace

void PluginInstance::RequireKnownState(const char* action) const {
  if (!can_save_state())
    Fail(std::string("cannot ") + action +
         " its state: its state is unknown, as it neither implements the extension " VL_TF_EXT_STATE
         " nor declares " VL_TF_EXT_STATELESS " (it was built for TF ABI version " +
         FormatAbiVersion(abi_version()) + ")");
  if (fatal_) Fail(std::string("cannot ") + action + " its state: it reported VL_TF_FATAL before");
}

std::vector<uint8_t> PluginInstance::SaveState() {
  RequireKnownState("save");
  if (declares_stateless()) return {};
  StateSink sink;
  const vl_tf_ostream stream{&sink, &StateSink::Write};
  last_logged_error_.clear();
  const vl_tf_status s = library_->state_extension()->save_state(instance_, &stream);
  if (s == VL_TF_FATAL) fatal_ = true;
  if (s != VL_TF_OK && s != VL_TF_WARNING)
    Fail(std::string("save_state failed (") + StatusName(s) + ")" + LoggedCause());
  if (sink.refused)
    Fail("save_state returned success although the host could not take some of its bytes");
  return std::move(sink.bytes);
}

void PluginInstance::LoadState(std::span<const uint8_t> state) {
  RequireKnownState("load");
  if (declares_stateless()) {
    if (!state.empty())
      Fail("declares " VL_TF_EXT_STATELESS ", but is given a state of " +
           std::to_string(state.size()) + " bytes to load");
    return;
  }
  last_logged_error_.clear();
  const vl_tf_status s =
      library_->state_extension()->load_state(instance_, state.data(), state.size());
  if (s == VL_TF_FATAL) fatal_ = true;
  if (s != VL_TF_OK && s != VL_TF_WARNING)
    Fail("load_state of " + std::to_string(state.size()) + " bytes failed (" + StatusName(s) + ")" +
         LoggedCause());
}

std::span<const uint8_t> PluginInstance::Output(std::size_t j) const {
  if (!bound_ || j >= output_slot_.size()) return {};
  const vl_tf_output& o = out_[output_slot_[j]];
  return {o.data, o.size};
}

}  // namespace vorloop::tf
