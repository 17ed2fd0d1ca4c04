#include "orchestrator/ssh_launcher.h"

#include <fcntl.h>
#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <stdexcept>

namespace vorloop::orchestrator {
namespace {

// The remote command's wrapper (POSIX sh; $1 = grace in tenths of a second, then the program and
// its arguments). A non-interactive shell gives background jobs /dev/null as stdin, so the real
// stdin is kept as fd 3 for the watcher. The watcher reads until EOF (ssh's stdin closed, or the
// connection dropped), then SIGTERM, SIGKILL after the grace. The wrapper exits with the
// program's status (128 + signal if a signal ended it), which ssh passes on as its own.
constexpr const char* kWrapper =
    "g=$1; shift\n"
    "exec 3<&0\n"
    "\"$@\" </dev/null 3<&- &\n"
    "p=$!\n"
    "( while read -r _; do :; done\n"
    "  kill -TERM \"$p\" 2>/dev/null\n"
    "  n=0\n"
    "  while kill -0 \"$p\" 2>/dev/null; do\n"
    "    if [ \"$n\" -ge \"$g\" ]; then kill -KILL \"$p\" 2>/dev/null; break; fi\n"
    "    sleep 0.1; n=$((n + 1))\n"
    "  done ) <&3 >/dev/null 2>&1 &\n"
    "w=$!\n"
    "exec 3<&-\n"
    "wait \"$p\"\n"
    "r=$?\n"
    "kill \"$w\" 2>/dev/null\n"
    "exit \"$r\"\n";

bool HasSpaceOrControl(const std::string& s) {
  for (const char c : s) {
    if (static_cast<unsigned char>(c) <= ' ' || c == 0x7f) return true;
  }
  return false;
}

}  // namespace

std::string ShellQuote(const std::string& s) {
  std::string out = "'";
  for (const char c : s) {
    if (c == '\'')
      out += "'\\''";
    else
      out += c;
  }
  out += "'";
  return out;
}

std::vector<std::string> SshArguments(const SshLaunchSpec& spec) {
  const SshTarget& t = spec.target;
  if (t.host.empty() || t.host[0] == '-' || HasSpaceOrControl(t.host) ||
      t.host.find('@') != std::string::npos) {
    throw std::invalid_argument("ssh host '" + t.host +
                                "': expected a host name or address (no user@, not starting "
                                "with '-', no spaces)");
  }
  if (!t.user.empty() &&
      (t.user[0] == '-' || HasSpaceOrControl(t.user) || t.user.find('@') != std::string::npos)) {
    throw std::invalid_argument("ssh user '" + t.user + "' for host '" + t.host +
                                "': expected a login name (no '@', not starting with '-')");
  }
  if (t.port < 1 || t.port > 65535) {
    throw std::invalid_argument("ssh port " + std::to_string(t.port) + " for host '" + t.host +
                                "': expected 1..65535");
  }
  if (t.connect_timeout_s < 1 || t.alive_interval_s < 1 || t.alive_count < 1) {
    throw std::invalid_argument("ssh to '" + t.host +
                                "': connect timeout, keepalive interval and count must be >= 1");
  }
  if (spec.remote_argv.empty() || spec.remote_argv[0].empty()) {
    throw std::invalid_argument("ssh to '" + t.host + "': no remote command");
  }
  std::vector<std::string> a = {
      "-F",
      "none",  // no user or system ssh_config: what runs is exactly what is written here
      "-T",
      "-x",
      "-a",
      "-e",
      "none",
      "-o",
      "BatchMode=yes",
      "-o",
      "StrictHostKeyChecking=yes",
      "-o",
      "PreferredAuthentications=publickey",
      "-o",
      "ControlMaster=no",
      "-o",
      "ControlPath=none",
      "-o",
      "LogLevel=ERROR",
      "-o",
      "ConnectTimeout=" + std::to_string(t.connect_timeout_s),
      "-o",
      "ServerAliveInterval=" + std::to_string(t.alive_interval_s),
      "-o",
      "ServerAliveCountMax=" + std::to_string(t.alive_count),
      "-p",
      std::to_string(t.port)};
  if (!t.known_hosts.empty()) {
    a.insert(a.end(), {"-o", "UserKnownHostsFile=" + t.known_hosts.string(), "-o",
                       "GlobalKnownHostsFile=/dev/null"});
  }
  if (!t.identity_file.empty()) {
    a.insert(a.end(), {"-o", "IdentitiesOnly=yes", "-i", t.identity_file.string()});
  }
  if (!t.user.empty()) a.insert(a.end(), {"-l", t.user});
  a.push_back("--");
  a.push_back(t.host);
  // ssh joins its command arguments with spaces and the remote login shell parses the result:
  // one string, every part quoted.
  const int64_t tenths = std::max<int64_t>(1, spec.stop_grace.count() / 100);
  std::string remote = "exec sh -c " + ShellQuote(kWrapper) + " vl-ssh " + std::to_string(tenths);
  for (const auto& arg : spec.remote_argv) {
    remote += ' ';  // not " " + ShellQuote(): g++ 12 -O3 -Wrestrict false positive
    remote += ShellQuote(arg);
  }
  a.push_back(remote);
  return a;
}

SshLauncher::SshLauncher(const SshLaunchSpec& spec)
    : host_(spec.target.host), log_(spec.log_file), stop_grace_(spec.stop_grace) {
  std::vector<std::string> ssh_args = SshArguments(spec);
  if (!spec.append_log) {
    // Truncated once here; ssh's stdout and stderr then both append (O_APPEND: neither
    // overwrites the other's lines).
    std::ofstream truncate(log_, std::ios::trunc);
    if (!truncate) {
      throw std::runtime_error("cannot create the ssh log '" + log_.string() + "' for host '" +
                               host_ + "': " + std::strerror(errno));
    }
  }
  int fds[2];
  if (::pipe2(fds, O_CLOEXEC) != 0) {
    throw std::runtime_error("pipe2 for ssh to '" + host_ + "' failed: " + std::strerror(errno));
  }
  // The read end becomes ssh's stdin (ChildSpec::stdin_fd); both ends are close-on-exec, so that
  // no other child of this process ever holds the write end and its closing is seen.
  stdin_write_ = fds[1];
  // Through bash's exec (same pid: the child's pid is ssh's own) for the PATH lookup of a bare
  // `ssh` executable name.
  transport::ChildSpec child;
  child.executable = "/bin/bash";
  child.args = {"-c", "exec \"$0\" \"$@\"", spec.target.ssh_executable.string()};
  child.args.insert(child.args.end(), ssh_args.begin(), ssh_args.end());
  child.stdin_fd = fds[0];
  child.stdout_file = log_;
  child.stderr_file = log_;
  child.append_output = true;
  try {
    ssh_ = std::make_unique<transport::ChildProcess>(child);
  } catch (...) {
    ::close(fds[0]);
    CloseStdin();
    throw;
  }
  ::close(fds[0]);
}

SshLauncher::~SshLauncher() {
  if (ssh_ && !ssh_->Poll()) Stop(stop_grace_ + std::chrono::seconds(5));
  CloseStdin();
}

void SshLauncher::CloseStdin() {
  if (stdin_write_ >= 0) {
    ::close(stdin_write_);
    stdin_write_ = -1;
  }
}

transport::ExitStatus SshLauncher::Stop(std::chrono::nanoseconds timeout) {
  CloseStdin();
  if (const auto st = ssh_->WaitFor(timeout)) return *st;
  return ssh_->Stop(std::chrono::seconds(2));
}

std::string SshLauncher::Describe(const transport::ExitStatus& status) const {
  std::string s = "ssh to " + host_ + " " + status.Describe();
  if (!status.signaled && status.code == 255) {
    s += " (ssh failed: connection, authentication or host key, or the remote program exited "
         "with 255; see " +
         log_.string() + ")";
  } else if (!status.signaled && status.code > 128 && status.code < 160) {
    const char* text = ::strsignal(status.code - 128);
    s += " (the remote program was killed by signal " + std::to_string(status.code - 128) + " (" +
         (text ? text : "?") + "))";
  }
  return s;
}

}  // namespace vorloop::orchestrator
