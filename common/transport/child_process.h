// Launching the servers of a run on this machine: fork/exec with an explicit argv, stdout/stderr
// redirected to files (the run directory), a pidfd to notice the child's exit at once, and
// kill-on-destruction so that no server outlives the object that started it.
//
// Threads: a ChildProcess is used by one thread. pidfd() may be polled from another thread
// (ProcessWatch does); only the owning thread reaps (Poll/Wait).
#pragma once

#include <sys/resource.h>
#include <sys/types.h>

#include <chrono>
#include <filesystem>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace vorloop::transport {

/// User and system CPU time, s.
struct CpuTimes {
  double user_s{0};
  double sys_s{0};
};
/// The CPU times of a getrusage/wait4 result.
CpuTimes CpuTimesOf(const rusage& ru);

/// How a child ended.
struct ExitStatus {
  bool signaled{false};
  int code{0};    // exit code if !signaled
  int signal{0};  // terminating signal if signaled
  // CPU time the child used (wait4's rusage: the child and the descendants it reaped), for the
  // run's summary. 0 for a child not reaped by Poll (e.g. an exec failure).
  CpuTimes cpu;
  bool ok() const { return !signaled && code == 0; }
  /// "exited with code 3" / "killed by signal 9 (Killed)"
  std::string Describe() const;
};

struct ChildSpec {
  std::filesystem::path executable;  // absolute, or relative to the current directory (no PATH)
  std::vector<std::string> args;     // argv[1..]; argv[0] is the executable
  int stdin_fd{-1};  // >= 0: becomes the child's stdin (dup2; the caller keeps and closes it)
  std::filesystem::path stdout_file;  // created/truncated; empty = inherit
  std::filesystem::path stderr_file;  // created/truncated; empty = inherit
  bool append_output{false};          // append to stdout_file/stderr_file instead of truncating
  std::vector<std::pair<std::string, std::string>> env;  // added to (or replacing in) our env
  /// The child gets SIGKILL if the thread that started it dies (PR_SET_PDEATHSIG): a crashed
  /// orchestrator leaves no orphans on this host, whatever DDS notices.
  bool kill_with_parent{true};
  /// The child leads a process group of its own (setpgid): a terminal's Ctrl-C, which signals
  /// the whole foreground group, then reaches only the parent, which stops the child cleanly.
  bool own_process_group{false};
  /// Non-empty: the child runs on these CPUs only (sched_setaffinity before exec; its threads
  /// inherit it). common/transport/cpu_placement.h.
  std::vector<int> cpus;
};

class ChildProcess {
 public:
  /// Starts the child. Throws std::runtime_error naming the executable and errno's text if the
  /// output files cannot be opened, fork fails, or exec fails (reported back through a pipe).
  explicit ChildProcess(const ChildSpec& spec);
  /// If still running: SIGTERM, up to `term_grace` for it to exit, then SIGKILL; always reaps.
  ~ChildProcess();
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;

  pid_t pid() const { return pid_; }
  /// Readable (POLLIN) once the child has exited; stays valid until destruction.
  int pidfd() const { return pidfd_; }
  const std::string& name() const { return name_; }

  /// Non-blocking: the exit status if the child has exited (reaping it), else nullopt.
  std::optional<ExitStatus> Poll();
  /// Waits up to `timeout` for the child to exit.
  std::optional<ExitStatus> WaitFor(std::chrono::nanoseconds timeout);
  /// What the kernel says the running child is doing (/proc/<pid>/stat), for reports:
  /// "stopped (SIGSTOP or a debugger)", "running", "sleeping", "in uninterruptible sleep (D)",
  /// or "" if it has exited or cannot be read.
  std::string RunState() const;
  /// Sends `sig` if the child has not been reaped yet.
  void Signal(int sig);
  /// SIGTERM, wait up to `grace`, then SIGKILL and wait. Returns the final status.
  ExitStatus Stop(std::chrono::nanoseconds grace = std::chrono::seconds(2));

 private:
  std::string name_;
  pid_t pid_{-1};
  int pidfd_{-1};
  std::optional<ExitStatus> status_;
};

}  // namespace vorloop::transport
