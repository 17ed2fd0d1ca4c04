// Helpers of a TF hot swap (TfChain::RequestSwap): checking a plugin file before it is loaded and
// running a plugin's first step with crash signals caught. See docs/control.md.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>

namespace vorloop::orchestrator {

/// What a swap asks for: replace the plugin of the TF named `tf` (the experiment config's plugin
/// name) by the library `plugin`, created with `params_yaml` (the old instance's params if unset).
struct SwapRequest {
  std::string tf;
  std::filesystem::path plugin;
  std::optional<std::string> params_yaml;
  std::string origin{"swap request"};  // who asked, for messages ("control topic", "watch")
};

/// One swap attempt, as summary.json lists it.
struct SwapRecord {
  uint64_t window{0};  ///< the window whose TF step was the new plugin's first (ok) or was asked
  std::string tf;
  std::string plugin;       ///< the file as given
  std::string sha256;       ///< of that file when it was loaded ("" if it could not be read)
  std::string params_yaml;  ///< the params the new instance is created with (for the recording)
  bool ok{false};
  std::string reason;         ///< why it was refused ("" if ok); what happened to the state if ok
  double load_ms{0.0};        ///< file check, SHA-256, dlopen of the copy, create (live runs:
                              ///< on a loader thread, not a stall of the loop)
  double prepare_ms{0.0};     ///< on the loop, between windows: port binding, state handover
  double first_step_ms{0.0};  ///< the guarded first step on the shadow inputs
  double apply_ms{0.0};       ///< in Run: shadow copies, first step, dropping the old instance
};

/// "" if `file` is a complete ELF shared object of this machine's class, else why not (no such
/// file, not a regular file, too short, no ELF magic, not ET_DYN, other class or byte order, or
/// its section header table runs past the end of the file: a library that is still being written
/// by the linker ends with that table, so a half-written file fails this check).
std::string CheckSharedObjectFile(const std::filesystem::path& file);

/// The size and modification time of a file, to see that a rebuild has finished (two equal
/// probes some time apart). nullopt if it cannot be read.
struct FileStamp {
  uintmax_t size{0};
  std::filesystem::file_time_type mtime{};
  bool operator==(const FileStamp&) const = default;
};
std::optional<FileStamp> StampOf(const std::filesystem::path& file);

/// Calls fn(ctx) with SIGSEGV, SIGBUS, SIGFPE and SIGILL caught on this thread (sigsetjmp /
/// siglongjmp, on an alternate signal stack so that a stack overflow is caught too). Returns 0
/// if fn returned, else the signal number; the previous handlers are restored either way.
/// After a signal, whatever fn was doing is abandoned mid-way: fn must not own resources that
/// need destructors, and the caller must treat the state fn touched as corrupt.
/// Threads: any; one guarded call at a time per thread. Not reentrant.
int RunGuarded(void (*fn)(void*), void* ctx);

/// "SIGSEGV" for SIGSEGV, etc.
std::string SignalName(int sig);

}  // namespace vorloop::orchestrator
