// An OpenSSH server (Debian openssh-server, /usr/sbin/sshd) inside one host namespace of a
// NetnsHosts, for the ssh launcher's tests: host key and user key made by the test (ssh-keygen),
// public-key login only, listening only on that host's address. The client side gets the
// identity file and a known_hosts file with exactly this server's host key.
//
// Thread: one test thread. Stop() (or the destructor) ends sshd.
#pragma once

#include <fcntl.h>
#include <sched.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "common/transport/child_process.h"
#include "tests/common/netns_hosts.h"

namespace vorloop::testing {

/// Processes whose command line contains `marker` (every namespace of the tests shares our pid
/// namespace), for checks that nothing of a run is left behind.
inline std::vector<pid_t> ProcessesWith(const std::string& marker) {
  std::vector<pid_t> out;
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator("/proc", ec)) {
    const std::string name = e.path().filename().string();
    if (name.find_first_not_of("0123456789") != std::string::npos) continue;
    std::string cmdline = ReadWholeFile(e.path() / "cmdline");
    for (char& c : cmdline) c = c == '\0' ? ' ' : c;
    if (cmdline.find(marker) != std::string::npos) out.push_back(std::stoi(name));
  }
  return out;
}

inline constexpr const char* kSshd = "/usr/sbin/sshd";
inline constexpr const char* kSshKeygen = "/usr/bin/ssh-keygen";
inline constexpr const char* kSsh = "/usr/bin/ssh";

/// "" if sshd, ssh-keygen and ssh are installed, else what is missing (the test skips).
inline std::string SshToolsMissing() {
  for (const char* p : {kSshd, kSshKeygen, kSsh}) {
    if (!std::filesystem::exists(p)) {
      return std::string(p) + " is missing (Debian packages openssh-server, openssh-client)";
    }
  }
  return {};
}

class SshdInHost {
 public:
  SshdInHost() = default;
  SshdInHost(const SshdInHost&) = delete;
  SshdInHost& operator=(const SshdInHost&) = delete;
  ~SshdInHost() { Stop(); }

  /// Makes keys and a config in `dir`, starts sshd in host `host` of `net` on its address and
  /// `port`, and waits until it listens. "" on success, else what failed.
  std::string Start(const NetnsHosts& net, size_t host, const std::filesystem::path& dir,
                    int port = 2222) {
    dir_ = dir;
    port_ = port;
    address_ = net.addr(host);
    std::filesystem::create_directories(dir_);
    // sshd refuses to start without its privilege separation directory.
    std::error_code ec;
    std::filesystem::create_directories("/run/sshd", ec);
    for (const char* key : {"host_key", "user_key"}) {
      std::filesystem::remove(dir_ / key);
      std::filesystem::remove(dir_ / (std::string(key) + ".pub"));
      const std::string err = RunTool(
          kSshKeygen, {"-q", "-t", "ed25519", "-N", "", "-C", key, "-f", (dir_ / key).string()},
          dir_ / "keygen.log");
      if (!err.empty()) return err;
    }
    std::filesystem::copy_file(dir_ / "user_key.pub", dir_ / "authorized_keys",
                               std::filesystem::copy_options::overwrite_existing);
    std::ofstream(dir_ / "known_hosts")
        << "[" << address_ << "]:" << port_ << " " << ReadWholeFile(dir_ / "host_key.pub");
    std::ofstream(dir_ / "sshd_config")
        << "ListenAddress " << address_ << ":" << port_ << "\n"
        << "HostKey " << (dir_ / "host_key").string() << "\n"
        << "AuthorizedKeysFile " << (dir_ / "authorized_keys").string() << "\n"
        << "PidFile none\n"
        << "PermitRootLogin prohibit-password\n"
        << "PubkeyAuthentication yes\n"
        << "PasswordAuthentication no\n"
        << "KbdInteractiveAuthentication no\n"
        << "UsePAM no\n"
        << "StrictModes no\n"  // the test directory is not a home directory
        << "AllowTcpForwarding no\nX11Forwarding no\nPermitTunnel no\n"
        << "LogLevel INFO\n";
    vorloop::transport::ChildSpec spec =
        net.InHost(host, kSshd, {"-D", "-e", "-f", (dir_ / "sshd_config").string()});
    spec.stdout_file = dir_ / "sshd.log";
    spec.stderr_file = dir_ / "sshd.log";
    spec.append_output = true;
    std::ofstream(dir_ / "sshd.log", std::ios::trunc);
    sshd_ = std::make_unique<vorloop::transport::ChildProcess>(spec);
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
    while (ReadWholeFile(dir_ / "sshd.log").find("Server listening") == std::string::npos) {
      if (const auto st = sshd_->Poll()) {
        return "sshd ended at start: " + st->Describe() + ": " + ReadWholeFile(dir_ / "sshd.log");
      }
      if (std::chrono::steady_clock::now() > deadline) {
        return "sshd did not listen within 10 s: " + ReadWholeFile(dir_ / "sshd.log");
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return {};
  }

  void Stop() { sshd_.reset(); }

  const std::string& address() const { return address_; }
  int port() const { return port_; }
  std::filesystem::path identity_file() const { return dir_ / "user_key"; }
  std::filesystem::path known_hosts() const { return dir_ / "known_hosts"; }
  std::string log() const { return ReadWholeFile(dir_ / "sshd.log"); }

 private:
  std::filesystem::path dir_;
  std::string address_;
  int port_{0};
  std::unique_ptr<vorloop::transport::ChildProcess> sshd_;
};

/// While alive, this thread is in the network namespace `ns` (children it starts stay there).
class InNetns {
 public:
  explicit InNetns(const std::string& ns) {
    self_ = ::open("/proc/thread-self/ns/net", O_RDONLY | O_CLOEXEC);
    const int target = ::open(("/run/netns/" + ns).c_str(), O_RDONLY | O_CLOEXEC);
    ok_ = self_ >= 0 && target >= 0 && ::setns(target, CLONE_NEWNET) == 0;
    if (target >= 0) ::close(target);
  }
  ~InNetns() {
    if (ok_) ::setns(self_, CLONE_NEWNET);
    if (self_ >= 0) ::close(self_);
  }
  InNetns(const InNetns&) = delete;
  InNetns& operator=(const InNetns&) = delete;
  bool ok() const { return ok_; }

 private:
  int self_{-1};
  bool ok_{false};
};

}  // namespace vorloop::testing
