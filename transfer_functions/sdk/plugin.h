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
//   };
//   VL_TF_DEFINE_PLUGIN(MyTf)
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
#include <exception>
#include <span>
#include <string_view>

#include "transfer_functions/abi/vorloop_tf.h"
#include "transfer_functions/sdk/cdr.h"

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

namespace detail {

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

template <TfPlugin T>
constexpr vl_tf_plugin MakeTable() {
  return vl_tf_plugin{VL_TF_ABI_VERSION, sizeof(vl_tf_plugin), T::kId,   T::kVersion,
                      &Create<T>,        &GetPorts<T>,         &Step<T>, &Destroy<T>};
}

}  // namespace detail
}  // namespace vorloop::tf::sdk

/// Defines the plugin's table (internal linkage) and its exported entry point.
#define VL_TF_DEFINE_PLUGIN(T)                                                         \
  namespace {                                                                          \
  const vl_tf_plugin kVlTfTable = ::vorloop::tf::sdk::detail::MakeTable<T>();          \
  }                                                                                    \
  extern "C" VL_TF_EXPORT const vl_tf_plugin* vl_tf_entry(uint32_t host_abi_version) { \
    return host_abi_version == VL_TF_ABI_VERSION ? &kVlTfTable : nullptr;              \
  }
