// Checkpoints: the complete state of a run between two windows, at a trial end.
//
//   DIR/checkpoints/trial-K/
//     manifest.json             what is in the checkpoint and what it must match on resume
//     <participant>.state       one per participant (brain.state, body.state, ...)
//     transfer_functions.state  every TF plugin's state (empty for stateless plugins)
//     orchestrator.state        the inputs the TFs produced for the next window, the observers'
//                               accumulators and file positions (the window is in every header)
//
// Every .state file is a state file (common/state/state_file.h: header with the config hash,
// window and software version, CRC over the payload). The directory is written as
// trial-K.tmp and renamed, so a crash while writing leaves the previous checkpoint valid and
// never a partial one under a final name.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace vorloop::orchestrator {

inline constexpr int kCheckpointFormatVersion = 1;

struct CheckpointPart {
  std::string name;  // participant name, "transfer_functions" or "orchestrator"
  std::string role;  // participant role, "tf" or "orchestrator"
  std::string config_sha256;
  std::vector<uint8_t> bytes;
};

struct Checkpoint {
  int trial{0};
  uint64_t window{0};      // the next window to simulate
  std::string run_sha256;  // of the experiment config text, seed and trial count
  std::vector<CheckpointPart> parts;
  const CheckpointPart* Find(const std::string& name) const;
};

/// Writes `cp` to `checkpoints_dir`/trial-K (replacing an older one of the same trial).
/// Throws std::runtime_error naming the file that could not be written.
std::filesystem::path WriteCheckpoint(const std::filesystem::path& checkpoints_dir,
                                      const Checkpoint& cp);

/// The newest complete checkpoint in `checkpoints_dir` ("" if there is none).
std::string LatestCheckpoint(const std::filesystem::path& checkpoints_dir);

/// Reads checkpoint `name` (e.g. "trial-30") and checks it against this software and run:
/// format and software version, `run_sha256`, every file's CRC and header, and that every part
/// in `expected_parts` is present. Throws std::runtime_error naming the file and the mismatch.
Checkpoint ReadCheckpoint(const std::filesystem::path& checkpoints_dir, const std::string& name,
                          const std::string& run_sha256,
                          const std::vector<std::string>& expected_parts);

}  // namespace vorloop::orchestrator
