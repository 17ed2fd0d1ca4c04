// TF plugin "sensory_activity" (docs/model.md §6.2): neck_yaw state -> 100 MF Poisson rates.
//   input  joint_state : vorloop::msg::JointState  (position and velocity of `joint`)
//   output rates       : vorloop::msg::DeviceRates (device `device`, 100 rates in Hz)
// Params (all optional): joint (default neck_yaw), device (default mf), and the keys of MfParams.
#include <array>
#include <string>

#include "common/config.h"
#include "transfer_functions/sdk/plugin.h"
#include "transfer_functions/sdk/vorloop_msgs_cdr.h"
#include "transfer_functions/vor_tfs.h"

namespace vorloop::tf {
namespace {

class SensoryActivityTf {
 public:
  static constexpr const char* kId = "org.vorloop.tf.sensory_activity";
  static constexpr const char* kVersion = "1.0.0";
  // Each window's rates depend on that window's joint state only (docs/model.md §6.2); rates_hz_ is
  // scratch space, overwritten entirely by every step.
  static constexpr bool kStateless = true;

  SensoryActivityTf(const sdk::HostLog& log, std::string_view params, std::string_view origin)
      : log_(log) {
    const ConfigNode root = ConfigNode::LoadString(params, std::string(origin));
    root.Read("joint", &joint_);
    root.Read("device", &device_);
    params_ = ReadMfParams(root);
    sdk::CdrWriter measure({});
    sdk::WriteDeviceRates(measure, device_, rates_hz_);
    ports_[1].max_size = static_cast<uint32_t>(measure.size());
  }

  std::span<const vl_tf_port> Ports() const { return ports_; }

  vl_tf_status Step(const vl_tf_step_io& io) {
    if (!sdk::CheckIo(io, 1, 1, log_)) return VL_TF_ERROR;
    sdk::JointSampleView head;
    const char* why = nullptr;
    if (!sdk::FindJointSample({io.inputs[0].data, io.inputs[0].size}, joint_, &head, &why)) {
      log_.Printf(VL_TF_LOG_ERROR, "joint_state: joint '%s': %s", joint_.c_str(), why);
      return VL_TF_ERROR;
    }
    MfRates(head.position, head.velocity, params_, rates_hz_);
    sdk::CdrWriter w = sdk::OutputWriter(io.outputs[0]);
    sdk::WriteDeviceRates(w, device_, rates_hz_);
    if (!sdk::Finish(w, io.outputs[0])) {
      log_.Printf(VL_TF_LOG_ERROR, "rates: %s", w.error());
      return VL_TF_ERROR;
    }
    return VL_TF_OK;
  }

 private:
  sdk::HostLog log_;
  std::string joint_{"neck_yaw"};
  std::string device_{"mf"};
  MfParams params_;
  std::array<double, kNumMf> rates_hz_{};
  std::array<vl_tf_port, 2> ports_{{{"joint_state", sdk::kJointStateType, VL_TF_INPUT, 0},
                                    {"rates", sdk::kDeviceRatesType, VL_TF_OUTPUT, 0}}};
};

}  // namespace
}  // namespace vorloop::tf

VL_TF_DEFINE_PLUGIN(vorloop::tf::SensoryActivityTf)
