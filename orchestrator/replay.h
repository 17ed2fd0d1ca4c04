// Replay of a recording (docs/recording.md): `orchestrator replay REC --as body|brain|tfs`. The
// recording stands in for one side - a participant (a ReplayLink answers window k with the
// recorded output of window k) or the transfer functions (the recorded inputs of window k+1 are
// given to the participants) - and the rest runs live, barrier-locked on the window index. Every
// live message is compared with its recorded counterpart (ReplayCheck, a StepTap): summary.json
// gets "replay" with replay_mismatches, the first differing window/topic/field and, per trial,
// the mismatched messages and the MAE live vs recorded.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <ostream>
#include <string>
#include <vector>

namespace vorloop::orchestrator {

/// The messages of a recording made by `orchestrator run`, by topic and window.
struct RecordedRun {
  std::filesystem::path file;
  std::map<std::string, std::string> provenance;
  uint64_t first_window{0}, end_window{0};                          // [first, end) windows present
  std::map<std::string, std::vector<std::vector<uint8_t>>> topics;  // [window - first_window]
  std::map<std::string, std::string> types;                         // topic -> IDL type name
  /// The recorded CDR of `topic` in `window`, or nullptr.
  const std::vector<uint8_t>* Find(const std::string& topic, uint64_t window) const;
};

/// Reads `file`. Throws std::runtime_error naming the file if it is not an MCAP file, not a
/// recording of a run (no "provenance" metadata) or damaged (run `orchestrator recover` first).
RecordedRun LoadRecordedRun(const std::filesystem::path& file);

/// One difference between a live and a recorded message: the first field (path and values) that
/// differs, "" if the decoded values are equal (then only bytes differ).
std::string FirstDifference(const std::string& type, const std::vector<uint8_t>& live,
                            const std::vector<uint8_t>& recorded);

struct ReplayArgs {
  std::filesystem::path recording;
  std::string as;  // body | brain | tfs (a participant name is accepted too)
  std::filesystem::path out_dir;
  std::filesystem::path config;  // "" = the recording's experiment config (must be unchanged)
  int64_t from{0}, to{-1};       // compared windows [from, to); to = -1: all
  double rate{0};                // > 0: paced at rate x real time
  bool in_process{false}, quiet{false};
};

/// orchestrator replay ...: returns the exit code (0: no mismatches, 3: mismatches, 1: the run
/// aborted, 2: bad arguments or recording).
int ReplayMain(const ReplayArgs& args, const std::filesystem::path& bin_dir,
               const std::filesystem::path& plot_tool, std::ostream& err);

}  // namespace vorloop::orchestrator
