#include "common/transport/child_process.h"

#include <fcntl.h>
#include <linux/close_range.h>
#include <poll.h>
#include <sched.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <stdexcept>

extern char** environ;

namespace vorloop::transport {
namespace {

std::string ErrnoText(int err) { return std::string(std::strerror(err)); }

int OpenOutput(const std::filesystem::path& file, const std::string& what, bool append) {
  if (file.empty()) return -1;
  const int fd =
      ::open(file.c_str(), O_WRONLY | O_CREAT | (append ? O_APPEND : O_TRUNC) | O_CLOEXEC, 0644);
  if (fd < 0) {
    throw std::runtime_error("cannot open " + what + " file '" + file.string() +
                             "' for the child: " + ErrnoText(errno));
  }
  return fd;
}

ExitStatus FromWaitStatus(int wstatus) {
  ExitStatus s;
  if (WIFSIGNALED(wstatus)) {
    s.signaled = true;
    s.signal = WTERMSIG(wstatus);
  } else {
    s.code = WEXITSTATUS(wstatus);
  }
  return s;
}

// Writes errno into the pipe and exits; only async-signal-safe calls (we are between fork/exec).
[[noreturn]] void ChildFail(int pipe_fd, int err) {
  [[maybe_unused]] const ssize_t n = ::write(pipe_fd, &err, sizeof err);
  ::_exit(127);
}

}  // namespace

std::string ExitStatus::Describe() const {
  if (signaled) {
    const char* text = ::strsignal(signal);
    return "killed by signal " + std::to_string(signal) + " (" + (text ? text : "?") + ")";
  }
  return "exited with code " + std::to_string(code);
}

ChildProcess::ChildProcess(const ChildSpec& spec) : name_(spec.executable.filename().string()) {
  // Everything the child needs is prepared before fork: after fork only async-signal-safe calls.
  std::vector<std::string> argv_s;
  argv_s.push_back(spec.executable.string());
  argv_s.insert(argv_s.end(), spec.args.begin(), spec.args.end());
  std::vector<char*> argv;
  for (auto& a : argv_s) argv.push_back(a.data());
  argv.push_back(nullptr);

  std::vector<std::string> env_s;
  for (char** e = environ; *e != nullptr; ++e) {
    const std::string entry(*e);
    bool replaced = false;
    for (const auto& [k, v] : spec.env) replaced = replaced || entry.rfind(k + "=", 0) == 0;
    if (!replaced) env_s.push_back(entry);
  }
  for (const auto& [k, v] : spec.env) env_s.push_back(k + "=" + v);
  std::vector<char*> envp;
  for (auto& e : env_s) envp.push_back(e.data());
  envp.push_back(nullptr);

  cpu_set_t cpu_set;
  CPU_ZERO(&cpu_set);
  for (int c : spec.cpus) {
    if (c < 0 || c >= CPU_SETSIZE) {
      throw std::runtime_error("cannot start '" + spec.executable.string() + "': CPU " +
                               std::to_string(c) + " is out of range 0.." +
                               std::to_string(CPU_SETSIZE - 1));
    }
    CPU_SET(c, &cpu_set);
  }

  const int out_fd = OpenOutput(spec.stdout_file, "stdout", spec.append_output);
  int err_fd = -1;
  try {
    err_fd = OpenOutput(spec.stderr_file, "stderr", spec.append_output);
  } catch (...) {
    if (out_fd >= 0) ::close(out_fd);
    throw;
  }
  int pipe_fds[2];
  if (::pipe2(pipe_fds, O_CLOEXEC) != 0) {
    const int err = errno;
    if (out_fd >= 0) ::close(out_fd);
    if (err_fd >= 0) ::close(err_fd);
    throw std::runtime_error("pipe2 failed while starting '" + spec.executable.string() +
                             "': " + ErrnoText(err));
  }
  const pid_t parent = ::getpid();
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::close(pipe_fds[0]);
    if (spec.kill_with_parent) {
      if (::prctl(PR_SET_PDEATHSIG, SIGKILL) != 0) ChildFail(pipe_fds[1], errno);
      if (::getppid() != parent) ChildFail(pipe_fds[1], ESRCH);  // parent already gone
    }
    if (spec.own_process_group && ::setpgid(0, 0) != 0) ChildFail(pipe_fds[1], errno);
    if (!spec.cpus.empty() && ::sched_setaffinity(0, sizeof cpu_set, &cpu_set) != 0)
      ChildFail(pipe_fds[1], errno);
    if (spec.stdin_fd >= 0 && ::dup2(spec.stdin_fd, STDIN_FILENO) < 0)
      ChildFail(pipe_fds[1], errno);
    if (out_fd >= 0 && ::dup2(out_fd, STDOUT_FILENO) < 0) ChildFail(pipe_fds[1], errno);
    if (err_fd >= 0 && ::dup2(err_fd, STDERR_FILENO) < 0) ChildFail(pipe_fds[1], errno);
    // Nothing of ours but stdin/stdout/stderr reaches the program (a descriptor it needs is
    // passed as one of those: ChildSpec::stdin_fd). Fast DDS opens its shared-
    // memory lock files ("_el", "_sl") without O_CLOEXEC and holds flock()s on them; an inherited
    // descriptor shares the lock, so a server would keep its orchestrator's participant looking
    // alive to every other process after the orchestrator died (seen: each local server held
    // its orchestrator's 4 lock files).
    if (::close_range(3, ~0U, CLOSE_RANGE_CLOEXEC) != 0) ChildFail(pipe_fds[1], errno);
    ::execve(argv[0], argv.data(), envp.data());
    ChildFail(pipe_fds[1], errno);
  }
  const int fork_errno = errno;
  ::close(pipe_fds[1]);
  if (out_fd >= 0) ::close(out_fd);
  if (err_fd >= 0) ::close(err_fd);
  if (pid < 0) {
    ::close(pipe_fds[0]);
    throw std::runtime_error("fork failed while starting '" + spec.executable.string() +
                             "': " + ErrnoText(fork_errno));
  }
  // The pipe closes on a successful exec (CLOEXEC); otherwise it carries the child's errno.
  int child_errno = 0;
  ssize_t n;
  do {
    n = ::read(pipe_fds[0], &child_errno, sizeof child_errno);
  } while (n < 0 && errno == EINTR);
  ::close(pipe_fds[0]);
  if (n == static_cast<ssize_t>(sizeof child_errno)) {
    int ws = 0;
    ::waitpid(pid, &ws, 0);
    throw std::runtime_error("cannot execute '" + spec.executable.string() +
                             "': " + ErrnoText(child_errno));
  }
  pid_ = pid;
  // Via syscall(): glibc 2.36's <sys/pidfd.h> lacks C linkage for C++ callers.
  pidfd_ = static_cast<int>(::syscall(SYS_pidfd_open, pid, 0));
  if (pidfd_ < 0) {
    const int err = errno;
    ::kill(pid, SIGKILL);
    int ws = 0;
    ::waitpid(pid, &ws, 0);
    throw std::runtime_error("pidfd_open failed for '" + spec.executable.string() +
                             "': " + ErrnoText(err));
  }
}

ChildProcess::~ChildProcess() {
  if (pid_ > 0 && !status_) Stop(std::chrono::seconds(2));
  if (pidfd_ >= 0) ::close(pidfd_);
}

CpuTimes CpuTimesOf(const rusage& ru) {
  const auto seconds = [](const timeval& t) {
    return static_cast<double>(t.tv_sec) + 1e-6 * static_cast<double>(t.tv_usec);
  };
  return {seconds(ru.ru_utime), seconds(ru.ru_stime)};
}

std::optional<ExitStatus> ChildProcess::Poll() {
  if (status_) return status_;
  int ws = 0;
  rusage ru{};
  const pid_t r = ::wait4(pid_, &ws, WNOHANG, &ru);
  if (r == pid_) {
    status_ = FromWaitStatus(ws);
    status_->cpu = CpuTimesOf(ru);
  }
  return status_;
}

std::optional<ExitStatus> ChildProcess::WaitFor(std::chrono::nanoseconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  for (;;) {
    if (Poll()) return status_;
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
        deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) return std::nullopt;
    pollfd p{pidfd_, POLLIN, 0};
    ::poll(&p, 1, static_cast<int>(std::min<int64_t>(left.count() + 1, 60'000)));
  }
}

std::string ChildProcess::RunState() const {
  if (status_) return "";
  char path[64];
  std::snprintf(path, sizeof path, "/proc/%d/stat", static_cast<int>(pid_));
  const int fd = ::open(path, O_RDONLY | O_CLOEXEC);
  if (fd < 0) return "";
  char buf[512];
  const ssize_t n = ::read(fd, buf, sizeof buf - 1);
  ::close(fd);
  if (n <= 0) return "";
  buf[n] = '\0';
  // "pid (comm) S ...": comm may contain spaces and parentheses, the state follows the last ')'.
  const char* close = std::strrchr(buf, ')');
  if (close == nullptr || close[1] != ' ' || close[2] == '\0') return "";
  switch (close[2]) {
    case 'T':
    case 't':
      return "stopped (SIGSTOP or a debugger)";
    case 'R':
      return "running";
    case 'S':
    case 'I':
      return "sleeping";
    case 'D':
      return "in uninterruptible sleep (D)";
    case 'Z':
      return "exited (not yet reaped)";
  }
  return std::string("in state ") + close[2];
}

void ChildProcess::Signal(int sig) {
  if (!Poll()) ::kill(pid_, sig);
}

ExitStatus ChildProcess::Stop(std::chrono::nanoseconds grace) {
  Signal(SIGTERM);
  if (WaitFor(grace)) return *status_;
  Signal(SIGKILL);
  while (!WaitFor(std::chrono::seconds(10))) Signal(SIGKILL);
  return *status_;
}

}  // namespace vorloop::transport
