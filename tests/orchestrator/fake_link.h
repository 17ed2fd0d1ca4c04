// A participant for the orchestrator's unit tests: no engine, no process, no DDS. It records every
// call into a shared log and behaves like a tiny simulator:
//
//   input   the TF outputs merged into it (type name + bytes), as FinishInput left them
//   output  by default an 8-byte counter: the input's counter (its first 8 bytes) + 1, so that
//           what a participant produces depends on what the TFs gave it in the window before
//
// Ports, the failing window and the output bytes can be set per link.
#pragma once

#include <chrono>
#include <cstdint>
#include <cstring>
#include <functional>
#include <map>
#include <memory>
#include <set>
#include <span>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "common/state/state_io.h"
#include "orchestrator/link.h"
#include "orchestrator/observer.h"

namespace vorloop::orchestrator::testing {

inline constexpr const char* kBytesType = "vorloop::test::Bytes";

/// Calls of every fake, in order.
struct CallLog {
  std::vector<std::string> calls;
  void Add(std::string s) { calls.push_back(std::move(s)); }
  /// The calls that start with `prefix`, in order.
  std::vector<std::string> With(const std::string& prefix) const {
    std::vector<std::string> out;
    for (const std::string& c : calls)
      if (c.rfind(prefix, 0) == 0) out.push_back(c);
    return out;
  }
};

inline std::vector<uint8_t> U64Bytes(uint64_t v) {
  std::vector<uint8_t> b(sizeof v);
  std::memcpy(b.data(), &v, sizeof v);
  return b;
}

/// A fake's ports: the IDL type names it publishes and reads, and the TF outputs it accepts.
struct FakePorts {
  std::string output_type{kBytesType};
  std::string input_type{kBytesType};
  std::set<std::string> accepts{kBytesType};
};

class FakeLink final : public Link {
 public:
  using Ports = FakePorts;

  FakeLink(std::string name, std::string role, std::shared_ptr<CallLog> log, Ports ports = {})
      : Link(std::move(name), std::move(role)), log_(std::move(log)), ports_(std::move(ports)) {
    output_ = U64Bytes(0);
  }

  /// StepLocal(window) returns false (with a detail) from this window on.
  void FailAt(uint64_t window) { fail_at_ = static_cast<int64_t>(window); }
  /// EncodeOutput returns these bytes instead of the counter (e.g. a real message's CDR).
  void SetFixedOutput(std::vector<uint8_t> bytes) {
    fixed_output_ = true;
    output_ = std::move(bytes);
  }
  void FailEncode(bool on) { fail_encode_ = on; }
  void FailMerge(bool on) { fail_merge_ = on; }

  /// What the participant saw per window: the counter of its input (0 without input).
  const std::map<uint64_t, uint64_t>& seen_inputs() const { return seen_; }
  /// The counter it produced per window.
  const std::map<uint64_t, uint64_t>& produced() const { return produced_; }
  /// The TF outputs merged into its next input, by type (after FinishInput).
  const std::vector<std::pair<std::string, std::vector<uint8_t>>>& input() const { return input_; }
  uint64_t next_window() const { return next_window_; }
  uint64_t last_duration_ns() const { return duration_ns_; }

  // --- Link ------------------------------------------------------------------------------------
  const char* output_type() const override { return ports_.output_type.c_str(); }
  const char* input_type() const override { return ports_.input_type.c_str(); }
  bool Accepts(const std::string& type) const override { return ports_.accepts.count(type) > 0; }

  bool EncodeOutput(std::vector<uint8_t>* cdr, std::string* why) const override {
    log_->Add("tf:encode " + name());
    if (fail_encode_) {
      *why = "injected encode failure";
      return false;
    }
    *cdr = output_;
    return true;
  }
  void ClearInput() override {
    log_->Add("tf:clear " + name());
    pending_.clear();
  }
  bool MergeInput(const std::string& type, std::span<const uint8_t> cdr,
                  std::string* why) override {
    log_->Add("tf:merge " + name() + " " + type);
    if (!Accepts(type)) {
      *why = "does not read " + type;
      return false;
    }
    if (fail_merge_) {
      *why = "injected merge failure (" + std::to_string(cdr.size()) + " bytes)";
      return false;
    }
    pending_.emplace_back(type, std::vector<uint8_t>(cdr.begin(), cdr.end()));
    return true;
  }
  void FinishInput() override {
    log_->Add("tf:finish " + name());
    input_ = pending_;
  }
  bool EncodeInput(std::vector<uint8_t>* cdr, std::string*) const override {
    state::StateWriter w;
    w.Put("n", static_cast<uint64_t>(input_.size()));
    for (const auto& [type, bytes] : input_) {
      w.PutString("type", type);
      w.PutBytes("bytes", bytes);
    }
    *cdr = w.Take();
    return true;
  }
  bool DecodeInput(std::span<const uint8_t> cdr, std::string* why) override {
    try {
      state::StateReader r(cdr, "input of " + name());
      input_.clear();
      for (uint64_t i = 0, n = r.Get<uint64_t>("n"); i < n; ++i) {
        std::string type = r.GetString("type");
        input_.emplace_back(std::move(type), r.GetBytes("bytes", 1 << 20));
      }
      r.ExpectEnd();
      return true;
    } catch (const std::exception& e) {
      *why = e.what();
      return false;
    }
  }

  bool StepLocal(uint64_t window, uint64_t duration_ns, std::string* detail) override {
    log_->Add("step " + name() + " " + std::to_string(window));
    duration_ns_ = duration_ns;
    if (window != next_window_) {
      *detail = "expected window " + std::to_string(next_window_);
      return false;
    }
    if (fail_at_ >= 0 && window >= static_cast<uint64_t>(fail_at_)) {
      *detail = "injected failure";
      return false;
    }
    const uint64_t in = InputCounter();
    seen_[window] = in;
    if (!fixed_output_) {
      produced_[window] = in + 1;
      output_ = U64Bytes(in + 1);
    }
    ++next_window_;
    return true;
  }
  std::chrono::nanoseconds last_compute() const override { return std::chrono::microseconds(3); }

  std::vector<uint8_t> SaveState(uint64_t window) override {
    if (window != next_window_)
      throw std::runtime_error(name() + ": not at window " + std::to_string(window));
    state::StateWriter w;
    w.Begin("fake_link", 1);
    w.Put("next_window", next_window_);
    w.PutBytes("output", output_);
    return w.Take();
  }
  void LoadState(uint64_t window, std::span<const uint8_t> bytes) override {
    state::StateReader r(bytes, "state of " + name());
    r.Begin("fake_link", 1);
    r.Get("next_window", &next_window_);
    output_ = r.GetBytes("output", 1 << 20);
    r.ExpectEnd();
    if (next_window_ != window) throw std::runtime_error(name() + ": state is for another window");
  }
  std::string config_sha256() const override { return "sha-of-" + name(); }
  std::string where() const override { return "fake"; }

 private:
  uint64_t InputCounter() const {
    for (const auto& [type, bytes] : input_)
      if (type == kBytesType && bytes.size() >= sizeof(uint64_t)) {
        uint64_t v = 0;
        std::memcpy(&v, bytes.data(), sizeof v);
        return v;
      }
    return 0;
  }

  std::shared_ptr<CallLog> log_;
  Ports ports_;
  int64_t fail_at_{-1};
  bool fixed_output_{false}, fail_encode_{false}, fail_merge_{false};
  std::vector<uint8_t> output_;
  std::vector<std::pair<std::string, std::vector<uint8_t>>> pending_, input_;
  std::map<uint64_t, uint64_t> seen_, produced_;
  uint64_t next_window_{0};
  uint64_t duration_ns_{0};
};

/// An observer that logs its calls (and can check the links in AfterWindow).
class LogObserver final : public RunObserver {
 public:
  LogObserver(std::string name, std::shared_ptr<CallLog> log)
      : name_(std::move(name)), log_(std::move(log)) {}
  const char* name() const override { return name_.c_str(); }
  void BeforeWindow(uint64_t k) override { log_->Add("before " + name_ + " " + std::to_string(k)); }
  void AfterWindow(uint64_t k) override {
    log_->Add("after " + name_ + " " + std::to_string(k));
    if (after_window) after_window(k);
  }
  void AfterTrial(int trial) override { log_->Add("trial " + name_ + " " + std::to_string(trial)); }
  /// Called at the end of AfterWindow(k), e.g. to look at the links.
  std::function<void(uint64_t)> after_window;

 private:
  std::string name_;
  std::shared_ptr<CallLog> log_;
};

}  // namespace vorloop::orchestrator::testing
