#include "orchestrator/teardown_watchdog.h"

#include <unistd.h>

#include <utility>

namespace vorloop::orchestrator {

namespace {

void WriteAndExit(int exit_code, const std::string& message) {
  // write(2) and _exit(2): the main thread may hold any lock, stdio's included.
  const std::string line = message + "\n";
  [[maybe_unused]] const ssize_t n = ::write(STDERR_FILENO, line.data(), line.size());
  ::_exit(exit_code);
}

}  // namespace

TeardownWatchdog::TeardownWatchdog(Action on_timeout)
    : on_timeout_(on_timeout ? std::move(on_timeout) : Action(WriteAndExit)) {}

TeardownWatchdog::~TeardownWatchdog() {
  Disarm();
  if (thread_.joinable()) thread_.join();
}

void TeardownWatchdog::Arm(std::chrono::milliseconds limit, int exit_code,
                           const std::string& results) {
  std::lock_guard<std::mutex> lock(mu_);
  if (thread_.joinable() || disarmed_) return;
  thread_ = std::thread([this, limit, exit_code, results] {
    std::unique_lock<std::mutex> l(mu_);
    if (cv_.wait_for(l, limit, [this] { return disarmed_; })) return;
    l.unlock();
    on_timeout_(exit_code,
                "orchestrator: the run's results are complete (" + results +
                    "), but tearing down its DDS participants did not finish within " +
                    std::to_string(limit.count()) +
                    " ms (a Fast DDS 2.9 deadlock, docs/faults.md); exiting with status " +
                    std::to_string(exit_code) +
                    " without waiting. Fast DDS files of this process may be left in /dev/shm "
                    "(`fastdds shm clean` removes them).");
  });
}

void TeardownWatchdog::Disarm() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    disarmed_ = true;
  }
  cv_.notify_all();
}

}  // namespace vorloop::orchestrator
