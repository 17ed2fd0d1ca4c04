// The roles a participant can have, and the two links that carry a role's messages: a direct call
// into the engine in this process (InProcessLink) or the lockstep protocol over DDS to a server
// process (DdsLink). A role names its engine (the same BrainService / BodyService the servers
// run), its message types, its server executable, and how TF outputs merge into its input.
//
// Adding a role: a traits struct like BrainRole below and one line in MakeLink (participants.cpp).
#pragma once

#include <chrono>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>

#include "body_server/body_service.h"
#include "brain_server/brain_service.h"
#include "common/state/service_state.h"
#include "common/transport/barrier.h"
#include "orchestrator/attach.h"
#include "orchestrator/link.h"
#include "orchestrator/ssh_launcher.h"
#include "transfer_functions/host/cdr_codec.h"
#include "vorloop/vorloop_msgs.h"

namespace vorloop::orchestrator {

/// A link whose messages are typed: observers read outputs and write inputs through it.
template <class In, class Out>
class TypedLink : public Link {
 public:
  /// The input of the next window (the TFs' merged outputs; observers may add requests).
  virtual In& input() = 0;
  virtual const In& input() const = 0;
  /// The output of the last completed window.
  virtual const Out& output() const = 0;

 protected:
  using Link::Link;
};

struct BrainRole {
  using In = msg::BrainInput;
  using Out = msg::BrainOutput;
  using Service = brain::BrainService;
  static constexpr const char* kRole = "brain";
  static constexpr const char* kExecutable = "brain_server";
  static constexpr const char* kInType = "vorloop::msg::BrainInput";
  static constexpr const char* kOutType = "vorloop::msg::BrainOutput";
  /// TFs write DeviceRates; each becomes one device of the next BrainInput.
  static bool Accepts(const std::string& type) { return type == "vorloop::msg::DeviceRates"; }
};

struct BodyRole {
  using In = msg::JointCommands;
  using Out = msg::JointState;
  using Service = body::BodyService;
  static constexpr const char* kRole = "body";
  static constexpr const char* kExecutable = "body_server";
  static constexpr const char* kInType = "vorloop::msg::JointCommands";
  static constexpr const char* kOutType = "vorloop::msg::JointState";
  /// TFs write JointCommands; all of them are concatenated into the next window's commands.
  static bool Accepts(const std::string& type) { return type == kInType; }
};

/// Merging of TF outputs into a role's input, without allocation in steady state.
class InputMerger {
 public:
  void Clear(msg::BrainInput* in) {
    n_devices_ = 0;
    static_cast<void>(in);
  }
  void Clear(msg::JointCommands* in) { in->commands().clear(); }
  bool Merge(msg::BrainInput* in, std::span<const uint8_t> cdr, std::string* why) {
    auto& devices = in->devices();
    if (devices.size() <= n_devices_) devices.resize(n_devices_ + 1);
    return tf::DecodeCdr(cdr, &devices[n_devices_++], why);
  }
  bool Merge(msg::JointCommands* in, std::span<const uint8_t> cdr, std::string* why) {
    if (!tf::DecodeCdr(cdr, &commands_scratch_, why)) return false;
    for (const msg::JointCommand& c : commands_scratch_.commands()) in->commands().push_back(c);
    return true;
  }
  void Finish(msg::BrainInput* in) { in->devices().resize(n_devices_); }
  void Finish(msg::JointCommands*) {}

 private:
  std::size_t n_devices_{0};
  msg::JointCommands commands_scratch_;
};

/// What both link kinds share: ports and input merging over typed messages.
template <class Role>
class RoleLink : public TypedLink<typename Role::In, typename Role::Out> {
 public:
  using In = typename Role::In;
  using Out = typename Role::Out;
  const char* output_type() const override { return Role::kOutType; }
  const char* input_type() const override { return Role::kInType; }
  bool Accepts(const std::string& type) const override { return Role::Accepts(type); }
  bool EncodeOutput(std::vector<uint8_t>* cdr, std::string* why) const override {
    return tf::EncodeCdr(this->output(), cdr, why);
  }
  void ClearInput() override { merger_.Clear(&this->input()); }
  bool MergeInput(const std::string& type, std::span<const uint8_t> cdr,
                  std::string* why) override {
    if (!Role::Accepts(type)) {
      *why = std::string("participant '") + this->name() + "' (" + Role::kRole +
             ") does not read " + type;
      return false;
    }
    return merger_.Merge(&this->input(), cdr, why);
  }
  void FinishInput() override { merger_.Finish(&this->input()); }
  bool EncodeInput(std::vector<uint8_t>* cdr, std::string* why) const override {
    return tf::EncodeCdr(this->input(), cdr, why);
  }
  bool DecodeInput(std::span<const uint8_t> cdr, std::string* why) override {
    return tf::DecodeCdr(cdr, &this->input(), why);
  }

 protected:
  explicit RoleLink(std::string name) : TypedLink<In, Out>(std::move(name), Role::kRole) {}

 private:
  InputMerger merger_;
};

/// The engine inside the orchestrator's process: window k is a direct call.
template <class Role>
class InProcessLink final : public RoleLink<Role> {
 public:
  InProcessLink(std::string name, std::unique_ptr<typename Role::Service> service,
                std::filesystem::path out_dir)
      : RoleLink<Role>(std::move(name)),
        service_(std::move(service)),
        out_dir_(std::move(out_dir)) {}

  typename Role::In& input() override { return in_; }
  const typename Role::In& input() const override { return in_; }
  const typename Role::Out& output() const override { return out_; }
  bool StepLocal(uint64_t window, uint64_t duration_ns, std::string* detail) override {
    in_.window(window);
    const auto t0 = std::chrono::steady_clock::now();
    const bool ok = service_->Step(window, duration_ns, in_, &out_, detail) == msg::STEP_OK;
    compute_ = std::chrono::steady_clock::now() - t0;
    out_.window(window);
    return ok;
  }
  std::chrono::nanoseconds last_compute() const override { return compute_; }
  std::vector<uint8_t> SaveState(uint64_t window) override {
    if (service_->next_window() != window)
      throw std::runtime_error("participant '" + this->name() +
                               "': state requested before window " + std::to_string(window) +
                               ", but it expects window " +
                               std::to_string(service_->next_window()));
    return state::SaveServiceState(*service_);
  }
  void LoadState(uint64_t window, std::span<const uint8_t> bytes) override {
    state::LoadServiceState(*service_, bytes, window,
                            "state of participant '" + this->name() + "'");
  }
  std::string config_sha256() const override { return service_->config_sha256(); }
  std::string where() const override { return "in-process"; }
  void Finish() override;
  typename Role::Service& service() { return *service_; }

 private:
  std::unique_ptr<typename Role::Service> service_;
  std::filesystem::path out_dir_;
  typename Role::In in_;
  typename Role::Out out_;
  std::chrono::nanoseconds compute_{0};
};

template <>
inline void InProcessLink<BrainRole>::Finish() {
  if (!out_dir_.empty()) service_->WriteWeights(out_dir_);
}
template <>
inline void InProcessLink<BodyRole>::Finish() {}

/// A server over the lockstep protocol: a child process (launcher local) or a server that was
/// attached (launcher attach/ssh; `attached` holds what it reported and receives its final files
/// into `out_dir` in Finish()). Stepped by the LinkSet's barrier together with every other DDS
/// link.
template <class Role>
class DdsLink final : public RoleLink<Role> {
 public:
  using Client = transport::ServerClient<typename Role::In, typename Role::Out>;
  DdsLink(std::string name, transport::Participant& participant, uint64_t run_id,
          std::unique_ptr<transport::ChildProcess> process, std::chrono::nanoseconds state_timeout,
          std::unique_ptr<AttachedServer> attached = nullptr, std::filesystem::path out_dir = {},
          bool append_logs = false, std::unique_ptr<SshLauncher> ssh = nullptr)
      : RoleLink<Role>(name),
        process_(std::move(process)),
        client_(std::make_unique<Client>(participant, name, run_id)),
        state_timeout_(state_timeout),
        attached_(std::move(attached)),
        out_dir_(std::move(out_dir)),
        append_logs_(append_logs),
        ssh_(std::move(ssh)) {
    if (process_) client_->WatchProcess(process_.get());
    // The local ssh client lives as long as the remote server (ssh_launcher.h): its exit is
    // reported at once, like a local server's.
    if (ssh_) client_->WatchProcess(&ssh_->process());
  }

  typename Role::In& input() override { return client_->next_input(); }
  const typename Role::In& input() const override { return client_->next_input(); }
  const typename Role::Out& output() const override { return client_->output(); }
  transport::ServerLink* server_link() override { return client_.get(); }
  bool StepLocal(uint64_t, uint64_t, std::string* detail) override {
    *detail = "a DDS link is stepped by the barrier";
    return false;
  }
  std::chrono::nanoseconds last_compute() const override {
    return std::chrono::nanoseconds(client_->last_compute_ns());
  }
  // A checkpoint's failure names the host of a server that is not a local process, as a failed
  // window does (LinkSet::WithHost): a link cut during a checkpoint is reported there.
  std::vector<uint8_t> SaveState(uint64_t window) override {
    try {
      return client_->SaveState(window, state_timeout_);
    } catch (const std::runtime_error& e) {
      throw std::runtime_error(WithWhere(e.what()));
    }
  }
  void LoadState(uint64_t window, std::span<const uint8_t> bytes) override {
    try {
      client_->LoadState(window, bytes, state_timeout_);
    } catch (const std::runtime_error& e) {
      throw std::runtime_error(WithWhere(e.what()));
    }
  }
  std::string config_sha256() const override { return client_->hello().config_sha256(); }
  std::string where() const override {
    if (process_) return "local pid " + std::to_string(process_->pid());
    const std::string where = attached_ ? attached_->Where() : "attached";
    return ssh_ ? where + " via ssh to " + ssh_->host() : where;
  }
  std::string WithWhere(const std::string& detail) const {
    if (process_) return detail;
    return detail + " (participant '" + this->name() + "' on " + where() + ")";
  }
  transport::ChildProcess* process() override { return process_.get(); }
  /// An attached server's final files (weights, its log of the run) come back over DDS.
  void Finish() override {
    if (attached_ && !out_dir_.empty())
      attached_->ReceiveFiles(out_dir_, append_logs_,
                              std::chrono::duration_cast<std::chrono::milliseconds>(std::max(
                                  state_timeout_, std::chrono::nanoseconds(10'000'000'000))));
  }
  AttachedServer* attached() { return attached_.get(); }

 private:
  std::unique_ptr<transport::ChildProcess> process_;
  std::unique_ptr<Client> client_;
  std::chrono::nanoseconds state_timeout_;
  std::unique_ptr<AttachedServer> attached_;
  std::filesystem::path out_dir_;
  bool append_logs_{false};
  /// launcher ssh: the ssh session that runs the server (`--once`); declared last, so that the
  /// session ends (the remote server is stopped if it still runs) after the DDS client is gone.
  std::unique_ptr<SshLauncher> ssh_;
};

}  // namespace vorloop::orchestrator
