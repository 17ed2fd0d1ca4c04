// Control of a running experiment (docs/control.md): the loop's side (RunController, called by
// RunWindows between windows) and the requester's side (ListRuns, SendControl) of the control
// topics of idl/vorloop_control.idl, plus --watch-plugins.
//
// Threads: a RunController belongs to the loop thread. Between windows it takes what has arrived
// (non-blocking) and never writes anything that could wait for a reader (best-effort QoS
// "vl_control"). It blocks only while the run is paused, and then nothing is in flight: the
// participants wait for the next window and no barrier timeout runs.
#pragma once

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <ostream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "orchestrator/hot_swap.h"

namespace vorloop::orchestrator {

class TfChain;

/// The loop's hook (RunWindows): called on the loop thread.
class LoopControl {
 public:
  virtual ~LoopControl() = default;
  /// Before window k is sent to the participants. Returns false to end the run cleanly before
  /// window k (stop). May block while the run is paused.
  virtual bool BeforeWindow(uint64_t k) = 0;
  /// After window k's TFs and observers (swap outcomes of window k are known).
  virtual void AfterWindow(uint64_t /*k*/) {}
};

/// One control event of a run, for summary.json, the progress log and the recording.
struct ControlEvent {
  uint64_t window{0};   ///< the window at which it took effect
  std::string command;  ///< pause, resume, step, stop, swap
  std::string origin;   ///< "control topic" or "watch"
  bool ok{false};
  std::string detail;
  std::optional<SwapRecord> swap;  ///< for swaps
  double reply_ms{0.0};  ///< request received -> reply written (swaps: after the first step)
};

/// Where the control topics are: the control domain (default 0, or $VORLOOP_CONTROL_DOMAIN),
/// not the run's pid-derived domain, so that every run of the network segment is visible.
struct ControlTransport {
  int domain_id{0};
  std::filesystem::path profiles_xml;
  std::string participant_profile{"shm"};
};
/// The default control transport: domain from $VORLOOP_CONTROL_DOMAIN (0 if unset), the
/// given profiles file and participant profile.
ControlTransport DefaultControlTransport(const std::filesystem::path& profiles_xml,
                                         const std::string& participant_profile = "shm");

struct ControlOptions {
  bool topic{true};  ///< announce and take requests on the control topics
  ControlTransport transport;
  bool watch_plugins{false};  ///< swap in a loaded TF's .so when it is rebuilt
  bool start_paused{false};   ///< hold before the first window until a resume or step arrives
  std::chrono::milliseconds watch_period{std::chrono::milliseconds(200)};
  std::chrono::milliseconds announce_period{std::chrono::milliseconds(250)};
  uint64_t run_id{0};
  std::string run_name;
  std::filesystem::path run_dir;
  uint64_t windows{0};
  /// Called (loop thread) with the window the loop holds before, when a pause begins and then
  /// every `hold_period` while it lasts: keeps the DDS servers from ending by their idle backstop
  /// (LinkSet::Hold). Unset: nothing is held (in-process participants, unit tests).
  std::function<void(uint64_t)> hold;
  std::chrono::milliseconds hold_period{std::chrono::milliseconds(500)};
};

class RunController final : public LoopControl {
 public:
  /// Opens the control topics (if options.topic). Throws transport::DdsError.
  RunController(TfChain& tfs, ControlOptions options, std::ostream& log);
  ~RunController() override;

  bool BeforeWindow(uint64_t k) override;
  void AfterWindow(uint64_t k) override;
  /// Announces the run's final status ("completed", "stopped", "aborted") at window k.
  void Finish(const std::string& status, uint64_t k);
  /// [loop thread, the run over] Refuses the swaps whose plugin is still loading (waiting for
  /// the loader), so that summary.json lists them and their requesters get an answer.
  void RefuseLoadingSwaps(const std::string& status, uint64_t k);

  /// Called with every event as it happens (the recording's hook; none set by default).
  std::function<void(const ControlEvent&)> OnControlEvent;
  const std::vector<ControlEvent>& events() const { return events_; }
  /// summary.json's "control": {events (window, command, origin, ok, detail, reply_ms), poll_us
  /// (what BeforeWindow costs per window when not paused)}.
  nlohmann::json SummaryJson() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::vector<ControlEvent> events_;
};

// ---- The requester's side (the CLI) ----------------------------------------------------------

struct RunInfo {
  uint64_t run_id{0};
  std::string run_name, run_dir, host, status;
  int64_t pid{0};
  uint64_t window{0}, windows{0};
};

/// The runs announced on the control domain within `listen` (newest announcement per run).
std::vector<RunInfo> ListRuns(const ControlTransport& t, std::chrono::milliseconds listen);

struct ControlCommand {
  std::string run;      ///< run id, run name or run directory
  std::string command;  ///< pause, resume, step, stop, swap
  uint64_t steps{0};
  std::string tf, plugin;
  std::optional<std::string> params_yaml;
};

struct ControlResult {
  bool answered{false};  ///< false: no run answered within the timeout
  bool ok{false};
  uint64_t run_id{0}, window{0};
  std::string status, detail;
  double reply_ms{0.0};  ///< first request written -> reply taken
};

/// Sends `c` (repeated every 20 ms until answered) and waits up to `timeout` for the reply.
ControlResult SendControl(const ControlTransport& t, const ControlCommand& c,
                          std::chrono::milliseconds timeout);

}  // namespace vorloop::orchestrator
