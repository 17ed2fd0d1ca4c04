// The brain side of the lockstep protocol: one 10 ms window of the Network per StepRequest.
//
// Used by the brain server process (serve mode, over DDS) and by the orchestrator's in-process
// mode alike, so both run exactly the same code between the wire messages and the engine.
//
//   BrainInput{window k}:  devices[i] = {device name, one rate (Hz) per source}: the rates held
//                          during window k (docs/model.md §6.5; devices not listed keep their last
//                          rates, 0 Hz initially); spikes[j] = {tick within the window 0..steps-1,
//                          pop, index}: a parrot spike emitted in that step.
//   BrainOutput{window k}: per population, the spikes emitted in window k as parallel sequences
//                          (tick = step within the window, 0..steps-1, the spike time being
//                          (k·steps + tick + 1)·h); the read-outs sampled at the end of window k;
//                          plastic-weight statistics if BrainInput.weight_stats asked for them.
//
// State (checkpoint/resume): between two windows SaveState writes everything the service and its
// network carry to the next window; LoadState on a service built from the same config (and seed)
// installs it, after which the service expects the saved next window and continues
// bit-identically. The device rates live in the network, so a resumed run keeps the saved rates
// for devices a BrainInput does not list.
//
// Threads: one thread at a time. Served over DDS, Step() runs in Fast DDS's receive thread and
// SaveState/LoadState in the Serve thread, never at once (common/transport/step_server.h,
// "Threads"). Step() does not throw and, once the output's sequences have grown to
// their largest size, does not allocate (failures build a message, which allocates).
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "brain_server/network.h"
#include "vorloop/vorloop_msgs.h"

namespace vorloop::brain {

class BrainService {
 public:
  /// Loads the network config (throws ConfigError with file:line:key) and builds the network;
  /// `seed` overrides the config's seed.
  BrainService(const std::filesystem::path& config, std::optional<uint64_t> seed);
  /// The same from the config's text (an attached server gets it in the join handshake);
  /// `source_name` stands in for the file name in messages. Builds the same network and reports
  /// the same config_sha256 as the file with this text.
  BrainService(std::string_view config_text, const std::string& source_name,
               std::optional<uint64_t> seed);

  /// config_sha256() of a service built from `config_text` with `seed`.
  static std::string ConfigSha256(std::string_view config_text, uint64_t seed);

  /// Simulates window `window` (must equal the next window) of `duration_ns` (must equal
  /// window_ns()) with `in`; fills `*out` except run_id and window. Returns STEP_OK, or
  /// STEP_HANDLER_FAILED with *detail naming the bad field.
  msg::StepStatus Step(uint64_t window, uint64_t duration_ns, const msg::BrainInput& in,
                       msg::BrainOutput* out, std::string* detail);

  /// The brain's window: steps_per_window steps of h, in ns.
  int64_t window_ns() const;
  /// The window the next Step must simulate (0 initially).
  uint64_t next_window() const;

  /// Appends the complete state (section "brain.service": the config hash, the next window, then
  /// the network's section). Allocates; call between windows.
  void SaveState(state::StateWriter& w) const;
  /// Reads a state written by SaveState of a service of the same config and seed. The whole state
  /// is parsed and checked before anything changes: a state of another config (config_sha256,
  /// sizes, layout), a truncated or corrupt one throws state::StateError naming the field and
  /// leaves the service as it was. Reads exactly this section; the caller checks that nothing
  /// follows (StateReader::ExpectEnd) if the state is a whole file.
  void LoadState(state::StateReader& r);

  /// Writes the final plastic weights (weights_<projection>.bin: float64 in CSR order, with a
  /// JSON side file giving pre/post sizes) into `dir`.
  void WriteWeights(const std::filesystem::path& dir) const;

  const std::string& config_sha256() const { return config_sha256_; }
  uint64_t seed() const { return spec_seed_; }
  const Network& network() const { return *network_; }

 private:
  /// Mean/min/max of every plastic projection's weights per half of its post population.
  /// Allocates (names); called once per trial at most.
  void AppendWeightStats(msg::BrainOutput* out) const;

  void Build(NetworkSpec spec, std::optional<uint64_t> seed, const std::string& text_sha256);

  std::string config_sha256_;
  uint64_t spec_seed_{0};
  std::unique_ptr<Network> network_;
  std::vector<std::string> population_names_;
};

}  // namespace vorloop::brain
