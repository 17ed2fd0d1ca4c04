#include "orchestrator/control.h"

#include <unistd.h>

#include <algorithm>
#include <cstdlib>
#include <future>
#include <map>
#include <random>

#include "common/transport/dds.h"
#include "common/transport/histogram.h"
#include "orchestrator/tf_chain.h"
#include "vorloop/vorloop_control.h"
#include "vorloop/vorloop_controlPubSubTypes.h"

namespace vorloop::transport {
// The control types are wire types of their own IDL file (idl/vorloop_control.idl); their traits
// live here, next to their only users.
template <>
struct MsgTraits<vorloop::ctl::RunAnnouncement> {
  using PubSubType = vorloop::ctl::RunAnnouncementPubSubType;
};
template <>
struct MsgTraits<vorloop::ctl::ControlRequest> {
  using PubSubType = vorloop::ctl::ControlRequestPubSubType;
};
template <>
struct MsgTraits<vorloop::ctl::ControlReply> {
  using PubSubType = vorloop::ctl::ControlReplyPubSubType;
};
}  // namespace vorloop::transport

namespace vorloop::orchestrator {

namespace {

using Clock = std::chrono::steady_clock;

constexpr const char* kRunsTopic = "vl/control/runs";
constexpr const char* kRequestTopic = "vl/control/request";
constexpr const char* kReplyTopic = "vl/control/reply";
constexpr const char* kQos = "vl_control";

transport::TransportConfig ToTransportConfig(const ControlTransport& t) {
  transport::TransportConfig c;
  c.domain_id = t.domain_id;
  c.profiles_xml = t.profiles_xml;
  c.participant_profile = t.participant_profile;
  c.writer_profile = kQos;
  c.reader_profile = kQos;
  return c;
}

double MsBetween(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

std::string HostName() {
  char buf[256] = {};
  if (::gethostname(buf, sizeof buf - 1) != 0) return "unknown";
  return buf;
}

}  // namespace

ControlTransport DefaultControlTransport(const std::filesystem::path& profiles_xml,
                                         const std::string& participant_profile) {
  ControlTransport t;
  t.profiles_xml = profiles_xml;
  t.participant_profile = participant_profile;
  if (const char* d = std::getenv("VORLOOP_CONTROL_DOMAIN"); d != nullptr && *d != '\0') {
    char* end = nullptr;
    const long v = std::strtol(d, &end, 10);
    if (*end != '\0' || v < 0 || v > 232)
      throw std::runtime_error(std::string("VORLOOP_CONTROL_DOMAIN='") + d +
                               "': expected a DDS domain id 0..232");
    t.domain_id = static_cast<int>(v);
  }
  return t;
}

// ---------------------------------------------------------------------------------------------
// The loop's side

struct RunController::Impl {
  RunController* owner;
  TfChain& tfs;
  ControlOptions o;
  std::ostream& log;
  std::string host = HostName();

  std::unique_ptr<transport::Participant> participant;
  std::unique_ptr<transport::Writer<ctl::RunAnnouncement>> announce;
  std::unique_ptr<transport::Reader<ctl::ControlRequest>> requests;
  std::unique_ptr<transport::Writer<ctl::ControlReply>> replies;
  ctl::ControlRequest request;  // reused: taking a sample allocates nothing after the first

  std::string status{"running"};
  std::string announced_status;
  uint64_t window{0};
  Clock::time_point last_announce{};
  bool paused{false}, stop{false};
  uint64_t steps_left{0};

  // Replies given, by request id, so that a repeated request gets the same answer (bounded).
  std::map<uint64_t, ctl::ControlReply> answered;
  struct PendingSwap {
    uint64_t request_id;  // 0: from --watch-plugins
    std::string tf;
    Clock::time_point received;
  };
  std::vector<PendingSwap> pending;
  // Swaps whose plugin a loader thread is loading (file check, hash, dlopen, create: up to
  // hundreds of ms on a busy disk, which must not stall the loop); adopted by Collect at the
  // first barrier after they are done.
  struct Loading {
    std::unique_ptr<TfChain::SwapLoad> load;
    std::future<void> done;  // declared after `load`: destroyed, i.e. waited for, first
  };
  std::vector<Loading> loading;

  struct Watched {
    std::filesystem::path file;
    std::optional<FileStamp> known, candidate;
  };
  std::vector<Watched> watched;
  Clock::time_point last_watch{};
  transport::LogHistogram poll;  // BeforeWindow without pauses: what control costs the loop

  Impl(RunController* r, TfChain& t, ControlOptions opt, std::ostream& l)
      : owner(r), tfs(t), o(std::move(opt)), log(l) {
    if (o.topic) {
      participant = std::make_unique<transport::Participant>(ToTransportConfig(o.transport),
                                                             "vorloop orchestrator control");
      announce = participant->MakeWriter<ctl::RunAnnouncement>(kRunsTopic);
      requests = participant->MakeReader<ctl::ControlRequest>(kRequestTopic);
      replies = participant->MakeWriter<ctl::ControlReply>(kReplyTopic);
    }
    watched.resize(tfs.size());
    tfs.set_swap_listener([this](const SwapRecord& s) { OnSwap(s); });
  }

  void Announce(bool force) {
    if (!announce) return;
    const auto now = Clock::now();
    if (!force && status == announced_status && now - last_announce < o.announce_period) return;
    ctl::RunAnnouncement a;
    a.run_id(o.run_id);
    a.run_name(o.run_name);
    a.run_dir(o.run_dir.string());
    a.host(host);
    a.pid(::getpid());
    a.window(window);
    a.windows(o.windows);
    a.status(status);
    static_cast<void>(announce->Write(a));  // best effort: a lost one is repeated soon
    announced_status = status;
    last_announce = now;
  }

  void Event(ControlEvent e) {
    log << "control: window " << e.window << ": " << e.command << " (" << e.origin << ") "
        << (e.ok ? "done" : "refused") << (e.detail.empty() ? "" : ": " + e.detail) << "\n"
        << std::flush;
    owner->events_.push_back(std::move(e));
    if (owner->OnControlEvent) owner->OnControlEvent(owner->events_.back());
  }

  void Reply(uint64_t request_id, bool ok, uint64_t at, const std::string& detail) {
    ctl::ControlReply r;
    r.request_id(request_id);
    r.run_id(o.run_id);
    r.ok(ok);
    r.window(at);
    r.status(status);
    r.detail(detail);
    if (replies) static_cast<void>(replies->Write(r));
    if (answered.size() >= 256) answered.erase(answered.begin());
    answered[request_id] = r;
  }

  bool ForUs(const ctl::ControlRequest& q) const {
    return q.run() == std::to_string(o.run_id) || q.run() == o.run_name ||
           q.run() == o.run_dir.string();
  }

  void Handle(const ctl::ControlRequest& q, uint64_t k) {
    if (!ForUs(q)) return;
    if (const auto it = answered.find(q.request_id()); it != answered.end()) {
      if (replies) static_cast<void>(replies->Write(it->second));  // the requester repeated
      return;
    }
    for (const PendingSwap& p : pending)
      if (p.request_id == q.request_id()) return;  // answered after its first step
    const auto received = Clock::now();
    const std::string& c = q.command();
    ControlEvent e{k, c, "control topic", true, "", std::nullopt, 0.0};
    if (c == "pause") {
      paused = true;
      steps_left = 0;
      status = "paused";
      e.detail = "holding before window " + std::to_string(k);
    } else if (c == "resume") {
      paused = false;
      steps_left = 0;
      status = "running";
    } else if (c == "step") {
      if (q.steps() == 0) {
        e.ok = false;
        e.detail = "step needs a number of windows >= 1";
      } else {
        paused = true;
        steps_left = q.steps();
        status = "stepping";
        e.detail = "windows " + std::to_string(k) + ".." + std::to_string(k + q.steps() - 1) +
                   ", then paused";
      }
    } else if (c == "stop") {
      stop = true;
      status = "stopped";
      e.detail = "the run ends before window " + std::to_string(k);
    } else if (c == "swap") {
      if (q.tf().empty() || q.plugin().empty()) {
        e.ok = false;
        e.detail = "swap needs a transfer function (--tf) and a plugin file (--plugin)";
      } else {
        pending.push_back({q.request_id(), q.tf(), received});
        SwapRequest s{q.tf(), q.plugin(), std::nullopt,
                      "control request " + std::to_string(q.request_id())};
        if (q.has_params()) s.params_yaml = q.params_yaml();
        // OnSwap replies: now if refused or decided now (paused), else after its first step.
        StartSwap(s, k);
        return;
      }
    } else {
      e.ok = false;
      e.detail = "unknown command '" + c + "' (expected pause, resume, step, stop or swap)";
    }
    Reply(q.request_id(), e.ok, k, e.detail);
    e.reply_ms = MsBetween(received, Clock::now());
    Event(std::move(e));
  }

  /// The loop will hold before the current window (not stepping, not stopping).
  bool Held() const { return paused && steps_left == 0 && !stop; }

  void OnSwap(const SwapRecord& s) {
    const auto it = std::find_if(pending.begin(), pending.end(),
                                 [&](const PendingSwap& p) { return p.tf == s.tf; });
    if (it == pending.end()) {
      // A swap accepted while paused (already answered) whose first step then failed after all.
      Event({s.window, "swap", "accepted earlier", s.ok, s.reason, s, 0.0});
      return;
    }
    const PendingSwap p = *it;
    pending.erase(it);
    if (p.request_id != 0) Reply(p.request_id, s.ok, s.window, s.reason);
    ControlEvent e{s.window, "swap", p.request_id != 0 ? "control topic" : "watch", s.ok, s.reason,
                   s,        0.0};
    e.reply_ms = MsBetween(p.received, Clock::now());
    Event(std::move(e));
  }

  void Poll(uint64_t k) {
    if (!requests) return;
    while (requests->Take(&request)) Handle(request, k);
  }

  void Watch(uint64_t k) {
    if (!o.watch_plugins) return;
    const auto now = Clock::now();
    if (now - last_watch < o.watch_period) return;
    last_watch = now;
    for (std::size_t i = 0; i < watched.size(); ++i) {
      Watched& w = watched[i];
      const std::filesystem::path& file = tfs.library_file(i);
      const std::optional<FileStamp> st = StampOf(file);
      if (file != w.file) {  // first poll, or a swap loaded another file: that is the one now
        w = {file, st, std::nullopt};
        continue;
      }
      if (!st || st == w.known) continue;
      if (st != w.candidate) {  // changed since the last poll: maybe still being written
        w.candidate = st;
        continue;
      }
      w.known = st;  // unchanged for one period: a finished rebuild (or a broken one: not retried)
      w.candidate.reset();
      pending.push_back({0, tfs.names()[i], now});
      StartSwap({tfs.names()[i], file, std::nullopt, "--watch-plugins"}, k);
    }
  }

  /// Begins a swap and hands its loading to a loader thread (inline if no thread can be made).
  void StartSwap(const SwapRequest& s, uint64_t k) {
    std::optional<TfChain::SwapLoad> begun = tfs.BeginSwap(s, k);
    if (!begun) return;  // refused at once: OnSwap has replied
    auto load = std::make_unique<TfChain::SwapLoad>(std::move(*begun));
    TfChain::SwapLoad* raw = load.get();
    std::future<void> done;
    try {
      done = std::async(std::launch::async, [raw] { TfChain::Load(*raw); });
    } catch (const std::system_error&) {
      TfChain::Load(*raw);
      std::promise<void> loaded;
      loaded.set_value();
      done = loaded.get_future();
    }
    loading.push_back({std::move(load), std::move(done)});
    Collect(k);
  }

  /// Adopts the swaps whose loading is done: pending for window k, or refused (OnSwap replies);
  /// a swap adopted while the loop holds before window k is decided now by its trial step.
  void Collect(uint64_t k) {
    for (std::size_t i = 0; i < loading.size();) {
      if (loading[i].done.wait_for(std::chrono::seconds(0)) != std::future_status::ready) {
        ++i;
        continue;
      }
      loading[i].done.get();
      TfChain::SwapLoad s = std::move(*loading[i].load);
      loading.erase(loading.begin() + static_cast<std::ptrdiff_t>(i));
      const std::string tf = s.record.tf;
      if (tfs.AdoptSwap(std::move(s), k) && Held())
        static_cast<void>(tfs.DecideSwapNow(tf, o.run_id));
    }
  }
};

RunController::RunController(TfChain& tfs, ControlOptions options, std::ostream& log)
    : impl_(std::make_unique<Impl>(this, tfs, std::move(options), log)) {
  if (impl_->o.start_paused && impl_->requests) {
    impl_->paused = true;
    impl_->status = "paused";
    log << "control: paused before the first window (--paused); resume or step it with "
           "`orchestrator control RUN resume|step N`\n"
        << std::flush;
  }
  impl_->Announce(true);
}

RunController::~RunController() = default;

bool RunController::BeforeWindow(uint64_t k) {
  Impl& m = *impl_;
  const auto t0 = Clock::now();
  const bool was_held = m.paused && m.steps_left == 0;
  m.window = k;
  m.Poll(k);
  m.Watch(k);
  m.Collect(k);
  bool held = was_held;
  Clock::time_point last_hold{};
  while (m.paused && m.steps_left == 0 && !m.stop) {
    held = true;
    m.status = "paused";
    m.Announce(false);
    if (m.o.hold && Clock::now() - last_hold >= m.o.hold_period) {
      m.o.hold(k);
      last_hold = Clock::now();
    }
    // A swap loading while paused is adopted within 5 ms of being loaded.
    const auto wait = std::chrono::milliseconds(m.loading.empty() ? 50 : 5);
    if (m.requests && m.requests->WaitTake(&m.request, wait))
      m.Handle(m.request, k);
    else if (!m.requests)
      break;  // nobody can resume: never hold forever
    m.Watch(k);
    m.Collect(k);
  }
  if (m.stop) {
    m.status = "stopped";
    m.Announce(true);
    return false;
  }
  if (m.steps_left > 0) {
    --m.steps_left;
    m.status = "stepping";
  } else {
    m.status = "running";
  }
  m.Announce(false);
  if (!held) m.poll.Record(Clock::now() - t0);
  return true;
}

void RunController::AfterWindow(uint64_t k) { impl_->window = k + 1; }

void RunController::RefuseLoadingSwaps(const std::string& status, uint64_t k) {
  // A swap still loading is refused (and its requester answered) rather than dropped unsaid.
  for (Impl::Loading& l : impl_->loading) {
    l.done.wait();
    l.load->record.ok = false;
    l.load->record.reason = "the run ended (" + status + ") at window " + std::to_string(k) +
                            " before the plugin had loaded";
    static_cast<void>(impl_->tfs.AdoptSwap(std::move(*l.load), k));
  }
  impl_->loading.clear();
}

void RunController::Finish(const std::string& status, uint64_t k) {
  impl_->status = status;
  impl_->window = k;
  // Best effort: a few copies, so that a watching `ps` very likely sees the end.
  for (int i = 0; i < 3; ++i) impl_->Announce(true);
}

nlohmann::json RunController::SummaryJson() const {
  nlohmann::json events = nlohmann::json::array();
  for (const ControlEvent& e : events_) {
    nlohmann::json j = {{"window", e.window}, {"command", e.command}, {"origin", e.origin},
                        {"ok", e.ok},         {"detail", e.detail},   {"reply_ms", e.reply_ms}};
    events.push_back(j);
  }
  return {{"events", events},
          {"poll_us", nlohmann::json::parse(impl_->poll.ToJson())},
          {"poll_definition",
           "per window not spent paused: taking control requests, watching plugin files, "
           "announcing the run (swaps included)"}};
}

// ---------------------------------------------------------------------------------------------
// The requester's side

std::vector<RunInfo> ListRuns(const ControlTransport& t, std::chrono::milliseconds listen) {
  transport::Participant p(ToTransportConfig(t), "vorloop control client");
  auto reader = p.MakeReader<ctl::RunAnnouncement>(kRunsTopic);
  std::map<uint64_t, RunInfo> runs;
  const auto deadline = Clock::now() + listen;
  ctl::RunAnnouncement a;
  for (;;) {
    const auto left = deadline - Clock::now();
    if (left <= Clock::duration::zero()) break;
    if (!reader->WaitTake(&a, left)) continue;
    runs[a.run_id()] = {a.run_id(), a.run_name(), a.run_dir(), a.host(),
                        a.status(), a.pid(),      a.window(),  a.windows()};
  }
  std::vector<RunInfo> out;
  for (auto& [id, r] : runs) out.push_back(std::move(r));
  std::sort(out.begin(), out.end(),
            [](const RunInfo& a, const RunInfo& b) { return a.run_name < b.run_name; });
  return out;
}

ControlResult SendControl(const ControlTransport& t, const ControlCommand& c,
                          std::chrono::milliseconds timeout) {
  transport::Participant p(ToTransportConfig(t), "vorloop control client");
  auto writer = p.MakeWriter<ctl::ControlRequest>(kRequestTopic);
  auto reader = p.MakeReader<ctl::ControlReply>(kReplyTopic);
  std::random_device rd;
  ctl::ControlRequest q;
  q.request_id((static_cast<uint64_t>(rd()) << 32 | rd()) | 1u);  // never 0 (0 = watch)
  q.run(c.run);
  q.command(c.command);
  q.steps(c.steps);
  q.tf(c.tf);
  q.plugin(c.plugin);
  q.has_params(c.params_yaml.has_value());
  q.params_yaml(c.params_yaml.value_or(""));
  ControlResult out;
  const auto start = Clock::now(), deadline = start + timeout;
  std::optional<Clock::time_point> first_write;
  auto next_write = start;
  ctl::ControlReply r;
  while (Clock::now() < deadline) {
    // Until discovery matched the run's reader, a best-effort write reaches nobody; repeat.
    if (Clock::now() >= next_write) {
      if (writer->matched_readers() > 0) {
        static_cast<void>(writer->Write(q));
        if (!first_write) first_write = Clock::now();
      }
      next_write = Clock::now() + std::chrono::milliseconds(20);
    }
    if (!reader->WaitTake(&r, std::chrono::milliseconds(5))) continue;
    if (r.request_id() != q.request_id()) continue;
    out.answered = true;
    out.ok = r.ok();
    out.run_id = r.run_id();
    out.window = r.window();
    out.status = r.status();
    out.detail = r.detail();
    out.reply_ms = MsBetween(first_write.value_or(start), Clock::now());
    return out;
  }
  return out;
}

}  // namespace vorloop::orchestrator
