// A C++ TF plugin (through sdk/plugin.h) whose Step throws from window 1 on: the SDK must turn the
// exception into VL_TF_ERROR with the exception's message, and the host must name the plugin.
// With the parameter `allocate_in_step` it breaks the no-allocation rule instead (and never
// throws): the positive control of the allocation test.
#include <array>
#include <stdexcept>
#include <string>
#include <vector>

#include "transfer_functions/sdk/plugin.h"

namespace {

class ThrowingTf {
 public:
  static constexpr const char* kId = "org.vorloop.test.throwing";
  static constexpr const char* kVersion = "0.1.0";

  ThrowingTf(const vorloop::tf::sdk::HostLog&, std::string_view params, std::string_view origin) {
    if (params.find("throw_in_create") != std::string_view::npos)
      throw std::invalid_argument(std::string(origin) + ": throw_in_create was asked for");
    allocate_in_step_ = params.find("allocate_in_step") != std::string_view::npos;
  }
  std::span<const vl_tf_port> Ports() const { return ports_; }
  vl_tf_status Step(const vl_tf_step_io& io) {
    if (allocate_in_step_) {
      history_.push_back(io.window);
      history_.shrink_to_fit();  // every step reallocates
    } else if (io.window >= 1) {
      throw std::runtime_error("model diverged");
    }
    io.outputs[0].data[0] = 42;
    io.outputs[0].size = 1;
    return VL_TF_OK;
  }

 private:
  bool allocate_in_step_{false};
  std::vector<uint64_t> history_;
  std::array<vl_tf_port, 1> ports_{{{"out", "vorloop::test::Bytes", VL_TF_OUTPUT, 8}}};
};

}  // namespace

VL_TF_DEFINE_PLUGIN(ThrowingTf)
