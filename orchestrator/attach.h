// The orchestrator's side of attaching a server that runs already (launcher attach: started by
// hand; launcher ssh: started by orchestrator/ssh_launcher over OpenSSH): find it by participant
// name in the lobby of the run's domain, send it the join (run id, seed, window, leases, the
// room's config text and, for a body, the URDF text), check its answer before window 0, and after
// the run receive the files it sends back. Protocol: common/transport/lobby.h,
// docs/transport.md "Running across hosts".
//
// Threads: the orchestrator's loop thread (the participant's thread).
#pragma once

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>

#include "orchestrator/experiment_config.h"

namespace vorloop::att {
class ResultFile;
}  // namespace vorloop::att
namespace vorloop::transport {
class Participant;
template <class Msg>
class Reader;
}  // namespace vorloop::transport

namespace vorloop::orchestrator {

struct JoinOptions {
  transport::Participant* participant{nullptr};  // the orchestrator's, on the run's domain
  int domain_id{0};                              // of that participant
  uint64_t run_id{0};
  uint64_t seed{1};          // the brain's seed (as --seed of a local server)
  int64_t window_ns{0};      // the barrier period
  int64_t peer_lease_ms{0};  // as --peer-lease-ms of a local server
  int64_t idle_timeout_s{60};
  /// How long to look for the server and wait for its answer (transport.startup_timeout_ms).
  std::chrono::milliseconds timeout{20000};
};

/// A server that accepted the join: what it reported, and the reader of the files it sends back
/// after the run. Must be destroyed before the participant it was joined with.
class AttachedServer {
 public:
  AttachedServer(std::string name, std::string host, int64_t pid, std::string software_version,
                 std::string config_sha256, uint64_t run_id,
                 std::unique_ptr<transport::Reader<att::ResultFile>> files);
  ~AttachedServer();
  AttachedServer(AttachedServer&&) noexcept;
  AttachedServer& operator=(AttachedServer&&) noexcept;

  const std::string& name() const { return name_; }
  const std::string& host() const { return host_; }
  int64_t pid() const { return pid_; }
  const std::string& software_version() const { return software_version_; }
  const std::string& config_sha256() const { return config_sha256_; }
  /// "host h1 pid 123 (attached)", for messages.
  std::string Where() const;

  /// After the run ended (the server confirmed the Shutdown): receives every file the server
  /// sends back, checks each one's size and SHA-256, and writes it into `out_dir` under its name
  /// (`append`: log files are appended to, as a resumed local run does). Throws
  /// std::runtime_error naming the server, its host and the file if a file is missing, corrupt or
  /// cannot be written, or nothing arrives within `timeout`.
  void ReceiveFiles(const std::filesystem::path& out_dir, bool append,
                    std::chrono::milliseconds timeout);

 private:
  std::string name_, host_;
  int64_t pid_{0};
  std::string software_version_, config_sha256_;
  uint64_t run_id_{0};
  std::unique_ptr<transport::Reader<att::ResultFile>> files_;
};

/// Finds the server named spec.name (role spec.role; on spec.host if set) in the lobby, joins it
/// to the run and returns when it accepted and its endpoints exist in the run's partition (the
/// barrier's ready check with hello and join probe follows). Checks the answer: host, software
/// version, protocol version, IDL hash, the hash of what it received and of the config it loaded.
/// Throws std::runtime_error with a message naming the participant, its host and the mismatch
/// (e.g. "server 'brain' on host h1: software version vorloop 0.4.0 != orchestrator vorloop
/// 0.5.0"); if no such server appears within the timeout, the message lists the servers it saw,
/// with their hosts and states. A server refused after it accepted is sent a Shutdown, so that it
/// returns to its lobby.
AttachedServer JoinAttached(const ParticipantSpec& spec, const JoinOptions& options);

}  // namespace vorloop::orchestrator
