// Test plugin: a variant build of eye_twist (transfer_functions/plugins/eye_twist.cpp) with the
// same ports and one more parameter, `bias_rad_s`, added to every eye_version command. The
// replay test swaps it in mid-run: eye_twist's own command is 0 in a run of a few trials (the VN
// read-outs r_ag and r_an are still equal), so a gain change alone would not show in the
// recording; the bias makes the swap visible in every window it is in force.
#include <array>
#include <string>
#include <string_view>

#include "common/config.h"
#include "transfer_functions/sdk/plugin.h"
#include "transfer_functions/sdk/vorloop_msgs_cdr.h"
#include "transfer_functions/vor_tfs.h"

namespace vorloop::tf {
namespace {

class EyeTwistVariantTf {
 public:
  static constexpr const char* kId = "org.vorloop.test.eye_twist_variant";
  static constexpr const char* kVersion = "1.0.0";
  static constexpr bool kStateless = true;

  EyeTwistVariantTf(const sdk::HostLog& log, std::string_view params, std::string_view origin)
      : log_(log) {
    const ConfigNode root = ConfigNode::LoadString(params, std::string(origin));
    root.Read("joint", &joint_);
    root.Read("agonist_readout", &readouts_[0]);
    root.Read("antagonist_readout", &readouts_[1]);
    root.Read("bias_rad_s", &bias_rad_s_, -10.0, 10.0);
    params_ = ReadEyeParams(root);
    names_ = {readouts_[0], readouts_[1]};
    sdk::CdrWriter measure({});
    const sdk::JointCommandValue cmd{joint_, sdk::JointMode::kVelocity, 0.0};
    sdk::WriteJointCommands(measure, 0, 0, {&cmd, 1});
    ports_[1].max_size = static_cast<uint32_t>(measure.size());
  }

  std::span<const vl_tf_port> Ports() const { return ports_; }

  vl_tf_status Step(const vl_tf_step_io& io) {
    if (!sdk::CheckIo(io, 1, 1, log_)) return VL_TF_ERROR;
    std::array<double, 2> r{};
    const char* why = "";
    const std::ptrdiff_t missing =
        sdk::ReadReadouts({io.inputs[0].data, io.inputs[0].size}, names_, r, &why);
    if (missing >= 0) {
      log_.Printf(VL_TF_LOG_ERROR, "brain_output: %s", missing < 2 ? "read-out missing" : why);
      return VL_TF_ERROR;
    }
    const sdk::JointCommandValue cmd{joint_, sdk::JointMode::kVelocity,
                                     EyeCommand(r[0], r[1], params_) + bias_rad_s_};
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
  std::string joint_{"eye_version"};
  std::array<std::string, 2> readouts_{"vn_agonist", "vn_antagonist"};
  std::array<std::string_view, 2> names_{};
  EyeParams params_;
  double bias_rad_s_{0.0};
  std::array<vl_tf_port, 2> ports_{{{"brain_output", sdk::kBrainOutputType, VL_TF_INPUT, 0},
                                    {"commands", sdk::kJointCommandsType, VL_TF_OUTPUT, 0}}};
};

}  // namespace
}  // namespace vorloop::tf

VL_TF_DEFINE_PLUGIN(vorloop::tf::EyeTwistVariantTf)
