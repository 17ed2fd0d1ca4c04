#include "orchestrator/attach.h"

#include <algorithm>
#include <fstream>
#include <map>
#include <random>
#include <sstream>
#include <stdexcept>
#include <thread>
#include <vector>

#include "body_server/body_config.h"
#include "body_server/body_service.h"
#include "brain_server/brain_service.h"
#include "common/checked_io.h"
#include "common/sha256.h"
#include "common/transport/dds.h"
#include "common/transport/lobby.h"
#include "vorloop/version.h"

namespace vorloop::orchestrator {

namespace {

using Clock = std::chrono::steady_clock;
namespace fs = std::filesystem;

std::string ReadText(const fs::path& p, const std::string& what) {
  std::ifstream in(p, std::ios::binary);
  if (!in) throw std::runtime_error("cannot read " + what + " " + p.string());
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

const char* StateName(att::LobbyState s) {
  switch (s) {
    case att::LOBBY_IDLE:
      return "idle";
    case att::LOBBY_BUSY:
      return "busy";
    case att::LOBBY_LEAVING:
      return "leaving";
  }
  return "?";
}

std::string Describe(const att::LobbyAnnounce& a) {
  std::string s = "'" + a.server() + "' (" + a.role() + ") on host " + a.host() + " pid " +
                  std::to_string(a.pid()) + ", " + StateName(a.state());
  if (a.state() == att::LOBBY_BUSY)
    s += " with run " + std::to_string(a.run_id()) + " of host " + a.run_host();
  return s;
}

// What the orchestrator checks in an accepting reply; "" if all agree.
std::string CheckReply(const ParticipantSpec& spec, const att::JoinRequest& req,
                       const att::JoinReply& r) {
  std::vector<std::string> bad;
  if (!spec.host.empty() && r.host() != spec.host)
    bad.push_back("host '" + r.host() + "' != expected host '" + spec.host + "'");
  if (r.software_version() != req.software_version())
    bad.push_back("software version " + r.software_version() + " != orchestrator " +
                  req.software_version());
  if (r.protocol_version() != req.protocol_version())
    bad.push_back("protocol version " + std::to_string(r.protocol_version()) + " != orchestrator " +
                  std::to_string(req.protocol_version()));
  if (r.idl_sha256() != req.idl_sha256())
    bad.push_back("IDL SHA-256 " + r.idl_sha256() + " != orchestrator " + req.idl_sha256() +
                  " (the message types differ)");
  if (r.received_sha256() != req.sent_sha256())
    bad.push_back("received config SHA-256 " + r.received_sha256() + " != sent " +
                  req.sent_sha256());
  if (r.config_sha256() != req.expected_config_sha256())
    bad.push_back("loaded config SHA-256 " + r.config_sha256() + " != expected " +
                  req.expected_config_sha256() + " (of " + req.config_name() +
                  (req.urdf_name().empty() ? "" : " and " + req.urdf_name()) + ")");
  std::string out;
  for (const std::string& b : bad) out += (out.empty() ? "" : "; ") + b;
  return out;
}

// A server that accepted but is refused by us waits in the run's partition: a Shutdown sends it
// back to its lobby (best effort; else its idle backstop does).
void Release(transport::Participant& p, const std::string& server, uint64_t run_id,
             const std::string& reason) {
  auto w = p.MakeWriter<msg::Shutdown>(transport::topics::kShutdown, {},
                                       transport::RunPartition(run_id));
  const auto deadline = Clock::now() + std::chrono::seconds(2);
  while (w->matched_readers() == 0 && Clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  msg::Shutdown sd;
  sd.run_id(run_id);
  sd.server(server);
  sd.window(0);
  sd.reason(reason);
  w->Write(sd);
  w->WaitAcknowledged(std::chrono::seconds(1));
}

}  // namespace

AttachedServer::AttachedServer(std::string name, std::string host, int64_t pid,
                               std::string software_version, std::string config_sha256,
                               uint64_t run_id,
                               std::unique_ptr<transport::Reader<att::ResultFile>> files)
    : name_(std::move(name)),
      host_(std::move(host)),
      pid_(pid),
      software_version_(std::move(software_version)),
      config_sha256_(std::move(config_sha256)),
      run_id_(run_id),
      files_(std::move(files)) {}
AttachedServer::~AttachedServer() = default;
AttachedServer::AttachedServer(AttachedServer&&) noexcept = default;
AttachedServer& AttachedServer::operator=(AttachedServer&&) noexcept = default;

std::string AttachedServer::Where() const {
  return "host " + host_ + " pid " + std::to_string(pid_) + " (attached)";
}

void AttachedServer::ReceiveFiles(const fs::path& out_dir, bool append,
                                  std::chrono::milliseconds timeout) {
  const std::string who = "server '" + name_ + "' on host " + host_;
  struct File {
    std::string name, sha256, bytes;
    uint64_t size{0};
    uint32_t n_chunks{0}, next_chunk{0};
  };
  std::map<uint32_t, File> files;
  int64_t n_files = -1;
  std::size_t complete = 0;
  att::ResultFile m;
  const auto deadline = Clock::now() + timeout;
  while (n_files < 0 || complete < static_cast<std::size_t>(n_files)) {
    const auto left = deadline - Clock::now();
    if (left <= Clock::duration::zero() || !files_->WaitTake(&m, left)) {
      throw std::runtime_error(
          who + ": its files of run " + std::to_string(run_id_) + " did not arrive within " +
          std::to_string(timeout.count()) + " ms (" + std::to_string(complete) + " of " +
          (n_files < 0 ? std::string("?") : std::to_string(n_files)) + " complete)");
    }
    if (m.run_id() != run_id_ || m.server() != name_) continue;  // not ours
    if (n_files < 0) n_files = m.n_files();
    if (m.n_files() != n_files || m.file_index() >= m.n_files())
      throw std::runtime_error(
          who + ": file chunk with file_index " + std::to_string(m.file_index()) + " of " +
          std::to_string(m.n_files()) + " files (expected " + std::to_string(n_files) + " files)");
    File& f = files[m.file_index()];
    if (m.chunk() == 0) {
      const std::string& n = m.name();
      if (n.empty() || n == "." || n == ".." || n.find('/') != std::string::npos ||
          n.find('\0') != std::string::npos)
        throw std::runtime_error(who + ": file name '" + n + "' is not a plain file name");
      if (m.size() > transport::kMaxResultFileBytes || m.n_chunks() == 0)
        throw std::runtime_error(who + ": file " + n + " announces " + std::to_string(m.size()) +
                                 " bytes in " + std::to_string(m.n_chunks()) + " chunks (at most " +
                                 std::to_string(transport::kMaxResultFileBytes) +
                                 " bytes, >= 1 chunk)");
      f = File{n, m.sha256(), {}, m.size(), m.n_chunks(), 0};
      f.bytes.reserve(static_cast<std::size_t>(m.size()));
    }
    if (m.chunk() != f.next_chunk || m.name() != f.name || m.n_chunks() != f.n_chunks)
      throw std::runtime_error(who + ": chunk " + std::to_string(m.chunk()) + " of file '" +
                               m.name() + "' out of sequence (expected chunk " +
                               std::to_string(f.next_chunk) + " of '" + f.name + "')");
    if (f.bytes.size() + m.data().size() > f.size)
      throw std::runtime_error(who + ": file " + f.name + " has more than its announced " +
                               std::to_string(f.size) + " bytes");
    f.bytes.append(m.data().begin(), m.data().end());
    if (++f.next_chunk < f.n_chunks) continue;
    const std::string sha = Sha256OfString(f.bytes);
    if (f.bytes.size() != f.size || sha != f.sha256)
      throw std::runtime_error(who + ": file " + f.name + " arrived with " +
                               std::to_string(f.bytes.size()) + " bytes and SHA-256 " + sha +
                               ", announced " + std::to_string(f.size) + " bytes and " + f.sha256);
    const fs::path path = out_dir / f.name;
    const bool is_log = path.extension() == ".log";
    if (append && is_log) {
      std::ofstream out(path, std::ios::binary | std::ios::app);
      out << f.bytes;
      out.flush();
      if (!out) throw std::runtime_error("cannot append to " + path.string());
    } else {
      WriteFileChecked(path, f.bytes);
    }
    std::string().swap(f.bytes);
    ++complete;
  }
}

AttachedServer JoinAttached(const ParticipantSpec& spec, const JoinOptions& o) {
  transport::Participant& p = *o.participant;
  const transport::TransportConfig& tc = p.config();
  const std::string part(transport::kLobbyPartition);
  const std::string me = transport::HostName();

  att::JoinRequest req;
  {
    std::random_device rd;
    req.join_id(((uint64_t{rd()} << 32) ^ rd()) | 1);  // never 0 (a server's "none yet")
  }
  req.server(spec.name);
  req.role(spec.role);
  req.expected_host(spec.host);
  req.orchestrator_host(me);
  req.software_version(VL_SOFTWARE_VERSION);
  req.protocol_version(transport::kProtocolVersion);
  req.idl_sha256(transport::IdlSha256());
  req.run_id(o.run_id);
  req.domain_id(o.domain_id);
  req.window_ns(o.window_ns);
  req.peer_lease_ms(o.peer_lease_ms);
  req.idle_timeout_s(o.idle_timeout_s);
  req.config_name(spec.config.filename().string());
  req.config_text(ReadText(spec.config, "config"));
  if (spec.role == "brain") {
    req.has_seed(true);
    req.seed(o.seed);
    req.sent_sha256(Sha256OfString(req.config_text()));
    req.expected_config_sha256(brain::BrainService::ConfigSha256(req.config_text(), o.seed));
  } else if (spec.role == "body") {
    // The URDF the local server would load: the override, else the config's urdf: (relative to
    // the config file). The server gets its text: it never opens a path of this host.
    fs::path urdf = spec.urdf;
    if (urdf.empty()) urdf = body::LoadBodyConfigFile(spec.config).urdf;
    if (urdf.empty())
      throw std::runtime_error("the body config " + spec.config.string() +
                               " names no urdf: and the participant has no urdf override");
    req.urdf_name(urdf.filename().string());
    req.urdf_text(ReadText(urdf, "URDF"));
    req.sent_sha256(Sha256OfString(req.config_text() + req.urdf_text()));
    req.expected_config_sha256(body::BodyService::ConfigSha256(req.config_text(), req.urdf_text()));
  } else {
    throw std::runtime_error("role '" + spec.role + "' cannot be attached");
  }

  // The file reader first: it must be matched long before the server sends its files.
  auto files =
      p.MakeReader<att::ResultFile>(transport::topics::Files(spec.name), tc.state_reader_profile,
                                    transport::RunPartition(o.run_id));
  auto announces = p.MakeReader<att::LobbyAnnounce>(transport::topics::kLobbyAnnounce,
                                                    tc.latched_reader_profile, part);
  auto replies = p.MakeReader<att::JoinReply>(transport::topics::kLobbyJoinReply,
                                              tc.latched_reader_profile, part);
  auto joins = p.MakeWriter<att::JoinRequest>(transport::topics::kLobbyJoin,
                                              tc.latched_writer_profile, part);

  const std::string want =
      "server '" + spec.name + "'" + (spec.host.empty() ? "" : " on host " + spec.host);
  std::map<uint64_t, att::LobbyAnnounce> seen;  // by session: the latest announcement of each
  const auto start = Clock::now();
  const auto deadline = start + o.timeout;
  bool sent = false;
  Clock::time_point last_sent;
  att::LobbyAnnounce a;
  att::JoinReply r;
  for (;;) {
    while (announces->Take(&a)) seen[a.session()] = a;
    // The addressee: idle, with our participant's name and role, on the expected host.
    const att::LobbyAnnounce* target = nullptr;
    for (const auto& [session, s] : seen) {
      if (s.server() != spec.name || s.role() != spec.role || s.state() != att::LOBBY_IDLE)
        continue;
      if (!spec.host.empty() && s.host() != spec.host) continue;
      target = &s;
      break;
    }
    if (target != nullptr && (!sent || req.session() != target->session() ||
                              Clock::now() - last_sent > std::chrono::milliseconds(500))) {
      req.session(target->session());
      joins->Write(req);  // repeated: the server answers a repeat with the same reply
      last_sent = Clock::now();
      sent = true;
    }
    while (replies->Take(&r)) {
      if (r.join_id() != req.join_id()) continue;  // another orchestrator's
      const std::string who = "server '" + spec.name + "' on host " + r.host();
      if (!r.accepted())
        throw std::runtime_error(who + " refused to join run " + std::to_string(o.run_id) + ": " +
                                 r.detail());
      const std::string bad = CheckReply(spec, req, r);
      if (!bad.empty()) {
        Release(p, spec.name, o.run_id, "join refused by the orchestrator: " + bad);
        throw std::runtime_error(who + ": " + bad);
      }
      return AttachedServer(spec.name, r.host(), r.pid(), r.software_version(), r.config_sha256(),
                            o.run_id, std::move(files));
    }
    const auto now = Clock::now();
    if (now >= deadline) break;
    // Replies are looked at every 50 ms at the latest.
    const auto wait = std::min<Clock::duration>(deadline - now, std::chrono::milliseconds(50));
    if (announces->WaitTake(&a, wait)) seen[a.session()] = a;
  }
  std::string list;
  for (const auto& [session, s] : seen) list += (list.empty() ? "" : "; ") + Describe(s);
  throw std::runtime_error(
      "no attached " + want + " (role " + spec.role + ") " +
      (req.session() != 0 ? "answered the join" : "was idle in the lobby") + " within " +
      std::to_string(o.timeout.count()) + " ms on DDS domain " + std::to_string(o.domain_id) +
      " (start it with `" + (spec.role == "brain" ? "brain_server" : "body_server") +
      " --serve --attach --name " + spec.name + " --domain " + std::to_string(o.domain_id) +
      " ...`); servers seen in the lobby: " + (list.empty() ? "none" : list));
}

}  // namespace vorloop::orchestrator
