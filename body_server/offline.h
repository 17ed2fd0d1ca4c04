// Offline mode of body_server: run the body alone from a command CSV or the built-in head twist,
// and write the joint states per window plus a summary (no DDS, no brain).
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "body_server/body_plant.h"

namespace vorloop::body {

/// A CSV row `window,joint,mode,value`, resolved against a plant.
struct TimedCommand {
  int64_t window{0};
  JointCommand command;
};

/// Reads a command CSV (`window,joint,mode,value`, mode = position|velocity|effort, an optional
/// header line, '#' comments). Rows must be in non-decreasing window order. Throws
/// std::runtime_error "file:line: ..." naming the field, the value and what was expected.
std::vector<TimedCommand> ReadCommandCsv(const std::filesystem::path& file, const BodyPlant& plant);

/// The CLI (the head twist is tf::HeadTwistCommand of transfer_functions/vor_tfs.h, docs/model.md
/// §6.1): `body_server --offline --urdf U --config C (--commands CSV | --drive head-sine
/// [--commands EYES.csv]) [--windows N] --out DIR`. Returns the process exit code.
int RunBodyServerMain(int argc, char** argv);

}  // namespace vorloop::body
