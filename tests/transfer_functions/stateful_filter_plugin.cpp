// A C++ TF plugin with state, through sdk/plugin.h: a first-order low-pass filter
// y_k = y_{k-1} + alpha (x_k - y_{k-1}) with a step count and the last 4 inputs, so that every
// output depends on earlier windows. It saves and loads its state with SaveState/LoadState.
//   input  in  : vorloop::test::Bytes  one double x (native byte order)
//   output out : vorloop::test::Bytes  y, the step count (as double), the last 4 inputs
// Params: `alpha: <number>` (default 0.25); `lazy_load` makes LoadState skip the history (a
// LoadState that does not match SaveState, which the SDK must report).
#include <array>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <stdexcept>
#include <string>

#include "transfer_functions/sdk/plugin.h"

namespace {

namespace sdk = vorloop::tf::sdk;

class StatefulFilter {
 public:
  static constexpr const char* kId = "org.vorloop.test.stateful_filter";
  static constexpr const char* kVersion = "0.1.0";
  static constexpr uint32_t kStateVersion = 2;

  StatefulFilter(const sdk::HostLog& log, std::string_view params, std::string_view origin)
      : log_(log) {
    const std::string text(params);
    if (const std::size_t at = text.find("alpha:"); at != std::string::npos) {
      char* end = nullptr;
      alpha_ = std::strtod(text.c_str() + at + 6, &end);
      if (end == text.c_str() + at + 6 || !(alpha_ > 0.0 && alpha_ <= 1.0))
        throw std::invalid_argument(std::string(origin) + ": alpha must be in (0, 1]");
    }
    lazy_load_ = text.find("lazy_load") != std::string::npos;
  }

  std::span<const vl_tf_port> Ports() const { return ports_; }

  vl_tf_status Step(const vl_tf_step_io& io) {
    if (!sdk::CheckIo(io, 1, 1, log_)) return VL_TF_ERROR;
    double x = 0.0;
    if (io.inputs[0].size != sizeof x) {
      log_.Printf(VL_TF_LOG_ERROR, "stateful_filter: input of %zu bytes, expected %zu",
                  io.inputs[0].size, sizeof x);
      return VL_TF_ERROR;
    }
    std::memcpy(&x, io.inputs[0].data, sizeof x);
    std::array<double, 2 + kHistory> out{};
    if (io.outputs[0].capacity < sizeof out) {
      log_.Write(VL_TF_LOG_ERROR, "stateful_filter: output buffer too small");
      return VL_TF_ERROR;
    }
    y_ += alpha_ * (x - y_);
    ++count_;
    history_[head_] = x;
    head_ = (head_ + 1) % history_.size();
    out[0] = y_;
    out[1] = static_cast<double>(count_);
    for (std::size_t i = 0; i < kHistory; ++i) out[2 + i] = history_[(head_ + i) % kHistory];
    std::memcpy(io.outputs[0].data, out.data(), sizeof out);
    io.outputs[0].size = sizeof out;
    return VL_TF_OK;
  }

  void SaveState(sdk::StateWriter& out) const {
    out.Put(alpha_);  // so that a state is never loaded into a differently configured filter
    out.Put(y_);
    out.Put(count_);
    out.Put(history_);
    out.Put(static_cast<uint32_t>(head_));
  }

  void LoadState(sdk::StateReader& in) {
    // Everything is read and checked before a member changes: a refused state leaves the filter
    // as it was.
    const auto alpha = in.Get<double>();
    const auto y = in.Get<double>();
    const auto count = in.Get<uint64_t>();
    std::array<double, kHistory> history{};
    if (!lazy_load_) in.Get(history);
    const auto head = lazy_load_ ? 0u : in.Get<uint32_t>();
    if (std::memcmp(&alpha, &alpha_, sizeof alpha) != 0)
      throw sdk::StateError("the state was saved with alpha " + std::to_string(alpha) +
                            ", this filter has alpha " + std::to_string(alpha_));
    if (!std::isfinite(y) || head >= kHistory)
      throw sdk::StateError("the state holds an impossible filter value or history position");
    y_ = y;
    count_ = count;
    history_ = history;
    head_ = head;
  }

 private:
  static constexpr std::size_t kHistory = 4;
  sdk::HostLog log_;
  double alpha_{0.25};
  bool lazy_load_{false};
  double y_{0.0};
  uint64_t count_{0};
  std::array<double, kHistory> history_{};
  std::size_t head_{0};
  std::array<vl_tf_port, 2> ports_{{{"in", "vorloop::test::Bytes", VL_TF_INPUT, 0},
                                    {"out", "vorloop::test::Bytes", VL_TF_OUTPUT,
                                     static_cast<uint32_t>((2 + kHistory) * sizeof(double))}}};
};

}  // namespace

VL_TF_DEFINE_PLUGIN(StatefulFilter)
