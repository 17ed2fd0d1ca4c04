// TF plugin "head_twist" (docs/model.md §6.1): neck_yaw state -> neck_yaw velocity target.
//   input  joint_state : vorloop::msg::JointState    (reads position of `joint`)
//   output commands    : vorloop::msg::JointCommands (one JOINT_VELOCITY command for `joint`)
// Params (all optional): joint (default neck_yaw) and the keys of HeadTwistParams.
#include <array>
#include <string>

#include "common/config.h"
#include "transfer_functions/sdk/plugin.h"
#include "transfer_functions/sdk/vorloop_msgs_cdr.h"
#include "transfer_functions/vor_tfs.h"

namespace vorloop::tf {
namespace {

class HeadTwistTf {
 public:
  static constexpr const char* kId = "org.vorloop.tf.head_twist";
  static constexpr const char* kVersion = "1.0.0";
  // Each command is a function of t_ns and this window's neck_yaw position only (docs/model.md
  // §6.1).
  static constexpr bool kStateless = true;

  HeadTwistTf(const sdk::HostLog& log, std::string_view params, std::string_view origin)
      : log_(log) {
    const ConfigNode root = ConfigNode::LoadString(params, std::string(origin));
    root.Read("joint", &joint_);
    params_ = ReadHeadTwistParams(root);  // rejects unknown keys, after `joint` was read
    sdk::CdrWriter measure({});
    const sdk::JointCommandValue cmd{joint_, sdk::JointMode::kVelocity, 0.0};
    sdk::WriteJointCommands(measure, 0, 0, {&cmd, 1});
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
    const double t_s = static_cast<double>(io.t_ns) * 1e-9;  // from integer time, never accumulated
    const sdk::JointCommandValue cmd{joint_, sdk::JointMode::kVelocity,
                                     HeadTwistCommand(t_s, head.position, params_)};
    sdk::CdrWriter w = sdk::OutputWriter(io.outputs[0]);
    sdk::WriteJointCommands(w, io.run_id, io.window, {&cmd, 1});
    if (!sdk::Finish(w, io.outputs[0])) {
      log_.Printf(VL_TF_LOG_ERROR, "commands: %s", w.error());
      return VL_TF_ERROR;
    }
    return VL_TF_OK;
  }

 private:
  sdk::HostLog log_;
  std::string joint_{"neck_yaw"};
  HeadTwistParams params_;
  std::array<vl_tf_port, 2> ports_{{{"joint_state", sdk::kJointStateType, VL_TF_INPUT, 0},
                                    {"commands", sdk::kJointCommandsType, VL_TF_OUTPUT, 0}}};
};

}  // namespace
}  // namespace vorloop::tf

VL_TF_DEFINE_PLUGIN(vorloop::tf::HeadTwistTf)
