// Offline mode of body_server: run the body alone from a command CSV or the built-in head twist,
// and write the joint states per window plus a summary (no DDS, no brain).
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "body_server/body_plant.h"

namespace vorloop::body {

/// Head-twist velocity command of neck_yaw (spec 6.1), rad/s, for the TF time argument t_s (start
/// of the window just simulated) and the sensed neck_yaw angle p_h_rad:
///   v_d = −cos(2πt)·0.8·2·3.141592,  p_d = −sin(2πt)·0.8,  ω* = v_d·(1 ± 2·(p_d − p_h)), + if v_d
///   > 0.
/// Local copy of the formula (the TF room's vorloop_tf library was not available to link here).
double HeadTwistCommand(double t_s, double p_h_rad);

/// A CSV row `window,joint,mode,value`, resolved against a plant.
struct TimedCommand {
  int64_t window{0};
  JointCommand command;
};

/// Reads a command CSV (`window,joint,mode,value`, mode = position|velocity|effort, an optional
/// header line, '#' comments). Rows must be in non-decreasing window order. Throws
/// std::runtime_error "file:line: ..." naming the field, the value and what was expected.
std::vector<TimedCommand> ReadCommandCsv(const std::filesystem::path& file, const BodyPlant& plant);

/// The CLI: `body_server --offline --urdf U --config C (--commands CSV | --drive head-sine
/// [--commands EYES.csv]) [--windows N] --out DIR`. Returns the process exit code.
int RunBodyServerMain(int argc, char** argv);

}  // namespace vorloop::body
