// Where the brain and the body run: two server processes over Fast DDS (the default), or both
// engines inside the orchestrator's process (transport.mode: in-process; same BrainService and
// BodyService code as the servers, no DDS, for debugging and quick studies).
//
// Protocol for the loop (one thread): fill brain_input()/body_input() for window k, Step(k), then
// read brain_output()/body_output() of window k. A failed Step names the server and the window.
#pragma once

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>

#include "orchestrator/experiment_config.h"
#include "vorloop/vorloop_msgs.h"

namespace vorloop::orchestrator {

struct EngineStepResult {
  bool ok{true};
  std::string server;  // the failed server ("" if ok)
  std::string detail;  // complete message
  /// Wall time of the step (send -> both done) and the larger of the two servers' compute times.
  std::chrono::nanoseconds round_trip{0}, max_compute{0};
};

class Engines {
 public:
  virtual ~Engines() = default;
  virtual msg::BrainInput& brain_input() = 0;
  virtual msg::JointCommands& body_input() = 0;
  virtual EngineStepResult Step(uint64_t window) = 0;
  virtual const msg::BrainOutput& brain_output() const = 0;
  virtual const msg::JointState& body_output() const = 0;
  /// Ends the servers (Shutdown, then signals) and returns a line per server that misbehaved.
  virtual std::string Stop(const std::string& reason) = 0;
  /// Per-stage timings as a JSON object (empty object if there is nothing to report).
  virtual std::string TimingsJson() const = 0;
  /// "brain": config hash reported by the server, etc.
  virtual std::string BrainConfigHash() const = 0;
  virtual std::string BodyConfigHash() const = 0;
};

struct EngineOptions {
  uint64_t run_id{0};
  uint64_t seed{1};
  std::filesystem::path bin_dir;  // where brain_server and body_server are
  std::filesystem::path out_dir;  // run directory (server logs, final weights)
};

/// Starts the engines of `config` (for DDS: launches both servers and waits until they are ready).
/// Throws std::runtime_error with a complete message if they cannot be started.
std::unique_ptr<Engines> StartEngines(const ExperimentConfig& config, const EngineOptions& options);

}  // namespace vorloop::orchestrator
