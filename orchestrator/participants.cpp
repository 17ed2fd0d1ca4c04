#include "orchestrator/participants.h"

#include <unistd.h>

#include <algorithm>
#include <exception>
#include <fstream>
#include <optional>
#include <stdexcept>
#include <vector>

#include "common/server_args.h"
#include "common/transport/barrier.h"
#include "common/transport/shm_cleanup.h"
#include "common/transport/transport_config.h"
#include "orchestrator/roles.h"

namespace vorloop::orchestrator {

namespace {
// The last line of a server log that reports an error ("error:"), at most 400 characters; "".
std::string LastErrorLine(const std::filesystem::path& log) {
  std::ifstream in(log);
  std::string line, found;
  while (std::getline(in, line))
    if (line.find("error") != std::string::npos) found = line;
  if (found.size() > 400) found = found.substr(0, 400) + "...";
  return found;
}

// The last `n` lines of `log`, as "; last lines: a | b | c" ("" if the file is empty).
std::string LastLines(const std::filesystem::path& log, size_t n) {
  std::ifstream in(log);
  std::vector<std::string> lines;
  for (std::string line; std::getline(in, line);) {
    if (line.empty()) continue;
    lines.push_back(line.size() > 300 ? line.substr(0, 300) + "..." : line);
    if (lines.size() > n) lines.erase(lines.begin());
  }
  std::string out;
  for (const auto& l : lines) out += (out.empty() ? "; last lines: " : " | ") + l;
  return out;
}
}  // namespace

namespace {

using Clock = std::chrono::steady_clock;

/// launcher: local. The server process of `spec`'s role, told where to find the run.
std::unique_ptr<transport::ChildProcess> LaunchLocal(const ParticipantSpec& spec,
                                                     const char* executable,
                                                     const ServerArgs& common,
                                                     const LaunchOptions& o) {
  ServerArgs args = common;
  args.name = spec.name;
  args.config = spec.config;
  if (spec.role == "brain") {
    args.seed = o.seed;
    args.out_dir = o.out_dir;
  }
  if (spec.role == "body") args.urdf = spec.urdf;
  transport::ChildSpec child;
  child.executable = o.bin_dir / executable;
  child.args = args.ToArgs();
  child.stdout_file = o.out_dir / (spec.name + "_server.stdout.log");
  child.stderr_file = o.out_dir / (spec.name + "_server.log");
  child.append_output = o.append_logs;
  // A terminal's Ctrl-C signals the whole foreground group; the orchestrator then stops its
  // servers itself, cleanly (their final files and log lines), so they must not get it too.
  child.own_process_group = true;
  child.cpus = spec.cpus;
  return std::make_unique<transport::ChildProcess>(child);
}

/// launcher: ssh. `brain_server --serve --attach --once ...` on spec.host over OpenSSH; its
/// output goes to <name>_ssh.log in the run directory (the server's own log of the run comes
/// back through the lobby as <name>_server.log).
std::unique_ptr<SshLauncher> LaunchSsh(const ParticipantSpec& spec, const char* executable,
                                       const ServerArgs& common, const LaunchOptions& o) {
  ServerArgs args;
  args.attach = true;
  args.once = true;
  args.name = spec.name;
  args.domain_id = common.domain_id;
  args.profiles_xml =
      spec.ssh.profiles_xml.empty() ? common.profiles_xml.string() : spec.ssh.profiles_xml;
  args.participant_profile = spec.ssh.participant_profile.empty() ? common.participant_profile
                                                                  : spec.ssh.participant_profile;
  args.security_dir = common.security_dir;
  args.idle_timeout_s = common.idle_timeout_s;
  SshLaunchSpec ssh;
  ssh.target.host = spec.host;
  ssh.target.user = spec.ssh.user;
  ssh.target.port = spec.ssh.port;
  ssh.target.identity_file = spec.ssh.identity_file;
  ssh.target.known_hosts = spec.ssh.known_hosts;
  const std::filesystem::path bin =
      spec.ssh.bin_dir.empty() ? o.bin_dir : std::filesystem::path(spec.ssh.bin_dir);
  ssh.remote_argv = args.ToArgs();
  ssh.remote_argv.insert(ssh.remote_argv.begin(), (bin / executable).string());
  ssh.log_file = o.out_dir / (spec.name + "_ssh.log");
  ssh.append_log = o.append_logs;
  return std::make_unique<SshLauncher>(ssh);
}

template <class Role>
std::unique_ptr<typename Role::Service> MakeService(const ParticipantSpec& spec,
                                                    const LaunchOptions& o);
template <>
std::unique_ptr<brain::BrainService> MakeService<BrainRole>(const ParticipantSpec& spec,
                                                            const LaunchOptions& o) {
  return std::make_unique<brain::BrainService>(spec.config, o.seed);
}
template <>
std::unique_ptr<body::BodyService> MakeService<BodyRole>(const ParticipantSpec& spec,
                                                         const LaunchOptions&) {
  return std::make_unique<body::BodyService>(spec.config, spec.urdf);
}

template <class Role>
std::unique_ptr<Link> MakeLink(const ParticipantSpec& spec, const LaunchOptions& o,
                               transport::Participant* dds, const ServerArgs& common,
                               std::chrono::nanoseconds state_timeout, const JoinOptions& join,
                               std::unique_ptr<transport::ChildProcess> launched) {
  if (spec.link == "in-process")
    return std::make_unique<InProcessLink<Role>>(spec.name, MakeService<Role>(spec, o), o.out_dir);
  if (spec.launcher == "attach") {
    // The server runs already (started by hand): found in the lobby, joined, checked.
    auto attached = std::make_unique<AttachedServer>(JoinAttached(spec, join));
    return std::make_unique<DdsLink<Role>>(spec.name, *dds, o.run_id, nullptr, state_timeout,
                                           std::move(attached), o.out_dir, o.append_logs);
  }
  if (spec.launcher == "ssh") {
    // Started on its host for this run only (--once), then joined like an attached server. The
    // ssh destination is an address as often as a name, so it is not checked against the host
    // name the server reports (the message shows both).
    auto ssh = LaunchSsh(spec, Role::kExecutable, common, o);
    ParticipantSpec found = spec;
    found.host.clear();
    std::unique_ptr<AttachedServer> attached;
    try {
      attached = std::make_unique<AttachedServer>(JoinAttached(found, join));
    } catch (const std::exception& e) {
      // ssh failing (host key, key, connection, a missing binary) is the likelier cause: say so.
      if (const auto st = ssh->Poll())
        throw std::runtime_error(ssh->Describe(*st) + LastLines(ssh->log_file(), 3));
      throw;
    }
    return std::make_unique<DdsLink<Role>>(spec.name, *dds, o.run_id, nullptr, state_timeout,
                                           std::move(attached), o.out_dir, o.append_logs,
                                           std::move(ssh));
  }
  if (!launched) launched = LaunchLocal(spec, Role::kExecutable, common, o);
  return std::make_unique<DdsLink<Role>>(spec.name, *dds, o.run_id, std::move(launched),
                                         state_timeout);
}

const char* ExecutableOf(const ParticipantSpec& spec) {
  return spec.role == "brain" ? BrainRole::kExecutable : BodyRole::kExecutable;
}

}  // namespace

LinkSet::LinkSet(const ExperimentConfig& c, const LaunchOptions& o)
    : window_ns_(static_cast<uint64_t>(c.window_ns)) {
  try {
    Start(c, o);
  } catch (...) {
    // ~LinkSet does not run for a constructor that throws. The servers started so far get
    // SIGTERM from their ChildProcess (they have no run to shut down from yet) and die with
    // their Fast DDS files: record what they and we own while all still live, then end them in
    // the destructor's order and remove those files.
    RecordOwnedShm();
    server_killed_ = !shm_owned_.empty();
    TearDown();
    throw;
  }
}

void LinkSet::Start(const ExperimentConfig& c, const LaunchOptions& o) {
  const bool any_dds = std::any_of(c.participants.begin(), c.participants.end(),
                                   [](const ParticipantSpec& p) { return p.link == "dds"; });
  ServerArgs common;
  transport::TransportConfig tc;
  if (any_dds) {
    tc.domain_id = c.domain_id >= 0 ? c.domain_id : transport::DomainIdFromPid();
    tc.profiles_xml = c.dds_profiles_xml;
    tc.participant_profile = c.dds_profile;
    tc.security_dir = c.dds_security_dir;
    tc.security_identity = "orchestrator";
    common.run_id = o.run_id;
    common.domain_id = tc.domain_id;
    common.profiles_xml = tc.profiles_xml;
    common.participant_profile = tc.participant_profile;
    common.security_dir = tc.security_dir;
    // Backstop only (DDS notices a lost orchestrator first): longer than any legitimate silence,
    // i.e. another server's start-up plus a barrier timeout.
    // A paused run keeps it from firing (LinkSet::Hold). transport.server_idle_timeout_s sets it.
    common.idle_timeout_s =
        c.server_idle_timeout_s > 0
            ? c.server_idle_timeout_s
            : std::max<int64_t>(10, (c.startup_timeout_ms + 2 * c.barrier_timeout_ms) / 1000 + 5);
    // A peer (server or orchestrator) frozen for less than the barrier timeout must be waited
    // for, not declared gone by DDS: every participant and writer lease of the run is longer
    // than the timeout. Local processes are watched through pidfds, so their deaths are still
    // noticed at once; only a remote peer's is noticed after the lease.
    tc.peer_lease = std::chrono::milliseconds(PeerLeaseMs(c.barrier_timeout_ms));
    common.peer_lease_ms = tc.peer_lease.count();
    domain_id_ = tc.domain_id;
    // The local servers start first: building their engines and participants then overlaps
    // the creation of ours (about 90 ms), and their READY announcement is latched, so none is
    // missed. (Not with `replace`: a test may put another link in their place.)
    if (!o.replace) {
      for (const ParticipantSpec& spec : c.participants) {
        if (spec.link != "dds" || spec.launcher != "local") continue;
        if (spec.role != "brain" && spec.role != "body") continue;  // refused below, by name
        try {
          launched_.emplace(spec.name, LaunchLocal(spec, ExecutableOf(spec), common, o));
        } catch (const std::exception& e) {
          throw std::runtime_error(spec.where + ": participant '" + spec.name + "': " + e.what());
        }
      }
    }
    participant_ = std::make_unique<transport::Participant>(tc, "vorloop orchestrator");
    clock_writer_ = participant_->MakeWriter<rosgraph_msgs::msg::Clock>(
        transport::topics::kRos2Clock, tc.observer_writer_profile);
    clock_ = std::make_unique<rosgraph_msgs::msg::Clock>();
  }
  // A state transfer of a few MB takes milliseconds; the barrier timeout bounds it generously.
  const auto state_timeout =
      std::chrono::milliseconds(std::max<int64_t>(c.barrier_timeout_ms, 2000));
  JoinOptions join;  // for attached servers: what a local one gets on its command line
  join.participant = participant_.get();
  join.domain_id = common.domain_id;
  join.run_id = o.run_id;
  join.seed = o.seed;
  join.window_ns = c.window_ns;
  join.peer_lease_ms = common.peer_lease_ms;
  join.idle_timeout_s = common.idle_timeout_s;
  join.timeout = std::chrono::milliseconds(c.startup_timeout_ms);
  for (const ParticipantSpec& spec : c.participants) {
    std::unique_ptr<Link> link;
    try {
      if (o.replace) link = o.replace(spec);
      std::unique_ptr<transport::ChildProcess> launched;
      if (const auto it = launched_.find(spec.name); it != launched_.end()) {
        launched = std::move(it->second);
        launched_.erase(it);
      }
      if (link) {
      } else if (spec.role == "brain")
        link = MakeLink<BrainRole>(spec, o, participant_.get(), common, state_timeout, join,
                                   std::move(launched));
      else if (spec.role == "body")
        link = MakeLink<BodyRole>(spec, o, participant_.get(), common, state_timeout, join,
                                  std::move(launched));
      else
        throw std::runtime_error("unknown role '" + spec.role + "'");
    } catch (const std::exception& e) {
      throw std::runtime_error(spec.where + ": participant '" + spec.name + "': " + e.what());
    }
    view_.push_back(link.get());
    if (link->server_link() == nullptr) local_.push_back(link.get());
    links_.push_back(std::move(link));
  }
  std::vector<transport::ServerLink*> remote;
  for (Link* l : view_)
    if (l->server_link() != nullptr) remote.push_back(l->server_link());
  if (!remote.empty()) {
    transport::BarrierOptions bo;
    bo.ready_timeout = std::chrono::milliseconds(c.startup_timeout_ms);
    bo.reply_timeout = std::chrono::milliseconds(c.barrier_timeout_ms);
    bo.window_duration = std::chrono::nanoseconds(c.window_ns);
    barrier_ = std::make_unique<transport::Barrier>(remote, bo);
    const transport::BarrierResult ready = barrier_->WaitReady();
    if (!ready.ok) {
      std::string logs, said;
      for (const ParticipantSpec& p : c.participants) {
        if (p.link != "dds") continue;
        const std::filesystem::path log = o.out_dir / (p.name + "_server.log");
        logs += (logs.empty() ? "" : ", ") + log.string();
        // A server that refused its config says why in its log: show that line here, so that
        // the user does not only read "exited with code 2" (issue 11, defect 9).
        const std::string line = LastErrorLine(log);
        if (!line.empty()) said += "; " + p.name + " said: " + line;
      }
      throw std::runtime_error("participants did not become ready: " + ready.detail + said +
                               " (server logs: " + logs + ")");
    }
    // What the run's processes own in /dev/shm, while they all live: the only files the
    // clean-up after a killed server may remove (shm_cleanup.h). Every participant has created
    // its segment and its listening ports by now.
    RecordOwnedShm();
  }
}

void LinkSet::RecordOwnedShm() {
  shm_owned_.clear();
  const auto add = [this](pid_t pid) {
    std::vector<transport::ShmFile> f = transport::OwnedShmFiles(pid);
    shm_owned_.insert(shm_owned_.end(), f.begin(), f.end());
  };
  if (participant_) add(::getpid());
  for (auto& l : links_)
    if (const transport::ChildProcess* p = l->process(); p != nullptr) add(p->pid());
  for (const auto& [name, p] : launched_) add(p->pid());
}

LinkSet::LinkSet(std::vector<std::unique_ptr<Link>> local_links) : links_(std::move(local_links)) {
  for (auto& l : links_) {
    view_.push_back(l.get());
    local_.push_back(l.get());
  }
}

LinkSet::~LinkSet() { TearDown(); }

void LinkSet::TearDown() {
  barrier_.reset();
  clock_writer_.reset();
  links_.clear();     // the DDS clients before the participant they belong to (reaps the servers)
  launched_.clear();  // servers started for links that were never made (a failed start)
  participant_.reset();
  // A server that was killed left its shared memory behind; our participant is gone too, so of
  // what the run owned, whatever nobody else uses now is dead.
  if (server_killed_) transport::RemoveDeadShmFiles(shm_owned_);
}

int64_t PeerLeaseMs(int64_t barrier_timeout_ms) {
  return barrier_timeout_ms + std::max<int64_t>(2000, barrier_timeout_ms / 2);
}

Link* LinkSet::Find(const std::string& name) const {
  for (Link* l : view_)
    if (l->name() == name) return l;
  return nullptr;
}

Link* LinkSet::FindRole(const std::string& role) const {
  for (Link* l : view_)
    if (l->role() == role) return l;
  return nullptr;
}

void LinkSet::ResumeAt(uint64_t window) {
  if (barrier_) {
    const transport::BarrierResult r = barrier_->ResumeAt(window);
    if (!r.ok)
      throw std::runtime_error("cannot resume at window " + std::to_string(window) + ": " +
                               r.detail);
  }
  next_window_ = window;
}

void LinkSet::Hold(uint64_t window) {
  if (barrier_) static_cast<void>(barrier_->Hold(window));  // a lost hold is repeated soon
}

std::string LinkSet::WithHost(const std::string& server, const std::string& detail) const {
  Link* l = Find(server);
  // A server on another host is named with that host: the user has to know where to look.
  if (l == nullptr || l->process() != nullptr || l->server_link() == nullptr) return detail;
  return detail + " (participant '" + server + "' on " + l->where() + ")";
}

LinkStepResult LinkSet::Step(uint64_t window, const std::function<void()>& meanwhile) {
  std::exception_ptr meanwhile_error;
  LinkStepResult r = StepAll(window, meanwhile, &meanwhile_error);
  if (!meanwhile_error) return r;
  if (r.ok) std::rethrow_exception(meanwhile_error);
  // Both failed: the window's failure leads, the other is added rather than lost.
  try {
    std::rethrow_exception(meanwhile_error);
  } catch (const std::exception& e) {
    r.detail += std::string(" (and the work done meanwhile failed: ") + e.what() + ")";
  } catch (...) {
    r.detail += " (and the work done meanwhile failed)";
  }
  return r;
}

LinkStepResult LinkSet::StepAll(uint64_t window, const std::function<void()>& meanwhile,
                                std::exception_ptr* meanwhile_error) {
  LinkStepResult r;
  const auto t0 = Clock::now();
  if (barrier_) {  // 1. every server gets its input and starts computing
    const transport::BarrierResult sent = barrier_->Send(window);
    if (!sent.ok) return {false, sent.server, WithHost(sent.server, sent.detail), {}, {}};
  }
  if (meanwhile || !taps_.empty()) {  // 2. the taps' and the caller's work while servers compute
    try {
      for (StepTap* t : taps_) t->Meanwhile();
      if (meanwhile) meanwhile();
    } catch (...) {
      *meanwhile_error = std::current_exception();
    }
  }
  std::chrono::nanoseconds local_compute{0};
  for (Link* l : local_) {  // 3. meanwhile, the in-process engines, one after the other
    std::string detail;
    if (!l->StepLocal(window, window_ns_, &detail))
      return {
          false,
          l->name(),
          "participant '" + l->name() + "' failed window " + std::to_string(window) + ": " + detail,
          {},
          {}};
    local_compute += l->last_compute();
  }
  // The critical path: the in-process engines run one after the other, the servers in parallel.
  r.max_compute = local_compute;
  if (barrier_) {  // 4. the barrier: every server's reply for this window
    const transport::BarrierResult done = barrier_->Wait(window);
    if (!done.ok) return {false, done.server, WithHost(done.server, done.detail), {}, {}};
    for (Link* l : view_)
      if (l->server_link() != nullptr) r.max_compute = std::max(r.max_compute, l->last_compute());
  }
  r.round_trip = Clock::now() - t0;
  ++next_window_;
  if (clock_writer_) {  // simulated time at the end of the window; never blocks (keep-last)
    const uint64_t t_ns = (window + 1) * window_ns_;
    clock_->clock().sec(static_cast<int32_t>(t_ns / 1'000'000'000));
    clock_->clock().nanosec(static_cast<uint32_t>(t_ns % 1'000'000'000));
    clock_writer_->Write(*clock_);
  }
  for (StepTap* t : taps_) t->AfterStep(window, view_);
  return r;
}

std::string LinkSet::Stop(const std::string& reason) {
  if (stopped_) return "";
  stopped_ = true;
  std::string report;
  std::vector<std::string> silent;
  if (barrier_) silent = barrier_->Shutdown(reason);
  for (auto& l : links_) {
    if (transport::ChildProcess* p = l->process(); p != nullptr) {
      // A server that confirmed the shutdown still writes its final files (weights): it gets
      // time to exit by itself. One that did not confirm (dead or hung) is stopped at once.
      const bool confirmed = std::find(silent.begin(), silent.end(), l->name()) == silent.end();
      std::optional<transport::ExitStatus> st;
      if (confirmed) st = p->WaitFor(std::chrono::seconds(10));
      if (!st) st = p->Stop(std::chrono::seconds(2));
      process_cpu_.push_back({l->name(), st->cpu});
      if (!confirmed || !st->ok())
        report += l->name() + (confirmed ? "" : " (did not confirm the shutdown)") + ": " +
                  st->Describe() + "\n";
      server_killed_ = server_killed_ || st->signaled;
    }
    // An attached server that did not confirm the shutdown (cut off, dead) sends no files.
    if (l->process() == nullptr && l->server_link() != nullptr &&
        std::find(silent.begin(), silent.end(), l->name()) != silent.end()) {
      report += l->name() + " on " + l->where() +
                " did not confirm the shutdown: its final files (weights, log) are not here\n";
      continue;
    }
    try {
      l->Finish();
    } catch (const std::exception& e) {
      report += l->name() + ": writing its final files failed: " + e.what() + "\n";
    }
  }
  return report;
}

std::string LinkSet::TimingsJson() const { return barrier_ ? barrier_->TimingsJson() : "{}"; }

}  // namespace vorloop::orchestrator
