// The `ssh` launcher: starts a server on another host with the OpenSSH client and keeps it tied to
// this orchestrator (docs/multihost_performance.md, "ssh launcher").
//
//   ssh -F none -T -o BatchMode=yes -o StrictHostKeyChecking=yes -o UserKnownHostsFile=K
//       -i KEY -p PORT -l USER HOST  sh -c WRAPPER vl-ssh REMOTE_ARGV...
//
// - No prompts: BatchMode (no password, passphrase or host key question; a missing key or an
//   unknown host key ends ssh with 255 and its message in the log), only the given known_hosts
//   file, only the given key (IdentitiesOnly), no agent/X11 forwarding, no control master.
// - The remote program's stdout and stderr (and ssh's own messages) go to one log file in the run
//   directory (`<name>.log`).
// - Lifetime: without a terminal (-T), killing the local ssh client or losing the connection does
//   not end the remote program by itself. So the remote command is a small POSIX sh wrapper that
//   runs the program and watches its own stdin; ssh's stdin is a pipe whose only writer is this
//   object (close-on-exec: no other child inherits it). When the pipe closes - Stop(), the
//   destructor, or this process dying for any reason - or the connection drops (sshd closes the
//   session's stdin), the wrapper sends the program SIGTERM, then SIGKILL after `stop_grace`.
//   The program's own "orchestrator lost" detection (DDS lease) is a second, independent line.
// - The local ssh process is a transport::ChildProcess (killed with the thread that started it,
//   PR_SET_PDEATHSIG): the barrier watches its pidfd and reports "ssh to HOST exited" at once.
//
// Threads: one owning thread, as ChildProcess; process().pidfd() may be polled from another.
#pragma once

#include <sys/types.h>

#include <chrono>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "common/transport/child_process.h"

namespace vorloop::orchestrator {

/// How to reach a host with OpenSSH.
struct SshTarget {
  std::string host;                     // ssh destination: host name or address (no user@)
  std::string user;                     // "" = ssh's default (the local user's name)
  int port{22};                         // 1..65535
  std::filesystem::path identity_file;  // private key; "" = ssh's default keys
  std::filesystem::path known_hosts;    // the only known_hosts consulted; "" = ssh's default
  std::filesystem::path ssh_executable{"/usr/bin/ssh"};
  int connect_timeout_s{10};  // TCP connect + handshake
  // Keepalive over the connection: ssh exits with 255 after about interval * count seconds
  // without an answer from the remote sshd (a cut link), which the barrier then reports.
  int alive_interval_s{2};
  int alive_count{3};
};

struct SshLaunchSpec {
  SshTarget target;
  /// The program and its arguments on the remote host (an absolute path: the remote PATH is
  /// whatever sshd gives). Each argument reaches the program unchanged (quoted for sh).
  std::vector<std::string> remote_argv;
  std::filesystem::path log_file;  // created (or appended to); remote stdout+stderr, ssh messages
  bool append_log{false};
  /// After stdin closes: SIGTERM to the remote program, SIGKILL this much later if it still runs.
  std::chrono::milliseconds stop_grace{5000};
};

/// `s` quoted for a POSIX shell: '...' with every ' written as '\''.
std::string ShellQuote(const std::string& s);

/// The ssh arguments (after argv[0]) for `spec`. Throws std::invalid_argument naming the field
/// (host empty or starting with '-', port out of range, user with '@' or starting with '-',
/// empty remote_argv).
std::vector<std::string> SshArguments(const SshLaunchSpec& spec);

class SshLauncher {
 public:
  /// Starts ssh. Throws std::invalid_argument (bad spec, see SshArguments) or std::runtime_error
  /// (the log cannot be opened, ssh cannot be executed).
  explicit SshLauncher(const SshLaunchSpec& spec);
  /// Stop(stop_grace + 5 s) if ssh still runs.
  ~SshLauncher();
  SshLauncher(const SshLauncher&) = delete;
  SshLauncher& operator=(const SshLauncher&) = delete;

  /// The local ssh client (for transport::ServerLink::WatchProcess): its pid and pidfd.
  transport::ChildProcess& process() { return *ssh_; }
  pid_t pid() const { return ssh_->pid(); }
  int pidfd() const { return ssh_->pidfd(); }
  const std::string& host() const { return host_; }
  const std::filesystem::path& log_file() const { return log_; }

  /// Non-blocking: ssh's exit status once it has exited.
  std::optional<transport::ExitStatus> Poll() { return ssh_->Poll(); }
  /// Waits up to `timeout` for ssh to exit by itself (the remote program ended).
  std::optional<transport::ExitStatus> WaitFor(std::chrono::nanoseconds timeout) {
    return ssh_->WaitFor(timeout);
  }
  /// Ends the remote program: closes its stdin (the wrapper sends SIGTERM, then SIGKILL after
  /// stop_grace) and waits up to `timeout` for ssh to exit; then SIGTERM/SIGKILL to the local
  /// ssh (the remote side then sees the connection close and does the same). Returns ssh's
  /// status: the remote program's exit code (143 = ended by the SIGTERM), 255 = ssh failed.
  transport::ExitStatus Stop(std::chrono::nanoseconds timeout);

  /// For reports: "ssh to HOST exited with code 255 (ssh failed: connection, authentication or
  /// host key; see LOG)", "ssh to HOST exited with code 0", "ssh to HOST killed by signal 9".
  std::string Describe(const transport::ExitStatus& status) const;

 private:
  void CloseStdin();

  std::string host_;
  std::filesystem::path log_;
  int stdin_write_{-1};  // the remote wrapper's stdin; closing it ends the remote program
  std::chrono::milliseconds stop_grace_{5000};
  std::unique_ptr<transport::ChildProcess> ssh_;
};

}  // namespace vorloop::orchestrator
