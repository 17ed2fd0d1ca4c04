#include "orchestrator/engines.h"

#include <algorithm>
#include <fstream>
#include <optional>
#include <sstream>
#include <stdexcept>

#include "body_server/body_service.h"
#include "brain_server/brain_service.h"
#include "common/server_args.h"
#include "common/transport/barrier.h"
#include "common/transport/transport_config.h"

namespace vorloop::orchestrator {

namespace {

using Clock = std::chrono::steady_clock;

/// Both engines in this process, stepped one after the other.
class InProcessEngines final : public Engines {
 public:
  InProcessEngines(const ExperimentConfig& c, const EngineOptions& o)
      : brain_(c.brain_config, o.seed),
        body_(c.body_config, c.body_urdf),
        out_dir_(o.out_dir),
        window_ns_(static_cast<uint64_t>(c.window_ns)) {}

  msg::BrainInput& brain_input() override { return brain_in_; }
  msg::JointCommands& body_input() override { return body_in_; }
  EngineStepResult Step(uint64_t window) override {
    EngineStepResult r;
    const auto t0 = Clock::now();
    std::string detail;
    if (brain_.Step(window, window_ns_, brain_in_, &brain_out_, &detail) != msg::STEP_OK)
      return {false, "brain", "brain, window " + std::to_string(window) + ": " + detail, {}, {}};
    const auto t1 = Clock::now();
    if (body_.Step(window, window_ns_, body_in_, &body_out_, &detail) != msg::STEP_OK)
      return {false, "body", "body, window " + std::to_string(window) + ": " + detail, {}, {}};
    const auto t2 = Clock::now();
    brain_out_.window(window);
    body_out_.window(window);
    r.round_trip = t2 - t0;
    r.max_compute = std::max(t1 - t0, t2 - t1);
    return r;
  }
  const msg::BrainOutput& brain_output() const override { return brain_out_; }
  const msg::JointState& body_output() const override { return body_out_; }
  std::string Stop(const std::string&) override {
    if (!out_dir_.empty()) brain_.WriteWeights(out_dir_);
    return "";
  }
  std::string TimingsJson() const override { return "{}"; }
  std::string BrainConfigHash() const override { return brain_.config_sha256(); }
  std::string BodyConfigHash() const override { return body_.config_sha256(); }

 private:
  brain::BrainService brain_;
  body::BodyService body_;
  std::filesystem::path out_dir_;
  uint64_t window_ns_;
  msg::BrainInput brain_in_;
  msg::BrainOutput brain_out_;
  msg::JointCommands body_in_;
  msg::JointState body_out_;
};

/// Two server processes on this machine, driven through the DDS barrier.
class DdsEngines final : public Engines {
 public:
  DdsEngines(const ExperimentConfig& c, const EngineOptions& o) {
    transport::TransportConfig tc;
    tc.domain_id = c.domain_id >= 0 ? c.domain_id : transport::DomainIdFromPid();
    tc.profiles_xml = c.dds_profiles_xml;
    tc.participant_profile = c.dds_profile;

    ServerArgs common;
    common.run_id = o.run_id;
    common.domain_id = tc.domain_id;
    common.profiles_xml = tc.profiles_xml;
    common.participant_profile = tc.participant_profile;
    // Backstop only (DDS notices a lost orchestrator first): longer than any legitimate silence,
    // i.e. the other server's start-up plus a barrier timeout.
    common.idle_timeout_s =
        std::max<int64_t>(10, (c.startup_timeout_ms + 2 * c.barrier_timeout_ms) / 1000 + 5);

    ServerArgs brain = common;
    brain.name = "brain";
    brain.config = c.brain_config;
    brain.seed = o.seed;
    brain.out_dir = o.out_dir;
    ServerArgs body = common;
    body.name = "body";
    body.config = c.body_config;
    body.urdf = c.body_urdf;

    brain_proc_ = Launch(o, "brain_server", brain);
    body_proc_ = Launch(o, "body_server", body);

    participant_ = std::make_unique<transport::Participant>(tc, "vorloop orchestrator");
    brain_client_ = std::make_unique<transport::ServerClient<msg::BrainInput, msg::BrainOutput>>(
        *participant_, "brain", o.run_id);
    body_client_ = std::make_unique<transport::ServerClient<msg::JointCommands, msg::JointState>>(
        *participant_, "body", o.run_id);
    brain_client_->WatchProcess(brain_proc_.get());
    body_client_->WatchProcess(body_proc_.get());
    transport::BarrierOptions bo;
    bo.ready_timeout = std::chrono::milliseconds(c.startup_timeout_ms);
    bo.reply_timeout = std::chrono::milliseconds(c.barrier_timeout_ms);
    bo.window_duration = std::chrono::nanoseconds(c.window_ns);
    barrier_ = std::make_unique<transport::Barrier>(
        std::vector<transport::ServerLink*>{brain_client_.get(), body_client_.get()}, bo);
    const transport::BarrierResult ready = barrier_->WaitReady();
    if (!ready.ok) {
      const std::string logs = " (server logs: " + (o.out_dir / "brain_server.log").string() +
                               ", " + (o.out_dir / "body_server.log").string() + ")";
      throw std::runtime_error("servers did not become ready: " + ready.detail + logs);
    }
  }

  ~DdsEngines() override {
    barrier_.reset();
    brain_client_.reset();
    body_client_.reset();
    participant_.reset();
  }

  msg::BrainInput& brain_input() override { return brain_client_->next_input(); }
  msg::JointCommands& body_input() override { return body_client_->next_input(); }
  EngineStepResult Step(uint64_t window) override {
    const auto t0 = Clock::now();
    const transport::BarrierResult r = barrier_->Step(window);
    EngineStepResult out;
    out.round_trip = Clock::now() - t0;
    if (!r.ok) {
      out.ok = false;
      out.server = r.server;
      out.detail = r.detail;
      return out;
    }
    out.max_compute = std::chrono::nanoseconds(
        std::max(brain_client_->last_compute_ns(), body_client_->last_compute_ns()));
    return out;
  }
  const msg::BrainOutput& brain_output() const override { return brain_client_->output(); }
  const msg::JointState& body_output() const override { return body_client_->output(); }
  std::string Stop(const std::string& reason) override {
    std::string report;
    const std::vector<std::string> silent = barrier_->Shutdown(reason);
    // A server that confirmed the shutdown still writes its final files (weights): it gets time
    // to exit by itself. One that did not confirm (dead or hung) is stopped at once.
    for (auto* p : {brain_proc_.get(), body_proc_.get()}) {
      const bool confirmed = std::find(silent.begin(), silent.end(),
                                       p == brain_proc_.get() ? "brain" : "body") == silent.end();
      std::optional<transport::ExitStatus> st;
      if (confirmed) st = p->WaitFor(std::chrono::seconds(10));
      if (!st) st = p->Stop(std::chrono::seconds(2));
      if (!confirmed || !st->ok())
        report += p->name() + (confirmed ? "" : " (did not confirm the shutdown)") + ": " +
                  st->Describe() + "\n";
    }
    return report;
  }
  std::string TimingsJson() const override { return barrier_->TimingsJson(); }
  std::string BrainConfigHash() const override { return brain_client_->hello().config_sha256(); }
  std::string BodyConfigHash() const override { return body_client_->hello().config_sha256(); }

 private:
  static std::unique_ptr<transport::ChildProcess> Launch(const EngineOptions& o,
                                                         const std::string& exe,
                                                         const ServerArgs& args) {
    transport::ChildSpec spec;
    spec.executable = o.bin_dir / exe;
    spec.args = args.ToArgs();
    spec.stdout_file = o.out_dir / (exe + ".stdout.log");
    spec.stderr_file = o.out_dir / (exe + ".log");
    return std::make_unique<transport::ChildProcess>(spec);
  }

  std::unique_ptr<transport::ChildProcess> brain_proc_, body_proc_;
  std::unique_ptr<transport::Participant> participant_;
  std::unique_ptr<transport::ServerClient<msg::BrainInput, msg::BrainOutput>> brain_client_;
  std::unique_ptr<transport::ServerClient<msg::JointCommands, msg::JointState>> body_client_;
  std::unique_ptr<transport::Barrier> barrier_;
};

}  // namespace

std::unique_ptr<Engines> StartEngines(const ExperimentConfig& config,
                                      const EngineOptions& options) {
  if (config.transport == "in-process") return std::make_unique<InProcessEngines>(config, options);
  return std::make_unique<DdsEngines>(config, options);
}

}  // namespace vorloop::orchestrator
