#include "common/transport/lobby.h"

#include <pthread.h>
#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <mutex>
#include <random>
#include <sstream>
#include <thread>
#include <vector>

#include "common/sha256.h"
#include "common/transport/server_process.h"
#include "vorloop/idl_sha256.h"
#include "vorloop/version.h"

namespace vorloop::transport {

std::string IdlSha256() { return VL_IDL_SHA256; }

std::string HostName() {
  char buf[256] = {};
  if (::gethostname(buf, sizeof buf - 1) != 0) return "";
  return buf;
}

namespace {

using Clock = std::chrono::steady_clock;

// A test hook: the value of environment variable `name`, or `fallback` if unset.
std::string TestOverride(const char* name, std::string fallback) {
  const char* v = std::getenv(name);
  return v != nullptr ? std::string(v) : fallback;
}

// Writes everything to two streams: the server's stderr and the run's log that goes back.
class TeeBuf : public std::streambuf {
 public:
  TeeBuf(std::streambuf* a, std::streambuf* b) : a_(a), b_(b) {}

 protected:
  int overflow(int c) override {
    if (c == traits_type::eof()) return traits_type::not_eof(c);
    const char ch = traits_type::to_char_type(c);
    a_->sputc(ch);
    b_->sputc(ch);
    return c;
  }
  std::streamsize xsputn(const char* s, std::streamsize n) override {
    a_->sputn(s, n);
    b_->sputn(s, n);
    return n;
  }
  int sync() override { return a_->pubsync() | b_->pubsync(); }

 private:
  std::streambuf* a_;
  std::streambuf* b_;
};

// SIGINT/SIGTERM: blocked in every thread (before DDS starts its threads) and taken by one thread
// of ours, which stops the StepServer of a run in progress and tells the lobby loop to leave.
class SignalWatch {
 public:
  SignalWatch() {
    sigemptyset(&set_);
    sigaddset(&set_, SIGINT);
    sigaddset(&set_, SIGTERM);
    pthread_sigmask(SIG_BLOCK, &set_, &old_);
    thread_ = std::thread([this] {
      int sig = 0;
      while (sigwait(&set_, &sig) == 0) {
        if (quitting_.load()) return;
        signal_ = sig;
        stop_.store(true);
        std::lock_guard<std::mutex> lock(mutex_);
        if (serving_ != nullptr) serving_->RequestStop();
      }
    });
  }
  ~SignalWatch() {
    quitting_.store(true);
    pthread_kill(thread_.native_handle(), SIGTERM);  // blocked, so only sigwait sees it
    thread_.join();
    pthread_sigmask(SIG_SETMASK, &old_, nullptr);
  }
  bool stop() const { return stop_.load(); }
  int signal() const { return signal_.load(); }
  void Serving(StepServerBase* s) {
    std::lock_guard<std::mutex> lock(mutex_);
    serving_ = s;
    if (s != nullptr && stop_.load()) s->RequestStop();
  }

 private:
  sigset_t set_{}, old_{};
  std::thread thread_;
  std::atomic<bool> stop_{false}, quitting_{false};
  std::atomic<int> signal_{0};
  std::mutex mutex_;
  StepServerBase* serving_{nullptr};
};

template <class Matched>
bool WaitFor(Matched matched, std::chrono::nanoseconds timeout) {
  const auto deadline = Clock::now() + timeout;
  while (!matched()) {
    if (Clock::now() >= deadline) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return true;
}

struct FileToSend {
  std::string name;
  std::string bytes;
};

// Sends `files` on `w` in chunks; "" on success, else what failed.
std::string SendFiles(Writer<att::ResultFile>& w, const std::string& server, uint64_t run_id,
                      const std::vector<FileToSend>& files) {
  if (!WaitFor([&] { return w.matched_readers() > 0; }, std::chrono::seconds(2)))
    return "no orchestrator reader matched " + topics::Files(server) + " within 2 s";
  att::ResultFile m;
  m.run_id(run_id);
  m.server(server);
  m.n_files(static_cast<uint32_t>(files.size()));
  if (files.empty()) {
    m.n_chunks(0);
    if (!w.Write(m)) return "could not write the (empty) file list";
  }
  for (std::size_t i = 0; i < files.size(); ++i) {
    const std::string& b = files[i].bytes;
    const auto n = static_cast<uint32_t>(
        std::max<std::size_t>(1, (b.size() + kResultChunkBytes - 1) / kResultChunkBytes));
    m.file_index(static_cast<uint32_t>(i));
    m.name(files[i].name);
    m.size(b.size());
    m.sha256(Sha256OfString(b));
    m.n_chunks(n);
    for (uint32_t c = 0; c < n; ++c) {
      const std::size_t begin = std::size_t{c} * kResultChunkBytes;
      const std::size_t end = std::min(b.size(), begin + kResultChunkBytes);
      m.chunk(c);
      m.data().assign(b.begin() + static_cast<std::ptrdiff_t>(begin),
                      b.begin() + static_cast<std::ptrdiff_t>(end));
      if (!w.Write(m))
        return "could not write chunk " + std::to_string(c) + " of " + files[i].name +
               " (DDS write failed)";
    }
  }
  if (!w.WaitAcknowledged(std::chrono::seconds(10)))
    return "the orchestrator did not acknowledge the files within 10 s";
  return "";
}

std::vector<FileToSend> CollectFiles(const std::filesystem::path& dir, std::ostream& err) {
  std::vector<FileToSend> files;
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator(dir, ec)) {
    if (!e.is_regular_file()) continue;
    std::ifstream in(e.path(), std::ios::binary);
    std::stringstream s;
    s << in.rdbuf();
    if (!in && !in.eof()) {
      err << "could not read " << e.path().string() << " to send it back\n";
      continue;
    }
    files.push_back({e.path().filename().string(), s.str()});
  }
  std::sort(files.begin(), files.end(),
            [](const FileToSend& a, const FileToSend& b) { return a.name < b.name; });
  return files;
}

class Lobby {
 public:
  Lobby(const ServerArgs& args, std::string role, std::ostream& err)
      : args_(args), role_(std::move(role)), err_(err) {
    TransportConfig tc = TransportConfigFor(args_);
    // The lobby outlives runs and orchestrators. A lease of its own (the profiles' 3 s) also makes
    // its readers accept any writer lease: an orchestrator's writers offer its run's peer lease
    // (longer than the profiles' 1 s, which a reader with the profile's lease would not match).
    tc.peer_lease = std::chrono::milliseconds(3000);
    participant_ = std::make_unique<Participant>(tc, "vorloop " + args_.name + " lobby");
    const std::string part(kLobbyPartition);
    announce_ = participant_->MakeWriter<att::LobbyAnnounce>(topics::kLobbyAnnounce,
                                                             tc.latched_writer_profile, part);
    joins_ = participant_->MakeReader<att::JoinRequest>(topics::kLobbyJoin,
                                                        tc.latched_reader_profile, part);
    replies_ = participant_->MakeWriter<att::JoinReply>(topics::kLobbyJoinReply,
                                                        tc.latched_writer_profile, part);
    std::random_device rd;
    session_ = (uint64_t{rd()} << 32) ^ rd();
    software_version_ = TestOverride("VL_TEST_FAKE_SOFTWARE_VERSION", VL_SOFTWARE_VERSION);
    idl_sha256_ = TestOverride("VL_TEST_FAKE_IDL_SHA256", IdlSha256());
    host_ = HostName();
  }

  int Run(const AttachedRunFunction& run) {
    Announce(att::LOBBY_IDLE, 0, "");
    err_ << role_ << " server '" << args_.name << "': attach mode, waiting in the lobby of domain "
         << args_.domain_id << " on host " << host_ << " (pid " << ::getpid() << ")" << std::endl;
    auto last_join = Clock::now();
    att::JoinRequest req;
    for (;;) {
      if (signals_.stop()) {
        Announce(att::LOBBY_LEAVING, 0, "");
        announce_->WaitAcknowledged(std::chrono::milliseconds(500));
        err_ << role_ << " server '" << args_.name << "': leaving the lobby (signal "
             << signals_.signal() << ")" << std::endl;
        return 0;
      }
      if (args_.idle_timeout_s > 0 &&
          Clock::now() - last_join > std::chrono::seconds(args_.idle_timeout_s)) {
        Announce(att::LOBBY_LEAVING, 0, "");
        err_ << role_ << " server '" << args_.name << "': no join for " << args_.idle_timeout_s
             << " s, leaving the lobby" << std::endl;
        return 1;
      }
      if (!joins_->WaitTake(&req, std::chrono::milliseconds(200))) continue;
      if (req.server() != args_.name || req.session() != session_) continue;
      if (req.join_id() == last_join_id_) {  // a repeat of the join answered last
        replies_->Write(last_reply_);
        continue;
      }
      last_join = Clock::now();
      const int code = Serve(req, run);
      last_join = Clock::now();
      // Joins that came while busy were for a server that was not there: their orchestrators
      // repeat them while they still wait.
      while (joins_->Take(&req)) {
      }
      Announce(att::LOBBY_IDLE, 0, "");
      if (args_.once || signals_.stop()) {
        if (signals_.stop()) {
          err_ << role_ << " server '" << args_.name << "': leaving the lobby (signal "
               << signals_.signal() << ")" << std::endl;
          return 0;
        }
        return code;
      }
    }
  }

 private:
  void Announce(att::LobbyState state, uint64_t run_id, const std::string& run_host) {
    att::LobbyAnnounce a;
    a.server(args_.name);
    a.role(role_);
    a.host(host_);
    a.pid(::getpid());
    a.session(session_);
    a.software_version(software_version_);
    a.protocol_version(kProtocolVersion);
    a.idl_sha256(idl_sha256_);
    a.state(state);
    a.run_id(run_id);
    a.run_host(run_host);
    announce_->Write(a);
  }

  att::JoinReply BaseReply(const att::JoinRequest& req) const {
    att::JoinReply r;
    r.join_id(req.join_id());
    r.server(args_.name);
    r.run_id(req.run_id());
    r.host(host_);
    r.pid(::getpid());
    r.software_version(software_version_);
    r.protocol_version(kProtocolVersion);
    r.idl_sha256(idl_sha256_);
    return r;
  }

  void Reply(att::JoinReply r) {
    last_join_id_ = r.join_id();
    last_reply_ = std::move(r);
    replies_->Write(last_reply_);
  }

  void Refuse(const att::JoinRequest& req, const std::string& received, const std::string& why) {
    att::JoinReply r = BaseReply(req);
    r.accepted(false);
    r.received_sha256(received);
    r.detail(why);
    err_ << role_ << " server '" << args_.name << "': refused to join run " << req.run_id()
         << " of host " << req.orchestrator_host() << ": " << why << std::endl;
    Reply(std::move(r));
  }

  // One join: checks, the run, the files. Returns the run's exit code (2 if refused).
  int Serve(const att::JoinRequest& req, const AttachedRunFunction& run) {
    const std::string received = role_ == "body"
                                     ? Sha256OfString(req.config_text() + req.urdf_text())
                                     : Sha256OfString(req.config_text());
    if (req.role() != role_) {
      Refuse(req, received, "it is a " + role_ + " server, the run lists it as a " + req.role());
      return 2;
    }
    if (received != req.sent_sha256()) {
      Refuse(req, received,
             "the received config texts have SHA-256 " + received + ", the orchestrator sent " +
                 req.sent_sha256());
      return 2;
    }
    if (req.idle_timeout_s() < 1 || req.peer_lease_ms() < 0 || req.domain_id() < 0 ||
        req.domain_id() > 232) {
      Refuse(req, received,
             "bad run parameters: idle_timeout_s " + std::to_string(req.idle_timeout_s()) +
                 " (expected >= 1), peer_lease_ms " + std::to_string(req.peer_lease_ms()) +
                 ", domain " + std::to_string(req.domain_id()) + " (expected 0..232)");
      return 2;
    }
    AttachedRun r;
    r.request = &req;
    r.args = args_;
    r.args.attach = false;
    r.args.once = false;
    r.args.run_id = req.run_id();
    r.args.domain_id = static_cast<int>(req.domain_id());
    if (req.has_seed()) r.args.seed = req.seed();
    r.args.peer_lease_ms = req.peer_lease_ms();
    r.args.idle_timeout_s = req.idle_timeout_s();
    char tmpl[] = "/tmp/vorloop-attach-XXXXXX";
    if (::mkdtemp(tmpl) == nullptr) {
      Refuse(req, received, "cannot create a private directory in /tmp for the run's files");
      return 2;
    }
    r.args.out_dir = tmpl;
    std::ostringstream captured;
    TeeBuf tee(err_.rdbuf(), captured.rdbuf());
    std::ostream log(&tee);
    log << role_ << " server '" << args_.name << "' on host " << host_ << ": joined run "
        << req.run_id() << " of host " << req.orchestrator_host() << " (config "
        << req.config_name() << (req.urdf_name().empty() ? "" : ", URDF " + req.urdf_name()) << ")"
        << std::endl;
    r.log = &log;
    bool replied = false;
    r.ready = [&](const std::string& config_sha256, int64_t window_ns) {
      if (window_ns != req.window_ns())
        throw JoinRefused("the " + role_ + " config makes windows of " + std::to_string(window_ns) +
                          " ns, the run's window is " + std::to_string(req.window_ns()) + " ns");
      att::JoinReply a = BaseReply(req);
      a.accepted(true);
      a.received_sha256(received);
      a.config_sha256(TestOverride("VL_TEST_FAKE_CONFIG_SHA256", config_sha256));
      Reply(std::move(a));
      replied = true;
      Announce(att::LOBBY_BUSY, req.run_id(), req.orchestrator_host());
    };
    r.serving = [this](StepServerBase* s) { signals_.Serving(s); };
    int code = 2;
    {
      std::unique_ptr<Participant> p;
      std::unique_ptr<Writer<att::ResultFile>> files;  // after p: destroyed before it
      try {
        p = std::make_unique<Participant>(TransportConfigFor(r.args), "vorloop " + args_.name);
        files = p->MakeWriter<att::ResultFile>(topics::Files(args_.name),
                                               p->config().state_writer_profile,
                                               RunPartition(req.run_id()));
        r.participant = p.get();
        code = run(r);
      } catch (const std::exception& e) {
        signals_.Serving(nullptr);
        if (!replied) {
          Refuse(req, received, e.what());
        } else {
          log << role_ << " server '" << args_.name << "': run " << req.run_id()
              << " failed: " << e.what() << std::endl;
          code = 1;
        }
      }
      if (replied && files) {
        std::vector<FileToSend> out = CollectFiles(r.args.out_dir, log);
        log.flush();
        out.push_back({args_.name + "_server.log", captured.str()});
        out.push_back({args_.name + "_server.stdout.log", ""});
        const std::string sent = SendFiles(*files, args_.name, req.run_id(), out);
        if (!sent.empty())
          err_ << role_ << " server '" << args_.name << "': the files of run " << req.run_id()
               << " did not reach the orchestrator: " << sent << std::endl;
      }
    }
    std::error_code ec;
    std::filesystem::remove_all(r.args.out_dir, ec);
    err_ << role_ << " server '" << args_.name << "': back in the lobby after run " << req.run_id()
         << std::endl;
    return code;
  }

  ServerArgs args_;
  std::string role_;
  std::ostream& err_;
  SignalWatch signals_;  // before the participant: DDS's threads inherit the blocked signals
  std::unique_ptr<Participant> participant_;
  std::unique_ptr<Writer<att::LobbyAnnounce>> announce_;
  std::unique_ptr<Reader<att::JoinRequest>> joins_;
  std::unique_ptr<Writer<att::JoinReply>> replies_;
  uint64_t session_{0};
  std::string software_version_, idl_sha256_, host_;
  uint64_t last_join_id_{0};
  att::JoinReply last_reply_;
};

}  // namespace

int RunLobby(const ServerArgs& args, const std::string& role, const AttachedRunFunction& run,
             std::ostream& err) {
  std::unique_ptr<Lobby> lobby;
  try {
    lobby = std::make_unique<Lobby>(args, role, err);
  } catch (const std::exception& e) {
    err << role << " server '" << args.name << "': " << e.what() << "\n";
    return 2;
  }
  return lobby->Run(run);
}

}  // namespace vorloop::transport
