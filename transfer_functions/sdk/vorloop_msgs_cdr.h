// Allocation-free CDR views of the idl/vorloop_msgs.idl types that TF plugins read and write.
//
// They follow the IDL field order exactly (tests/transfer_functions/test_msgs_cdr.cpp checks them
// byte for byte against the fastddsgen-generated types). If the IDL changes, change these and the
// type-name constants together; the host refuses plugins whose port type names do not match.
#pragma once

#include <cstdint>
#include <span>
#include <string_view>

#include "transfer_functions/sdk/cdr.h"

namespace vorloop::tf::sdk {

inline constexpr const char* kJointStateType = "vorloop::msg::JointState";
inline constexpr const char* kJointCommandsType = "vorloop::msg::JointCommands";
inline constexpr const char* kDeviceRatesType = "vorloop::msg::DeviceRates";
inline constexpr const char* kBrainOutputType = "vorloop::msg::BrainOutput";

/// vorloop::msg::JointMode.
enum class JointMode : uint32_t { kPosition = 0, kVelocity = 1, kTorque = 2 };

struct JointSampleView {
  std::string_view joint;
  double position{0.0};  ///< rad or m
  double velocity{0.0};  ///< rad/s or m/s
  double effort{0.0};    ///< N*m or N
};

/// Finds joint `name` in a JointState value. Returns false (and, if `error` is given, a static
/// reason) if the bytes are malformed or the joint is absent.
inline bool FindJointSample(std::span<const uint8_t> joint_state_cdr, std::string_view name,
                            JointSampleView* out, const char** error = nullptr) {
  CdrReader r(joint_state_cdr);
  r.U64();  // run_id
  r.U64();  // window
  r.U64();  // sim_time_ns
  const uint32_t n = r.U32();
  for (uint32_t i = 0; i < n && r.ok(); ++i) {
    JointSampleView s;
    s.joint = r.String();
    s.position = r.F64();
    s.velocity = r.F64();
    s.effort = r.F64();
    if (r.ok() && s.joint == name) {
      *out = s;
      return true;
    }
  }
  if (error != nullptr) *error = r.ok() ? "joint not present in the JointState" : r.error();
  return false;
}

struct JointCommandValue {
  std::string_view joint;
  JointMode mode{JointMode::kVelocity};
  double value{0.0};
};

/// Writes a JointCommands value {run_id, window, commands}.
inline void WriteJointCommands(CdrWriter& w, uint64_t run_id, uint64_t window,
                               std::span<const JointCommandValue> commands) {
  w.U64(run_id);
  w.U64(window);
  w.U32(static_cast<uint32_t>(commands.size()));
  for (const JointCommandValue& c : commands) {
    w.String(c.joint);
    w.U32(static_cast<uint32_t>(c.mode));
    w.F64(c.value);
  }
}

/// Writes a DeviceRates value {device, rates_hz}.
inline void WriteDeviceRates(CdrWriter& w, std::string_view device,
                             std::span<const double> rates_hz) {
  w.String(device);
  w.F64Sequence(rates_hz);
}

/// Reads the read-outs `names[i]` of a BrainOutput value into `values[i]` (skipping the spikes).
/// Returns -1 on success; otherwise the index of the first name not found, or names.size() if the
/// bytes are malformed (then `*error`, if given, says why).
inline std::ptrdiff_t ReadReadouts(std::span<const uint8_t> brain_output_cdr,
                                   std::span<const std::string_view> names,
                                   std::span<double> values, const char** error = nullptr) {
  constexpr uint32_t kNotFound = UINT32_MAX;
  constexpr std::size_t kMaxNames = 16;
  const auto malformed = [&](const char* why) {
    if (error != nullptr) *error = why;
    return static_cast<std::ptrdiff_t>(names.size());
  };
  if (names.size() > kMaxNames || values.size() < names.size())
    return malformed("too many read-outs asked for, or too few values");
  uint32_t slot[kMaxNames];
  for (std::size_t j = 0; j < names.size(); ++j) slot[j] = kNotFound;

  CdrReader r(brain_output_cdr);
  r.U64();  // run_id
  r.U64();  // window
  const uint32_t n_pops = r.U32();
  for (uint32_t p = 0; p < n_pops && r.ok(); ++p) {  // PopulationSpikes
    r.String();                                      // population
    r.U16();                                         // pop
    r.SkipPrimitiveSequence(4);                      // tick
    r.SkipPrimitiveSequence(4);                      // index
    r.SkipPrimitiveSequence(2);                      // multiplicity
    r.U32();                                         // size (number of neurons)
  }
  const uint32_t n_names = r.U32();
  for (uint32_t i = 0; i < n_names && r.ok(); ++i) {
    const std::string_view readout = r.String();
    for (std::size_t j = 0; j < names.size(); ++j)
      if (slot[j] == kNotFound && readout == names[j]) slot[j] = i;
  }
  const uint32_t n_values = r.U32();
  if (r.ok() && n_values != n_names)
    return malformed("readout_values and readout_names differ in length");
  for (uint32_t i = 0; i < n_values && r.ok(); ++i) {
    const double v = r.F64();
    for (std::size_t j = 0; j < names.size(); ++j)
      if (slot[j] == i) values[j] = v;
  }
  if (!r.ok()) return malformed(r.error());
  for (std::size_t j = 0; j < names.size(); ++j)
    if (slot[j] == kNotFound) return static_cast<std::ptrdiff_t>(j);
  return -1;
}

}  // namespace vorloop::tf::sdk
