// C++ side of a TF plugin: turns a class into the C ABI of abi/vorloop_tf.h (header-only).
//
//   class MyTf {
//    public:
//     static constexpr const char* kId = "org.example.my_tf";
//     static constexpr const char* kVersion = "1.0.0";
//     MyTf(const vorloop::tf::sdk::HostLog& log, std::string_view params,
//          std::string_view params_origin);                // [setup] parse params; may throw
//     std::span<const vl_tf_port> Ports() const;           // [setup]
//     vl_tf_status Step(const vl_tf_step_io& io);          // [loop] no alloc, no lock, no block
//
//     // State (optional; detected at compile time). Either declare that steps keep no state:
//     static constexpr bool kStateless = true;             // -> VL_TF_EXT_STATELESS
//     // or save and restore it (both functions; -> VL_TF_EXT_STATE, see sdk/state.h):
//     void SaveState(vorloop::tf::sdk::StateWriter& out) const;  // [setup] may throw
//     void LoadState(vorloop::tf::sdk::StateReader& in);         // [setup] may throw
//     static constexpr uint32_t kStateVersion = 1;         // optional: bump when the format
//     changes
//   };
//   VL_TF_DEFINE_PLUGIN(MyTf)
//
// A class with neither has unknown state: a host refuses to checkpoint it. LoadState must read
// everything (StateReader throws on truncated bytes) and check it before it changes a member, so
// that a refused state leaves the instance as it was; the SDK refuses a blob of another plugin or
// state version, or truncated or corrupt, before LoadState is called, and a LoadState that leaves
// bytes unread is reported as an error.
//
// Every exception is caught at the ABI edge, logged through the host at VL_TF_LOG_ERROR and turned
// into VL_TF_ERROR, so no C++ exception ever crosses into the host. Build the plugin with hidden
// visibility so that only vl_tf_entry is exported (see docs/writing_a_tf_plugin.md).
#pragma once

#include <concepts>
#include <cstdarg>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <exception>
#include <span>
#include <string_view>
#include <utility>

#include "transfer_functions/abi/vorloop_tf.h"
#include "transfer_functions/sdk/cdr.h"
#include "transfer_functions/sdk/state.h"

namespace vorloop::tf::sdk {

/// Log messages to the host. Formats into a stack buffer: usable in step (no allocation).
class HostLog {
 public:
  explicit HostLog(const vl_tf_host& host) : host_(host) {}

  void Write(int32_t level, const char* message) const {
    if (host_.log != nullptr) host_.log(host_.ctx, level, message);
  }

#if defined(__GNUC__)
  __attribute__((format(printf, 3, 4)))
#endif
  void
  Printf(int32_t level, const char* format, ...) const {
    char text[1024];
    va_list args;
    va_start(args, format);
    std::vsnprintf(text, sizeof text, format, args);
    va_end(args);
    Write(level, text);
  }

 private:
  vl_tf_host host_;
};

/// A CDR writer over a host output buffer; after writing, Finish() sets out.size.
inline CdrWriter OutputWriter(vl_tf_output& out) { return CdrWriter({out.data, out.capacity}); }
inline bool Finish(const CdrWriter& w, vl_tf_output& out) {
  out.size = w.ok() ? w.size() : 0;
  return w.ok();
}

/// True if `io` carries the expected numbers of inputs and outputs; logs an error otherwise.
inline bool CheckIo(const vl_tf_step_io& io, std::size_t n_inputs, std::size_t n_outputs,
                    const HostLog& log) {
  if (io.n_inputs == n_inputs && io.n_outputs == n_outputs) return true;
  log.Printf(VL_TF_LOG_ERROR, "step got %zu inputs and %zu outputs, expected %zu and %zu",
             io.n_inputs, io.n_outputs, n_inputs, n_outputs);
  return false;
}

template <class T>
concept TfPlugin = requires(T& tf, const T& ctf, const vl_tf_step_io& io, const HostLog& log,
                            std::string_view text) {
  { T::kId } -> std::convertible_to<const char*>;
  { T::kVersion } -> std::convertible_to<const char*>;
  T(log, text, text);
  { ctf.Ports() } -> std::convertible_to<std::span<const vl_tf_port>>;
  { tf.Step(io) } -> std::same_as<vl_tf_status>;
};

/// T declares VL_TF_EXT_STATELESS: `static constexpr bool kStateless = true;`.
template <class T>
concept DeclaresStateless = requires {
  requires T::kStateless;
};

/// T implements VL_TF_EXT_STATE: SaveState(StateWriter&) const and LoadState(StateReader&).
template <class T>
concept HasSaveState = requires(const T& ctf, StateWriter& out) {
  ctf.SaveState(out);
};
template <class T>
concept HasLoadState = requires(T& tf, StateReader& in) {
  tf.LoadState(in);
};
template <class T>
concept HasState = HasSaveState<T> && HasLoadState<T>;

namespace detail {

template <class T>
constexpr uint32_t StateVersionOf() {
  if constexpr (requires { T::kStateVersion; })
    return T::kStateVersion;
  else
    return 1;
}

template <class T>
struct Instance {
  Instance(const vl_tf_host& host, std::string_view params, std::string_view origin)
      : log(host), tf(log, params, origin) {}
  HostLog log;
  T tf;
};

template <class T>
vl_tf_status Create(const vl_tf_host* host, const char* params, const char* params_origin,
                    void** instance) {
  if (host == nullptr || instance == nullptr) return VL_TF_ERROR;
  const HostLog log(*host);
  try {
    *instance = new Instance<T>(*host, params != nullptr ? params : "",
                                params_origin != nullptr ? params_origin : "");
    return VL_TF_OK;
  } catch (const std::exception& e) {
    log.Write(VL_TF_LOG_ERROR, e.what());
  } catch (...) {
    log.Write(VL_TF_LOG_ERROR, "create failed with an unknown exception");
  }
  return VL_TF_ERROR;
}

template <class T>
vl_tf_status GetPorts(void* instance, const vl_tf_port** ports, std::size_t* n_ports) {
  if (instance == nullptr || ports == nullptr || n_ports == nullptr) return VL_TF_ERROR;
  const std::span<const vl_tf_port> p = static_cast<const Instance<T>*>(instance)->tf.Ports();
  *ports = p.data();
  *n_ports = p.size();
  return VL_TF_OK;
}

template <class T>
vl_tf_status Step(void* instance, const vl_tf_step_io* io) {
  if (instance == nullptr || io == nullptr) return VL_TF_ERROR;
  auto* inst = static_cast<Instance<T>*>(instance);
  try {
    return inst->tf.Step(*io);
  } catch (const std::exception& e) {
    inst->log.Printf(VL_TF_LOG_ERROR, "step threw: %s", e.what());
  } catch (...) {
    inst->log.Write(VL_TF_LOG_ERROR, "step threw an unknown exception");
  }
  return VL_TF_ERROR;
}

template <class T>
void Destroy(void* instance) {
  delete static_cast<Instance<T>*>(instance);
}

// Writes all of `bytes` to the host's stream.
inline bool WriteAll(const vl_tf_ostream& stream, std::span<const uint8_t> bytes) {
  return stream.write(stream.ctx, bytes.data(), bytes.size()) == static_cast<int64_t>(bytes.size());
}

template <class T>
vl_tf_status SaveState(void* instance, const vl_tf_ostream* stream) {
  if (instance == nullptr || stream == nullptr || stream->write == nullptr) return VL_TF_ERROR;
  const auto* inst = static_cast<const Instance<T>*>(instance);
  try {
    StateWriter payload;
    inst->tf.SaveState(payload);
    const std::vector<uint8_t> header = StateHeader(T::kId, StateVersionOf<T>(), payload.bytes());
    if (!WriteAll(*stream, header) || !WriteAll(*stream, payload.bytes())) {
      inst->log.Printf(VL_TF_LOG_ERROR, "save_state: the host could not take the %zu bytes",
                       header.size() + payload.bytes().size());
      return VL_TF_ERROR;
    }
    return VL_TF_OK;
  } catch (const std::exception& e) {
    inst->log.Printf(VL_TF_LOG_ERROR, "save_state: %s", e.what());
  } catch (...) {
    inst->log.Write(VL_TF_LOG_ERROR, "save_state threw an unknown exception");
  }
  return VL_TF_ERROR;
}

template <class T>
vl_tf_status LoadState(void* instance, const uint8_t* bytes, std::size_t size) {
  if (instance == nullptr || (bytes == nullptr && size > 0)) return VL_TF_ERROR;
  auto* inst = static_cast<Instance<T>*>(instance);
  try {
    StateReader in(StatePayload({bytes, size}, T::kId, StateVersionOf<T>()));
    inst->tf.LoadState(in);
    if (in.remaining() != 0) {
      inst->log.Printf(VL_TF_LOG_ERROR,
                       "load_state: LoadState read %zu of the %zu bytes SaveState wrote; the "
                       "plugin's LoadState does not match its SaveState",
                       in.position(), in.position() + in.remaining());
      return VL_TF_ERROR;
    }
    return VL_TF_OK;
  } catch (const std::exception& e) {
    inst->log.Printf(VL_TF_LOG_ERROR, "load_state: %s", e.what());
  } catch (...) {
    inst->log.Write(VL_TF_LOG_ERROR, "load_state threw an unknown exception");
  }
  return VL_TF_ERROR;
}

template <class T>
constexpr vl_tf_state_extension MakeStateExtension() {
  if constexpr (HasState<T>)
    return {&SaveState<T>, &LoadState<T>};
  else
    return {nullptr, nullptr};
}

// get_extension of T, given the static tables VL_TF_DEFINE_PLUGIN defines for it.
template <class T>
const void* FindExtension(const char* id, [[maybe_unused]] const vl_tf_state_extension* state,
                          [[maybe_unused]] const vl_tf_stateless_extension* stateless) {
  if (id == nullptr) return nullptr;
  if constexpr (HasState<T>)
    if (std::strcmp(id, VL_TF_EXT_STATE) == 0) return state;
  if constexpr (DeclaresStateless<T>)
    if (std::strcmp(id, VL_TF_EXT_STATELESS) == 0) return stateless;
  return nullptr;
}

template <TfPlugin T>
constexpr vl_tf_plugin MakeTable(const void* (*get_extension)(const char*)) {
  static_assert(HasSaveState<T> == HasLoadState<T>,
                "a TF plugin class defines both SaveState(StateWriter&) const and "
                "LoadState(StateReader&), or neither");
  static_assert(!(HasState<T> && DeclaresStateless<T>),
                "a TF plugin class either has state (SaveState/LoadState) or declares "
                "kStateless, not both");
  return vl_tf_plugin{.abi_version = VL_TF_ABI_VERSION,
                      .struct_size = sizeof(vl_tf_plugin),
                      .id = T::kId,
                      .version = T::kVersion,
                      .create = &Create<T>,
                      .get_ports = &GetPorts<T>,
                      .step = &Step<T>,
                      .destroy = &Destroy<T>,
                      .get_extension = get_extension};
}

}  // namespace detail
}  // namespace vorloop::tf::sdk

/// Defines the plugin's tables (internal linkage, so that no symbol but the entry is shared with
/// other libraries) and its exported entry point.
#define VL_TF_DEFINE_PLUGIN(T)                                                                    \
  namespace {                                                                                     \
  const vl_tf_state_extension kVlTfStateExtension =                                               \
      ::vorloop::tf::sdk::detail::MakeStateExtension<T>();                                        \
  const vl_tf_stateless_extension kVlTfStatelessExtension{0};                                     \
  const void* VlTfGetExtension(const char* id) {                                                  \
    return ::vorloop::tf::sdk::detail::FindExtension<T>(id, &kVlTfStateExtension,                 \
                                                        &kVlTfStatelessExtension);                \
  }                                                                                               \
  const vl_tf_plugin kVlTfTable = ::vorloop::tf::sdk::detail::MakeTable<T>(&VlTfGetExtension);    \
  }                                                                                               \
  extern "C" VL_TF_EXPORT const vl_tf_plugin* vl_tf_entry(uint32_t host_abi_major) {              \
    return VL_TF_ABI_MAJOR_OF(host_abi_major) == VL_TF_ABI_VERSION_MAJOR ? &kVlTfTable : nullptr; \
  }
