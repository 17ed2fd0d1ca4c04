// Minimal example TF plugin (docs/writing_a_tf_plugin.md): a velocity reflex.
//   input  joint_state : vorloop::msg::JointState
//   output commands    : vorloop::msg::JointCommands
// Each window it commands   v*_target = -gain * v_source   (JOINT_VELOCITY), i.e. an idealised
// VOR: the eye turns against the head. Params (YAML or JSON): source, target, gain.
#include <array>
#include <stdexcept>
#include <string>

#include <yaml-cpp/yaml.h>

#include "transfer_functions/sdk/plugin.h"
#include "transfer_functions/sdk/vorloop_msgs_cdr.h"

namespace {

namespace sdk = vorloop::tf::sdk;

class VelocityReflex {
 public:
  static constexpr const char* kId = "org.vorloop.examples.velocity_reflex";
  static constexpr const char* kVersion = "1.0.0";
  // Each command depends on that window's input only: a checkpoint needs nothing from this plugin.
  // A plugin with memory (a filter, a counter) defines SaveState and LoadState instead.
  static constexpr bool kStateless = true;

  // [setup] Parses the parameters; a thrown exception becomes VL_TF_ERROR with its message.
  VelocityReflex(const sdk::HostLog& log, std::string_view params, std::string_view origin)
      : log_(log) {
    const YAML::Node p = YAML::Load(std::string(params));
    if (p && p.IsMap()) {
      for (const auto& kv : p) {
        const std::string key = kv.first.as<std::string>();
        if (key == "source")
          source_ = kv.second.as<std::string>();
        else if (key == "target")
          target_ = kv.second.as<std::string>();
        else if (key == "gain")
          gain_ = kv.second.as<double>();
        else
          throw std::invalid_argument(std::string(origin) + ": unknown parameter '" + key +
                                      "'; known: source, target, gain");
      }
    }
    // The output buffer the host allocates: measure one command for `target_`.
    sdk::CdrWriter measure({});
    const sdk::JointCommandValue cmd{target_, sdk::JointMode::kVelocity, 0.0};
    sdk::WriteJointCommands(measure, 0, 0, {&cmd, 1});
    ports_[1].max_size = static_cast<uint32_t>(measure.size());
  }

  std::span<const vl_tf_port> Ports() const { return ports_; }

  // [loop] Decodes in place, writes into the host's buffer: no allocation.
  vl_tf_status Step(const vl_tf_step_io& io) {
    if (!sdk::CheckIo(io, 1, 1, log_)) return VL_TF_ERROR;
    sdk::JointSampleView source;
    const char* why = nullptr;
    if (!sdk::FindJointSample({io.inputs[0].data, io.inputs[0].size}, source_, &source, &why)) {
      log_.Printf(VL_TF_LOG_ERROR, "joint '%s': %s", source_.c_str(), why);
      return VL_TF_ERROR;
    }
    const sdk::JointCommandValue cmd{target_, sdk::JointMode::kVelocity, -gain_ * source.velocity};
    sdk::CdrWriter w = sdk::OutputWriter(io.outputs[0]);
    sdk::WriteJointCommands(w, io.run_id, io.window, {&cmd, 1});
    return sdk::Finish(w, io.outputs[0]) ? VL_TF_OK : VL_TF_ERROR;
  }

 private:
  sdk::HostLog log_;
  std::string source_{"neck_yaw"};
  std::string target_{"eye_version"};
  double gain_{1.0};
  std::array<vl_tf_port, 2> ports_{{{"joint_state", sdk::kJointStateType, VL_TF_INPUT, 0},
                                    {"commands", sdk::kJointCommandsType, VL_TF_OUTPUT, 0}}};
};

}  // namespace

VL_TF_DEFINE_PLUGIN(VelocityReflex)
