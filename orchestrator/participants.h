// The participants of a run: launched (how each process comes to exist) and linked (how window
// k's messages go and come back), then stepped together.
//
//   launcher local      -> a child process (brain_server/body_server --serve) -> link dds
//   launcher attach     -> a server started by hand (--serve --attach), found
//                          in the lobby and joined (orchestrator/attach.h)    -> link dds
//   launcher in-process -> the engine in this process                           -> link in-process
//
// LinkSet::Step(k) publishes the step of every DDS link, simulates the in-process links while the
// servers compute, then waits at the barrier for every DDS reply. The first failure names the
// participant, the window and the cause; the run then stops every other participant.
//
// Threads: the orchestrator's loop thread (the barrier has a helper thread of its own that only
// watches child processes).
#pragma once

#include <chrono>
#include <cstdint>
#include <exception>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "common/transport/child_process.h"
#include "common/transport/shm_cleanup.h"
#include "orchestrator/experiment_config.h"
#include "orchestrator/link.h"

namespace vorloop::transport {
class Barrier;
class Participant;
template <class Msg>
class Writer;
}  // namespace vorloop::transport
namespace rosgraph_msgs::msg {
class Clock;
}  // namespace rosgraph_msgs::msg

namespace vorloop::orchestrator {

struct LinkStepResult {
  bool ok{true};
  std::string participant;  // the failed participant ("" if ok)
  std::string detail;       // complete message
  /// Wall time of the step (send -> all done) and the compute on its critical path: the larger of
  /// the in-process engines' sum (they run one after the other) and the slowest server's.
  std::chrono::nanoseconds round_trip{0}, max_compute{0};
};

struct LaunchOptions {
  uint64_t run_id{0};
  uint64_t seed{1};
  std::filesystem::path bin_dir;  // where brain_server and body_server are
  std::filesystem::path out_dir;  // run directory (server logs, final weights)
  bool append_logs{false};        // a resumed run appends to the server logs
  /// Replay (orchestrator/replay.h): returns the link that stands in for a participant, or nullptr
  /// to launch it as configured.
  std::function<std::unique_ptr<Link>(const ParticipantSpec&)> replace;
};

/// Sees every window's messages right after LinkSet::Step completed it: each link's input is then
/// what was sent for that window (window and run_id set) and its output the reply. The recorder
/// (orchestrator/recording/) and the replay check (orchestrator/replay.h) are taps. A tap throws
/// std::runtime_error to end the run.
class StepTap {
 public:
  virtual ~StepTap() = default;
  virtual void AfterStep(uint64_t window, const std::vector<Link*>& links) = 0;
  /// Called in the next LinkSet::Step while the servers compute (after its Send, before any
  /// in-process engine steps): the links' outputs are still those of the window AfterStep saw,
  /// their inputs already the next window's. A tap may do its heavy work here, off the loop's
  /// critical path (the recorder does). Throwing ends the run like a throw from AfterStep.
  virtual void Meanwhile() {}
};

class LinkSet {
 public:
  /// Launches every participant of `config` and waits until all are ready. Throws
  /// std::runtime_error naming the participant (and its log file) if one cannot be started.
  LinkSet(const ExperimentConfig& config, const LaunchOptions& options);
  /// For tests: the given links, stepped in order (no DDS, no processes).
  explicit LinkSet(std::vector<std::unique_ptr<Link>> local_links);
  ~LinkSet();
  LinkSet(const LinkSet&) = delete;
  LinkSet& operator=(const LinkSet&) = delete;

  const std::vector<Link*>& links() const { return view_; }
  /// The participant called `name`, or nullptr.
  Link* Find(const std::string& name) const;
  /// The first participant with role `role`, or nullptr.
  Link* FindRole(const std::string& role) const;

  /// Taps called after every successful Step, in the order added (not owned; nullptr ignored).
  void AddTap(StepTap* tap) {
    if (tap != nullptr) taps_.push_back(tap);
  }

  /// Advances every participant through window `window` (consecutive from next_window()).
  /// `meanwhile` (may be empty) runs once the servers have their step and before the in-process
  /// engines step and the replies are awaited, i.e. while the servers compute: the links still
  /// hold the previous window's outputs and this window's inputs. An exception it throws is
  /// rethrown after the window is complete, so the barrier is never left with a window in
  /// flight; if the window failed too, the failure is returned with that exception's message
  /// appended to its detail.
  LinkStepResult Step(uint64_t window, const std::function<void()>& meanwhile = {});
  uint64_t next_window() const { return next_window_; }
  /// After the participants' states were loaded: the next Step is `window`.
  void ResumeAt(uint64_t window);
  /// While the loop is paused before `window` (= next_window()): keeps the DDS servers from
  /// ending by their idle backstop (transport::Barrier::Hold). Call at least every second.
  void Hold(uint64_t window);

  /// Ends the participants (Shutdown over DDS, then their final files, then the processes);
  /// returns a line per participant that misbehaved ("" if all ended cleanly).
  std::string Stop(const std::string& reason);
  /// Per-stage barrier timings as a JSON object ("{}" without DDS links).
  std::string TimingsJson() const;
  /// CPU time of each local participant's process (s), known once Stop() has reaped it.
  struct ProcessCpu {
    std::string name;
    transport::CpuTimes cpu;
  };
  const std::vector<ProcessCpu>& process_cpu() const { return process_cpu_; }
  /// The DDS domain of the run, -1 without DDS links.
  int domain_id() const { return domain_id_; }

 private:
  /// The constructor's work; if it throws, the constructor ends what it started (TearDown).
  void Start(const ExperimentConfig& config, const LaunchOptions& options);
  /// shm_owned_ := what this process (if it has a participant) and the live servers own in
  /// /dev/shm now.
  void RecordOwnedShm();
  /// Ends the links (reaping their servers), then the participant; removes the Fast DDS files
  /// of shm_owned_ that nobody uses any more if a server was killed.
  void TearDown();
  /// `detail` of a failure of `server`, with the host of an attached server appended.
  std::string WithHost(const std::string& server, const std::string& detail) const;
  /// Step without the rethrow: an exception of `meanwhile` is stored in *meanwhile_error.
  LinkStepResult StepAll(uint64_t window, const std::function<void()>& meanwhile,
                         std::exception_ptr* meanwhile_error);

  // Declared before everything that holds its readers and writers: if the constructor throws,
  // the members are destroyed in reverse order without ~LinkSet, and a DDS link destroyed after
  // the participant deletes readers that delete_contained_entities() freed already (a segfault
  // in Fast DDS's delete_datareader instead of the start-up failure's report).
  std::unique_ptr<transport::Participant> participant_;
  // rt/clock (ROS 2 /clock): the simulated time after every completed window, for outside tools.
  std::unique_ptr<transport::Writer<rosgraph_msgs::msg::Clock>> clock_writer_;
  std::unique_ptr<rosgraph_msgs::msg::Clock> clock_;
  std::vector<std::unique_ptr<Link>> links_;
  // Local servers started before the participant, until their links take them (Start).
  std::map<std::string, std::unique_ptr<transport::ChildProcess>> launched_;
  std::vector<Link*> view_;
  std::vector<Link*> local_;  // stepped in this thread
  std::vector<StepTap*> taps_;
  std::unique_ptr<transport::Barrier> barrier_;  // over the DDS links, if any
  uint64_t window_ns_{10'000'000};
  uint64_t next_window_{0};
  bool stopped_{false};
  std::vector<ProcessCpu> process_cpu_;  // filled by Stop()
  int domain_id_{-1};                    // of the DDS participants, -1 without DDS links
  bool server_killed_{false};            // a server process ended by a signal (see ~LinkSet)
  // The Fast DDS files that this process and its servers owned once all were ready (~LinkSet).
  std::vector<transport::ShmFile> shm_owned_;
};

/// The DDS lease (participant and liveliness, ms) of a run with this barrier timeout: longer than
/// the timeout, so that a peer frozen for less than the timeout is waited for.
int64_t PeerLeaseMs(int64_t barrier_timeout_ms);

}  // namespace vorloop::orchestrator
