// Attached servers (launcher `attach`, and the ssh launcher after it started a server): a server
// started with `--serve --attach` waits in the lobby of its domain until an orchestrator joins it,
// serves that one run in the run's partition, sends back the files a local server would have
// written into the run directory, and returns to the lobby with a fresh engine. The protocol
// (idl/vorloop_attach.idl, docs/transport.md "Running across hosts"):
//
//   server:        LobbyAnnounce{IDLE} on vl/lobby/announce (latched, partition vorloop.lobby)
//   orchestrator:  JoinRequest{join_id, run, seed, window, leases, config text (+ URDF text),
//                  their SHA-256, versions} on vl/lobby/join, repeated until answered
//   server:        checks that it is addressed, the received texts' SHA-256, the role, and that
//                  the texts build an engine with the run's window; creates the run's participant
//                  and step endpoints; JoinReply{accepted or refused + detail, received and loaded
//                  config SHA-256, host, versions, IDL hash}; LobbyAnnounce{BUSY}
//   orchestrator:  checks the reply (host, versions, IDL hash, hashes) before window 0, then the
//                  usual hello + join probe in the run's partition (docs/transport.md)
//   ... the run ...
//   server:        after the run (Shutdown, orchestrator lost, idle): ResultFile chunks on
//                  vl/<server>/files (run partition): the engine's final files and the run's log
//                  lines; then LobbyAnnounce{IDLE} again.
//
// Test hooks (read by the server only, documented in docs/transport.md; for the refusal tests):
// VL_TEST_FAKE_SOFTWARE_VERSION, VL_TEST_FAKE_IDL_SHA256 and VL_TEST_FAKE_CONFIG_SHA256 replace
// what the server reports.
//
// Threads: RunLobby runs in the caller's thread (and the role's run function in it); one more
// thread of its own only waits for SIGINT/SIGTERM.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <ostream>
#include <stdexcept>
#include <string>
#include <string_view>

#include "common/server_args.h"
#include "common/transport/dds.h"
#include "common/transport/msg_traits.h"
#include "common/transport/step_server.h"
#include "vorloop/vorloop_attachPubSubTypes.h"

namespace vorloop::transport {

#define VL_ATT_TRAITS(Msg)                            \
  template <>                                         \
  struct MsgTraits<vorloop::att::Msg> {               \
    using PubSubType = vorloop::att::Msg##PubSubType; \
  }
VL_ATT_TRAITS(LobbyAnnounce);
VL_ATT_TRAITS(JoinRequest);
VL_ATT_TRAITS(JoinReply);
VL_ATT_TRAITS(ResultFile);
#undef VL_ATT_TRAITS

/// The DDS partition of the lobby topics.
inline constexpr std::string_view kLobbyPartition = "vorloop.lobby";
namespace topics {
inline constexpr std::string_view kLobbyAnnounce = "vl/lobby/announce";
inline constexpr std::string_view kLobbyJoin = "vl/lobby/join";
inline constexpr std::string_view kLobbyJoinReply = "vl/lobby/join_reply";
/// Server -> orchestrator after a run (run partition): att::ResultFile chunks.
inline std::string Files(std::string_view server) { return "vl/" + std::string(server) + "/files"; }
}  // namespace topics

/// The version of the wire protocol (lockstep v2 with the attach handshake); a change of any
/// message's meaning increments it.
inline constexpr uint32_t kProtocolVersion = 2;
/// Hex SHA-256 of the IDL texts the servers speak (idl/vorloop_msgs.idl, vorloop_control.idl,
/// vorloop_attach.idl), computed at build time.
std::string IdlSha256();
/// gethostname(), "" if it fails.
std::string HostName();
/// Bytes of a result file chunk, and the most a result file may have.
inline constexpr std::size_t kResultChunkBytes = 256 * 1024;
inline constexpr uint64_t kMaxResultFileBytes = uint64_t{1} << 30;

/// Thrown by AttachedRun::Ready (or by a run function before it) to refuse a join: what() is the
/// detail sent back to the orchestrator.
class JoinRefused : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// One run of an attached server, as its role's run function sees it.
struct AttachedRun {
  const att::JoinRequest* request{nullptr};
  /// The run's server arguments: name, run_id, domain, profiles and security of the command line;
  /// seed, peer lease and idle timeout of the join; out_dir is a private directory.
  ServerArgs args;
  Participant* participant{nullptr};  // the run's DDS participant (created from args)
  std::ostream* log{nullptr};         // the run's log: goes to stderr and back as <name>_server.log
  /// Every regular file the run function writes into args.out_dir is sent back into the
  /// orchestrator's run directory under the same name.
  /// Call once the step endpoints exist, with the loaded config's hash and the engine's window:
  /// sends the accepting JoinReply. Throws JoinRefused if the window differs from the run's.
  std::function<void(const std::string& config_sha256, int64_t window_ns)> ready;
  /// The StepServer that a signal should stop (nullptr when Serve() returned).
  std::function<void(StepServerBase*)> serving;
};

/// The role's part of one run: build the engine from request->config_text (+ urdf_text), create
/// the StepServer on *participant, call ready(), serving(&server), Serve(), serving(nullptr),
/// write the final files into args.out_dir. Returns 0 after a Shutdown, else 1. An exception
/// before ready() refuses the join with its message.
using AttachedRunFunction = std::function<int(AttachedRun& run)>;

/// Attach mode of a server (ServerArgs::attach): the lobby loop. Returns the exit code: 0 after
/// SIGINT/SIGTERM (also during a run: the run ends, its files are still sent), with --once the
/// run's code, 1 after --idle-timeout-s without a join, 2 if DDS cannot be set up.
int RunLobby(const ServerArgs& args, const std::string& role, const AttachedRunFunction& run,
             std::ostream& err);

}  // namespace vorloop::transport
