// The transfer functions of a run: plugins loaded in config order, their ports bound to the
// participants' messages by port name and IDL type name (no fixed set of streams):
//
//   input port of type T  <- the output of the participant that publishes T (its window-k result)
//   output port of type U -> merged into the input of the participant that reads U (window k+1)
//
// A port binds to the one participant whose output type (inputs) or accepted input type (outputs)
// equals the port's type; if several qualify, or to choose explicitly, the config's
// `bind: {port: participant}` names it. Every mismatch is refused at start-up naming the plugin,
// the port, its type and the candidates.
// Run() encodes each bound participant output once, steps every plugin in order and merges its
// outputs. No plugin reads another's output of the same window (docs/model.md §1.2: their order
// is irrelevant).
//
// Hot swap (docs/control.md): a swap is begun between two windows (BeginSwap), loaded from a
// private copy and created on any thread (Load: the slow part, a dlopen can take hundreds of ms
// when the disk is busy, so a live run does it off the loop thread), and adopted between two
// later windows (AdoptSwap: ports checked against the running instance, bound, handed its state);
// the next Run() steps it first on a shadow copy of the inputs with crash signals caught and, if
// that step succeeds, uses its outputs and drops the old instance; otherwise the old one is
// stepped as if nothing happened. A library is unloaded when its last instance is gone.
//
// Threads: the orchestrator's loop thread only, except Load. Run() does not throw; after the first
// window it does not allocate unless message sizes grow (decoding into reused message objects) or a
// swap is pending.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "orchestrator/experiment_config.h"
#include "orchestrator/hot_swap.h"
#include "orchestrator/link.h"
#include "transfer_functions/host/plugin_host.h"

namespace vorloop::orchestrator {

struct DeferredLog;  // tf_chain.cpp

class TfChain {
 public:
  /// Loads, creates and binds every plugin against `links`. Throws tf::PluginError naming the
  /// plugin (and port).
  TfChain(const std::vector<PluginSpec>& plugins, const std::vector<Link*>& links,
          tf::LogSink log = tf::LogToStderr);

  /// Evaluates all TFs on window `window`'s outputs at TF time `t_ns` (docs/model.md §1.2: the
  /// start of that window) and writes the inputs of window + 1 into the links. Returns false
  /// with error() naming the plugin, the window and the cause.
  [[nodiscard]] bool Run(uint64_t run_id, uint64_t window, int64_t t_ns);

  const std::string& error() const { return error_; }
  std::size_t size() const { return entries_.size(); }
  /// "name (id version)" of every plugin, for summary.json.
  std::vector<std::string> Describe() const;
  /// "plugin.port -> participant (type)" for every binding, for summary.json and messages.
  std::vector<std::string> DescribeBindings() const;

  /// The TFs' states for a checkpoint: one entry per plugin (empty bytes for a stateless one).
  /// Throws std::runtime_error naming every plugin whose state cannot be saved (it keeps state
  /// but has no state extension, or its save failed).
  std::vector<std::vector<uint8_t>> SaveStates() const;
  /// The plugins whose state cannot be saved (no state extension, not declared stateless), as
  /// "'name' (id), ..."; empty if every plugin can be checkpointed.
  std::string UncheckpointablePlugins() const;
  /// Restores what SaveStates returned. Throws naming the plugin.
  void LoadStates(const std::vector<std::vector<uint8_t>>& states);
  const std::vector<std::string>& names() const { return names_; }

  /// The loading phase of a swap: everything it needs from the chain is copied in by BeginSwap,
  /// so that Load touches nothing of the chain and may run on another thread.
  struct SwapLoad {
    std::size_t entry{0};
    std::string running_ports;  // of the running instance, for the port check
    std::string origin;
    std::shared_ptr<DeferredLog> log;  // the new instance's log: buffered until adopted
    SwapRecord record;                 // tf, plugin, params; Load adds sha256, load_ms, a refusal
    std::filesystem::path file;
    std::shared_ptr<const tf::PluginLibrary> library;
    std::unique_ptr<tf::PluginInstance> instance;
  };
  /// [loop thread, between windows] Begins replacing TF `request.tf` by `request.plugin`.
  /// nullopt if refused at once (no such TF, or a swap of it is already loading or pending; the
  /// refusal is listed in swaps() and given to the listener), else the work for Load and then
  /// AdoptSwap. Never throws.
  std::optional<SwapLoad> BeginSwap(const SwapRequest& request, uint64_t window);
  /// [any thread] Checks the file (ELF), hashes it, loads a private copy, creates the instance
  /// and compares its ports with the running one's; a failure is kept in `s` for AdoptSwap to
  /// report. Touches no state of the chain. Never throws.
  static void Load(SwapLoad& s);
  /// [loop thread, between windows] Completes a loaded swap: refuses it (false: the reason is in
  /// swaps() and given to the listener) or makes it pending for `window`, the window whose Run()
  /// tries the new plugin first (true). Never throws.
  bool AdoptSwap(SwapLoad s, uint64_t window);
  /// [loop thread, between windows] BeginSwap, Load and AdoptSwap in one go (replay, tests):
  /// the loading stalls the caller.
  bool RequestSwap(const SwapRequest& request, uint64_t window);
  /// [between windows, the loop paused before the pending swap's window k] Decides the pending
  /// swap of TF `tf` now instead of in Run(k): a throwaway instance of the new plugin (created
  /// and handed the state like the pending one) steps, crash signals caught, on copies of the
  /// inputs of window k-1, the last one Run() evaluated; its outputs and the instance are thrown
  /// away. A failure refuses the swap (listener, swaps()); a success reports it accepted for
  /// window k (ok, listener) and Run(k) applies it, its first step again guarded (should that
  /// still fail, the record becomes a refusal and the listener is told again). Returns false if
  /// nothing could be decided now (no swap pending for `tf`, or Run() has not evaluated window
  /// k-1, e.g. before the first window): the swap is then decided by its first step as usual.
  bool DecideSwapNow(const std::string& tf, uint64_t run_id);
  /// Every swap attempt so far, in order, with its outcome (pending ones not yet).
  const std::vector<SwapRecord>& swaps() const { return swaps_; }
  /// Called (loop thread) with each swap outcome, refusals included, as soon as it is known.
  void set_swap_listener(std::function<void(const SwapRecord&)> f) { on_swap_ = std::move(f); }
  /// The library file currently loaded for TF `i` (config order), for --watch-plugins.
  const std::filesystem::path& library_file(std::size_t i) const {
    return entries_[i].instance->library().file();
  }

 private:
  struct Entry {
    std::unique_ptr<tf::PluginInstance> instance;
    std::string params_yaml;
    std::vector<tf::PortBinding> in, out;  // as bound, for a swapped-in instance
    std::vector<std::size_t> inputs;       // per bound input: index into sources_
    std::vector<std::size_t> outputs;      // per bound output: index into sinks_
    std::vector<std::string> output_types;
  };
  std::vector<Entry> entries_;
  std::vector<std::string> names_;
  std::vector<std::string> bindings_;
  std::vector<Link*> sources_;  // links whose output some TF reads
  std::vector<Link*> sinks_;    // links whose input some TF writes
  std::vector<std::vector<uint8_t>> source_cdr_;
  std::vector<std::span<const uint8_t>> inputs_scratch_;
  std::string error_;

  struct PendingSwap {
    std::size_t entry;
    std::unique_ptr<tf::PluginInstance> instance;
    std::string params_yaml;
    SwapRecord record;
    std::shared_ptr<const tf::PluginLibrary> library;  // for DecideSwapNow's throwaway instance
    std::string origin;
    std::optional<std::vector<uint8_t>> state;  // handed over (if both have the extension)
    std::optional<std::size_t> accepted;        // DecideSwapNow: its record's index in swaps_
  };
  void Finish(SwapRecord record);
  // Steps entry e's pending instance on a copy of its inputs; true if it replaced the old one.
  bool TryPending(std::size_t e, uint64_t run_id, uint64_t window, int64_t t_ns);
  tf::LogSink log_;
  std::vector<PendingSwap> pending_;
  std::vector<std::size_t> loading_;  // entries with a swap begun but not adopted yet
  // The last window Run() evaluated: source_cdr_ still holds its inputs (for DecideSwapNow).
  bool has_last_{false};
  uint64_t last_window_{0};
  int64_t last_t_ns_{0};
  std::vector<SwapRecord> swaps_;
  std::function<void(const SwapRecord&)> on_swap_;
};

}  // namespace vorloop::orchestrator
