/* vorloop transfer-function plugin ABI, version 1.1 (C, C99 or later; also valid C++).
 *
 * A transfer function (TF) is a shared library that exports exactly one symbol, `vl_tf_entry`,
 * which returns a static table of function pointers (vl_tf_plugin). The host (the orchestrator)
 * creates instances from it, asks each instance which ports it has, binds them by name and IDL type
 * name once, and then calls `step` once per co-simulation window with the inputs of the window that
 * has just been simulated; the outputs are applied during the next window (one-window latency,
 * docs/model.md §1.2).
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
 * Versioning. A version is a major and a minor number packed into one uint32_t by
 * VL_TF_ABI_MAKE_VERSION: the major in the low 16 bits, the minor in the high 16 bits. The major
 * is in the low bits so that the value 1, which is what every plugin built against ABI 1.0 (when
 * there was no minor) stores, still reads as 1.0.
 *   - The major changes on every incompatible change. The host refuses a plugin of another major,
 *     naming both versions.
 *   - A minor only adds: new fields at the end of vl_tf_plugin (found through struct_size, never
 *     by the minor), new extensions (found through get_extension by id) and new constants. The
 *     host accepts a plugin of its major and any minor, older or newer: it never reads a table
 *     field beyond the plugin's struct_size, and it only asks for extensions it knows.
 * History: 1.0 the table up to `destroy`. 1.1 adds `get_extension` and the extensions
 * "org.vorloop.tf.state/1" and "org.vorloop.tf.stateless/1".
 */
#ifndef VORLOOP_TF_ABI_VORLOOP_TF_H
#define VORLOOP_TF_ABI_VORLOOP_TF_H

#include <stddef.h>
#include <stdint.h>

#define VL_TF_ABI_MAKE_VERSION(major, minor) (((uint32_t)(minor) << 16) | (uint32_t)(major))
#define VL_TF_ABI_MAJOR_OF(version) (((uint32_t)(version)) & 0xFFFFu)
#define VL_TF_ABI_MINOR_OF(version) ((uint32_t)(version) >> 16)
#define VL_TF_ABI_VERSION_MAJOR 1u
#define VL_TF_ABI_VERSION_MINOR 1u
/* The version of this header, as stored in vl_tf_plugin.abi_version. */
#define VL_TF_ABI_VERSION VL_TF_ABI_MAKE_VERSION(VL_TF_ABI_VERSION_MAJOR, VL_TF_ABI_VERSION_MINOR)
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
  /* The version the host speaks with this plugin: the host's VL_TF_ABI_VERSION, or the plugin
   * table's abi_version if that has the lower minor (a 1.0 plugin still sees 1). A plugin may use
   * host features of a minor only if this minor is at least that high. */
  uint32_t abi_version;
  void* ctx; /* opaque, passed back to log */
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
  int64_t t_ns; /* TF time argument: simulated start of window k, ns (docs/model.md §1.2 step 3) */
  const vl_tf_input* inputs;
  size_t n_inputs;
  vl_tf_output* outputs;
  size_t n_outputs;
} vl_tf_step_io;

/* The table a plugin exports. Static storage; never modified. */
typedef struct vl_tf_plugin {
  uint32_t abi_version; /* VL_TF_ABI_VERSION the plugin was compiled against */
  uint32_t struct_size; /* sizeof(vl_tf_plugin) in the plugin: says which fields below exist */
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

  /* ---- Since 1.1. The host reads a field below only if struct_size covers all of it. ---- */

  /* [setup] Returns the plugin's table for the extension `id` (NUL-terminated, never NULL), a
   * pointer to static storage valid until the library is unloaded, or NULL if the plugin does not
   * implement that extension (the answer for every id it does not know). The same for every
   * instance; no side effects; may be called from any thread and before any create. May be NULL:
   * the plugin has no extensions. */
  const void* (*get_extension)(const char* id);
} vl_tf_plugin;

/* struct_size of a 1.0 table (everything up to and including destroy). The host refuses shorter
 * tables. */
#define VL_TF_PLUGIN_SIZE_1_0 offsetof(vl_tf_plugin, get_extension)

/* The one exported symbol. Returns the plugin's table, or NULL if it cannot work with a host of
 * ABI major `host_abi_major`. The host passes VL_TF_ABI_VERSION_MAJOR, which is also
 * VL_TF_ABI_MAKE_VERSION(major, 0): a 1.0 host passed its VL_TF_ABI_VERSION, 1, so 1.0 plugins
 * that compare the argument with 1 keep working. New plugins compare
 * VL_TF_ABI_MAJOR_OF(host_abi_major) with VL_TF_ABI_VERSION_MAJOR and refuse nothing else; the
 * host's minor is in vl_tf_host.abi_version. [setup], any thread, no side effects. */
typedef const vl_tf_plugin* (*vl_tf_entry_fn)(uint32_t host_abi_major);
VL_TF_EXPORT const vl_tf_plugin* vl_tf_entry(uint32_t host_abi_major);

/* ============================================================================================
 * Extensions (since 1.1)
 *
 * An extension is a versioned id string and a C table of functions; the plugin returns the table
 * from get_extension(id). An incompatible change of an extension gets a new id ("/2"); a plugin
 * may implement several versions. Ids under "org.vorloop." are reserved for this header.
 * ============================================================================================ */

/* A host-provided byte sink (as CLAP's clap_ostream). */
typedef struct vl_tf_ostream {
  void* ctx; /* opaque, passed back to write */
  /* Appends `size` bytes from `data` (which may be NULL if size is 0). Returns `size` if all were
   * taken, or -1 if none were (the host is out of memory); it never takes part of them. */
  int64_t (*write)(void* ctx, const void* data, uint64_t size);
} vl_tf_ostream;

/* ---- "org.vorloop.tf.state/1": save and restore an instance's state between windows ----
 *
 * For plugins whose outputs depend on earlier windows (filters, integrators, counters, random
 * generators). The host saves the state of every instance at a checkpoint and restores it into a
 * fresh instance created with the same params; from then on, given the same inputs, that instance
 * must produce bit-identical outputs to the one that was saved. The bytes are the plugin's own
 * format: include a format tag so that load_state can refuse foreign, truncated or corrupt bytes.
 * They are meant for the same plugin version on the same kind of machine; a plugin that wants to
 * read older formats can, but need not. */
#define VL_TF_EXT_STATE "org.vorloop.tf.state/1"

typedef struct vl_tf_state_extension {
  /* [setup] Writes the instance's whole state to `stream`, possibly in several writes, possibly
   * none (then the state is empty). Only between steps. On failure (including a write that returned
   * -1): logs why, returns VL_TF_ERROR; the instance is unchanged. */
  vl_tf_status (*save_state)(void* instance, const vl_tf_ostream* stream);

  /* [setup] Replaces the instance's state with `bytes` (read-only, valid during the call only;
   * `bytes` may be NULL if `size` is 0), as written by save_state of an instance of the same plugin
   * created with the same params. Only between steps. If the bytes are not such a state (wrong
   * format, truncated, trailing bytes, other params): logs why and returns VL_TF_ERROR, leaving the
   * instance's state as it was; so check everything before changing anything. Never reads outside
   * bytes[0, size). */
  vl_tf_status (*load_state)(void* instance, const uint8_t* bytes, size_t size);
} vl_tf_state_extension;

/* ---- "org.vorloop.tf.stateless/1": the plugin keeps no state between steps ----
 *
 * A declaration, not functions: every step's outputs depend only on the params given to create
 * and on that step's io, never on earlier steps. A checkpoint then needs nothing from the plugin.
 * get_extension returns a pointer to a static vl_tf_stateless_extension; the host only checks it
 * for NULL. A plugin implements either this or VL_TF_EXT_STATE, not both (the host refuses it).
 * A plugin with neither (every 1.0 plugin) has unknown state: a host that needs to checkpoint must
 * refuse it, naming it. */
#define VL_TF_EXT_STATELESS "org.vorloop.tf.stateless/1"

typedef struct vl_tf_stateless_extension {
  uint32_t reserved; /* 0; C has no empty structs */
} vl_tf_stateless_extension;

#ifdef __cplusplus
} /* extern "C" */
#endif

#endif /* VORLOOP_TF_ABI_VORLOOP_TF_H */
