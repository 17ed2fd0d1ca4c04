/* vorloop transfer-function plugin ABI, version 1 (C, C99 or later; also valid C++).
 *
 * A transfer function (TF) is a shared library that exports exactly one symbol, `vl_tf_entry`,
 * which returns a static table of function pointers (vl_tf_plugin). The host (the orchestrator)
 * creates instances from it, asks each instance which ports it has, binds them by name and IDL type
 * name once, and then calls `step` once per co-simulation window with the inputs of the window that
 * has just been simulated; the outputs are applied during the next window (one-window latency,
 * spec 1.2).
 *
 * Messages cross the ABI as IDL-typed values encoded as CDR bytes: exactly the serialized payload
 * Fast DDS puts on the wire for that type (4-byte encapsulation header, then plain CDR / XCDR1, as
 * fastddsgen 2.3 generates for the types in idl/). Only C types cross the boundary: no C++ objects,
 * no exceptions, no allocator ownership transfer. This keeps the ABI stable across compilers and
 * standard libraries.
 *
 * Thread and state tags on every function (as in CLAP):
 *   [setup] called by the host's loop thread while no step is running; may allocate.
 *   [loop]  called by the host's loop thread once per window; must not allocate, block, take locks
 *           or let an exception escape.
 * One instance is never called from two threads at once. Different instances may be stepped from
 * different threads, so plugins must not share mutable global state between instances.
 *
 * Versioning: VL_TF_ABI_VERSION changes on every incompatible change. The host refuses a plugin
 * whose `abi_version` differs from its own, naming both versions.
 */
#ifndef VORLOOP_TF_ABI_VORLOOP_TF_H
#define VORLOOP_TF_ABI_VORLOOP_TF_H

#include <stddef.h>
#include <stdint.h>

#define VL_TF_ABI_VERSION 1u
#define VL_TF_ENTRY_SYMBOL "vl_tf_entry"

#if defined(_WIN32)
#define VL_TF_EXPORT __declspec(dllexport)
#elif defined(__GNUC__)
#define VL_TF_EXPORT __attribute__((visibility("default")))
#else
#define VL_TF_EXPORT
#endif

#ifdef __cplusplus
extern "C" {
#endif

/* Result of a plugin call. Stored as int32_t so that its size never depends on the compiler. */
typedef int32_t vl_tf_status;
/* VL_TF_OK: success. VL_TF_WARNING: success, and the plugin logged something the user should see.
 * VL_TF_ERROR: this call failed (bad parameters, malformed input); the reason was logged.
 * VL_TF_FATAL: the instance is unusable; the host only calls destroy afterwards. */
#define VL_TF_OK 0
#define VL_TF_WARNING 1
#define VL_TF_ERROR 2
#define VL_TF_FATAL 3

/* Severity of a log message. */
#define VL_TF_LOG_DEBUG 0
#define VL_TF_LOG_INFO 1
#define VL_TF_LOG_WARNING 2
#define VL_TF_LOG_ERROR 3

/* Port direction. */
#define VL_TF_INPUT 0
#define VL_TF_OUTPUT 1

/* What the host offers to an instance. Valid from create until destroy returns. */
typedef struct vl_tf_host {
  uint32_t abi_version; /* VL_TF_ABI_VERSION of the host */
  void* ctx;            /* opaque, passed back to log */
  /* [setup][loop] Reports a NUL-terminated message. The host copies it before returning; it never
   * calls back into the plugin. A plugin reports every VL_TF_ERROR/VL_TF_FATAL it returns through
   * this callback first (level VL_TF_LOG_ERROR), so that the host can name the cause. */
  void (*log)(void* ctx, int32_t level, const char* message);
} vl_tf_host;

/* One declared port. All strings are owned by the instance and valid until destroy.
 *   name       unique among the instance's ports, e.g. "joint_state"
 *   type_name  IDL type name as registered with Fast DDS, e.g. "vorloop::msg::JointState"
 *   direction  VL_TF_INPUT or VL_TF_OUTPUT
 *   max_size   outputs: the most CDR bytes step will write (the host's buffer size); inputs: 0 */
typedef struct vl_tf_port {
  const char* name;
  const char* type_name;
  int32_t direction;
  uint32_t max_size;
} vl_tf_port;

/* The CDR bytes of one input value (read-only, valid during the step call only). */
typedef struct vl_tf_input {
  const uint8_t* data;
  size_t size;
} vl_tf_input;

/* A host-owned buffer for one output value; the plugin writes at most `capacity` bytes and sets
 * `size` to the number written. `size` is 0 on entry. */
typedef struct vl_tf_output {
  uint8_t* data;
  size_t capacity;
  size_t size;
} vl_tf_output;

/* Arguments of one step. inputs[i] / outputs[i] belong to the instance's i-th declared input /
 * output port, counted separately, in the order of the ports array. */
typedef struct vl_tf_step_io {
  uint64_t run_id; /* the run, to be copied into output messages that carry one */
  uint64_t window; /* index k of the window just simulated */
  int64_t t_ns;    /* TF time argument: simulated start of window k, ns (spec 1.2 step 3) */
  const vl_tf_input* inputs;
  size_t n_inputs;
  vl_tf_output* outputs;
  size_t n_outputs;
} vl_tf_step_io;

/* The table a plugin exports. Static storage; never modified. */
typedef struct vl_tf_plugin {
  uint32_t abi_version; /* VL_TF_ABI_VERSION the plugin was compiled against */
  uint32_t struct_size; /* sizeof(vl_tf_plugin) in the plugin */
  const char* id;       /* unique, reverse-DNS style, e.g. "org.vorloop.tf.head_twist" */
  const char* version;  /* the plugin's own version, e.g. "1.0.0" */

  /* [setup] Creates an instance. `params` is the plugin's parameter mapping as YAML (JSON is valid
   * YAML) text, NUL-terminated, possibly empty; `params_origin` says where it came from
   * ("file:line") for messages. On failure: logs why, returns VL_TF_ERROR and leaves *instance
   * untouched. */
  vl_tf_status (*create)(const vl_tf_host* host, const char* params, const char* params_origin,
                         void** instance);

  /* [setup] The instance's ports, valid until destroy. Called once after create. */
  vl_tf_status (*get_ports)(void* instance, const vl_tf_port** ports, size_t* n_ports);

  /* [loop] Computes the outputs of window io->window+1 from the inputs of window io->window.
   * Must not allocate, block, lock or throw. Sets every outputs[i].size. */
  vl_tf_status (*step)(void* instance, const vl_tf_step_io* io);

  /* [setup] Destroys an instance created by create. */
  void (*destroy)(void* instance);
} vl_tf_plugin;

/* The one exported symbol. Returns the plugin's table, or NULL if it cannot work with a host of
 * `host_abi_version`. [setup], any thread, no side effects. */
typedef const vl_tf_plugin* (*vl_tf_entry_fn)(uint32_t host_abi_version);
VL_TF_EXPORT const vl_tf_plugin* vl_tf_entry(uint32_t host_abi_version);

#ifdef __cplusplus
} /* extern "C" */
#endif

#endif /* VORLOOP_TF_ABI_VORLOOP_TF_H */
