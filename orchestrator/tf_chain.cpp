#include "orchestrator/tf_chain.h"

#include <array>
#include <span>

#include "transfer_functions/host/cdr_codec.h"

namespace vorloop::orchestrator {

namespace {
struct StreamInfo {
  const char* port;
  const char* type;
  tf::PortDirection direction;
};
constexpr std::array<StreamInfo, 4> kStreams{{
    {"joint_state", "vorloop::msg::JointState", tf::PortDirection::kInput},
    {"brain_output", "vorloop::msg::BrainOutput", tf::PortDirection::kInput},
    {"commands", "vorloop::msg::JointCommands", tf::PortDirection::kOutput},
    {"rates", "vorloop::msg::DeviceRates", tf::PortDirection::kOutput},
}};

std::string KnownPorts() {
  std::string s;
  for (const StreamInfo& k : kStreams)
    s += std::string(s.empty() ? "" : ", ") + k.port + " (" +
         (k.direction == tf::PortDirection::kInput ? "input " : "output ") + k.type + ")";
  return s;
}
}  // namespace

TfChain::TfChain(const std::vector<PluginSpec>& plugins, tf::LogSink log) {
  for (const PluginSpec& spec : plugins) {
    auto library = std::make_shared<const tf::PluginLibrary>(spec.library);
    Entry e;
    e.instance = std::make_unique<tf::PluginInstance>(
        library, spec.name, spec.params_yaml, spec.where + ": params of plugin '" + spec.name + "'",
        log);
    std::vector<tf::PortBinding> in, out;
    for (const tf::PortInfo& port : e.instance->ports()) {
      std::size_t s = 0;
      while (s < kStreams.size() && port.name != kStreams[s].port) ++s;
      if (s == kStreams.size())
        throw tf::PluginError(
            spec.where + ": plugin '" + spec.name + "' has port '" + port.name +
            "', which the orchestrator does not provide; known ports: " + KnownPorts());
      // Bind with the orchestrator's type for that port: PluginInstance::Bind refuses a
      // different declared type or direction and names both.
      const tf::PortBinding b{kStreams[s].port, kStreams[s].type};
      if (kStreams[s].direction == tf::PortDirection::kInput) {
        in.push_back(b);
        e.inputs.push_back(static_cast<Stream>(s));
      } else {
        out.push_back(b);
        e.outputs.push_back(static_cast<Stream>(s));
      }
    }
    e.instance->Bind(in, out);
    entries_.push_back(std::move(e));
  }
}

bool TfChain::Run(uint64_t run_id, uint64_t window, int64_t t_ns,
                  const msg::JointState& joint_state, const msg::BrainOutput& brain_output,
                  msg::JointCommands* next_commands, msg::BrainInput* next_brain_input) {
  std::string why;
  if (!tf::EncodeCdr(joint_state, &joint_state_cdr_, &why) ||
      !tf::EncodeCdr(brain_output, &brain_output_cdr_, &why)) {
    error_ = "window " + std::to_string(window) + ": cannot encode the TF inputs: " + why;
    return false;
  }
  next_commands->commands().clear();
  std::size_t n_devices = 0;
  std::array<std::span<const uint8_t>, 4> inputs;
  for (Entry& e : entries_) {
    for (std::size_t i = 0; i < e.inputs.size(); ++i)
      inputs[i] = e.inputs[i] == Stream::kJointState ? std::span<const uint8_t>(joint_state_cdr_)
                                                     : std::span<const uint8_t>(brain_output_cdr_);
    if (!e.instance->Step(run_id, window, t_ns, {inputs.data(), e.inputs.size()})) {
      error_ = e.instance->last_error();
      return false;
    }
    for (std::size_t j = 0; j < e.outputs.size(); ++j) {
      const std::span<const uint8_t> bytes = e.instance->Output(j);
      bool ok = false;
      if (e.outputs[j] == Stream::kCommands) {
        ok = tf::DecodeCdr(bytes, &commands_scratch_, &why);
        if (ok)
          for (const msg::JointCommand& c : commands_scratch_.commands())
            next_commands->commands().push_back(c);
      } else {
        auto& devices = next_brain_input->devices();
        if (devices.size() <= n_devices) devices.resize(n_devices + 1);
        ok = tf::DecodeCdr(bytes, &devices[n_devices], &why);
        ++n_devices;
      }
      if (!ok) {
        error_ = "window " + std::to_string(window) + ": plugin '" + e.instance->name() +
                 "' wrote a malformed '" + kStreams[static_cast<std::size_t>(e.outputs[j])].port +
                 "' output: " + why;
        return false;
      }
    }
  }
  next_brain_input->devices().resize(n_devices);
  return true;
}

std::vector<std::string> TfChain::Describe() const {
  std::vector<std::string> out;
  for (const Entry& e : entries_)
    out.push_back(e.instance->name() + " (" + std::string(e.instance->library().id()) + " " +
                  std::string(e.instance->library().version()) + ")");
  return out;
}

}  // namespace vorloop::orchestrator
