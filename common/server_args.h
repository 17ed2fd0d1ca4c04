// Command line of a server process in serve mode (brain_server --serve, body_server --serve).
//
// One definition for both sides: the orchestrator builds the argv with ToArgs(), the server parses
// it with ParseServerArgs(), so the two can never disagree on a flag.
//
//   --serve --name NAME --run-id N --domain D --profiles FILE --participant-profile P
//   --config FILE [--seed N] [--urdf FILE] [--out DIR] [--idle-timeout-s S]
//   [--peer-lease-ms MS] [--security DIR]
// or, for a server started by hand (or by the ssh launcher) that an orchestrator attaches to
// (common/transport/lobby.h; the run id, config, seed and leases come in the join handshake):
//   --serve --attach --name NAME --domain D --profiles FILE --participant-profile P
//   [--security DIR] [--once] [--idle-timeout-s S]
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace vorloop {

struct ServerArgs {
  std::string name;  // unique server name in the run ("brain", "body")
  uint64_t run_id{0};
  int domain_id{0};                    // DDS domain 0..232
  std::filesystem::path profiles_xml;  // Fast DDS XML profiles
  std::string participant_profile{"shm"};
  std::filesystem::path config;        // the room's own config file
  std::optional<uint64_t> seed;        // overrides the config's seed
  std::filesystem::path urdf;          // body only: overrides the config's URDF
  std::filesystem::path out_dir;       // where the server writes its final files (may be empty)
  int64_t idle_timeout_s{60};          // exit if no request arrives for this long (backstop)
  std::filesystem::path security_dir;  // DDS-Security material ("" = off; identity = name)
  /// How long a silent peer still counts as present (TransportConfig::peer_lease); 0 = the
  /// profiles' leases. The orchestrator passes its barrier timeout plus a margin.
  int64_t peer_lease_ms{0};
  /// Attach mode: wait in the lobby for an orchestrator's join instead of serving `run_id`.
  /// idle_timeout_s then bounds the wait in the lobby (0 there = wait for ever).
  bool attach{false};
  bool once{false};  // attach mode: exit after one run (the ssh launcher starts one per run)

  std::vector<std::string> ToArgs() const;
};

/// Parses `args` (argv[1..], starting with --serve). Returns "" on success, else a message naming
/// the flag and the value and what was expected.
std::string ParseServerArgs(const std::vector<std::string>& args, ServerArgs* out);

/// Usage text of the serve mode.
const char* ServerArgsUsage();

}  // namespace vorloop
