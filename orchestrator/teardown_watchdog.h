// Bounds the time a process may take to tear down once its results are complete.
//
// Fast DDS 2.9 was seen to deadlock inside this process's participant teardown after a completed
// run (docs/faults.md, 25 Dec): summary.json said "completed", and the orchestrator never
// exited. Once everything a run produces is written, the orchestrator arms this watchdog; if the
// teardown has not finished (Disarm) within the limit, the watchdog says so on stderr and ends
// the process with the run's own exit status.
#pragma once

#include <chrono>
#include <condition_variable>
#include <functional>
#include <mutex>
#include <string>
#include <thread>

namespace vorloop::orchestrator {

class TeardownWatchdog {
 public:
  /// `on_timeout(exit_code, message)` is called on the watchdog's thread; the default writes the
  /// message to stderr and calls _exit(exit_code).
  using Action = std::function<void(int exit_code, const std::string& message)>;
  explicit TeardownWatchdog(Action on_timeout = {});
  /// Joins the watchdog's thread (disarming it first).
  ~TeardownWatchdog();
  TeardownWatchdog(const TeardownWatchdog&) = delete;
  TeardownWatchdog& operator=(const TeardownWatchdog&) = delete;

  /// Starts the clock: the teardown that follows may take `limit`. `results` names what is
  /// complete already (for the message). Any thread; at most once.
  void Arm(std::chrono::milliseconds limit, int exit_code, const std::string& results);
  /// The teardown finished: the action will not run.
  void Disarm();

 private:
  Action on_timeout_;
  std::mutex mu_;
  std::condition_variable cv_;
  bool disarmed_{false};  // guarded by mu_
  std::thread thread_;
};

}  // namespace vorloop::orchestrator
