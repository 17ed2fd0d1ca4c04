// Replay of a recording (docs/recording.md): `orchestrator replay REC --as body|brain|tfs`. The
// recording stands in for one side - a participant (a ReplayLink answers window k with the
// recorded output of window k) or the transfer functions (the recorded inputs of window k+1 are
// given to the participants) - and the rest runs live, barrier-locked on the window index. Every
// live message is compared with its recorded counterpart (ReplayCheck, a StepTap): summary.json
// gets "replay" with replay_mismatches, the first differing window/topic/field and, per trial,
// the mismatched messages and the MAE live vs recorded. Hot swaps in the recording are made again
// at their windows, the plugin found by SHA-256 (RecordedSwaps, FindPlugin); `--topic` filters
// what is compared. `--publish` (PublishMain, replay_publish.cpp) plays the recording onto DDS.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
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
  std::vector<std::pair<uint64_t, std::string>> events;  // /vorloop/events: (window, JSON text)
  /// The recorded CDR of `topic` in `window`, or nullptr.
  const std::vector<uint8_t>* Find(const std::string& topic, uint64_t window) const;
};

/// Reads `file`. Throws std::runtime_error naming the file if it is not an MCAP file, not a
/// recording of a run (no "provenance" metadata) or damaged (run `orchestrator recover` first).
RecordedRun LoadRecordedRun(const std::filesystem::path& file);

/// A hot swap the recorded run made (a "control" event with command "swap" and result
/// "swapped"): from window `window` on, TF `tf` ran the plugin file with SHA-256 `sha256`
/// (recorded at `plugin`), created with `params_yaml` (unset in recordings made before the params
/// were recorded: then the running instance's params are kept, as the swap did).
struct RecordedSwap {
  uint64_t window{0};
  std::string tf, plugin, sha256;
  std::optional<std::string> params_yaml;
};
/// The recorded swaps in window order. Throws std::runtime_error naming the file, the window
/// and the field if an event is malformed.
std::vector<RecordedSwap> RecordedSwaps(const RecordedRun& run);

/// The file to load for `swap`: the recorded path if its SHA-256 is the recorded one, else the
/// first regular file (in name order) directly in one of `dirs` with that SHA-256. Returns "" if
/// none, with *searched saying where it looked and what it found there. `hashes` caches the
/// SHA-256 of files already hashed (several swaps search the same directories).
std::filesystem::path FindPlugin(const RecordedSwap& swap,
                                 const std::vector<std::filesystem::path>& dirs,
                                 std::map<std::filesystem::path, std::string>* hashes,
                                 std::string* searched);

/// One difference between a live and a recorded message: the first field (path and values) that
/// differs, "" if the decoded values are equal (then only bytes differ).
std::string FirstDifference(const std::string& type, const std::vector<uint8_t>& live,
                            const std::vector<uint8_t>& recorded);

/// Whether recording topic `topic` (e.g. "/body/output") is selected by `patterns`: each is the
/// topic itself or a glob (fnmatch: *, ?, [...]; "*" matches "/" too, so "/body*" selects
/// "/body/input" and "/body/output"). No patterns select every topic.
bool TopicSelected(const std::vector<std::string>& patterns, const std::string& topic);

struct ReplayArgs {
  std::filesystem::path recording;
  std::string as;  // body | brain | tfs (a participant name is accepted too)
  std::filesystem::path out_dir;
  std::filesystem::path config;  // "" = the recording's experiment config (must be unchanged)
  int64_t from{0}, to{-1};       // compared windows [from, to); to = -1: all
  double rate{0};                // > 0: paced at rate x real time
  bool in_process{false}, quiet{false};
  std::vector<std::filesystem::path> plugin_paths;  // where else to look for swapped-in plugins
  std::vector<std::string> topics;  // --topic: compare only these (exact or glob); all if empty
};

/// orchestrator replay ...: returns the exit code (0: no mismatches, 3: mismatches, 1: the run
/// aborted, 2: bad arguments or recording).
int ReplayMain(const ReplayArgs& args, const std::filesystem::path& bin_dir,
               const std::filesystem::path& plot_tool, std::ostream& err);

/// `orchestrator replay REC --publish`: plays the recording onto a DDS domain as a plain
/// publisher, with the topic and type names of a live run (docs/recording.md, "Publish").
struct PublishArgs {
  std::filesystem::path recording;
  double rate{1.0};  // simulated seconds per wall second; 0 = as fast as possible
  int domain_id{0};
  std::filesystem::path profiles_xml;
  std::string participant_profile{"udp_loopback"};  // udp_loopback or shm: never leaves the host
  std::vector<std::string> topics;                  // --topic: only these (exact or glob)
  // Before window 0: wait up to this long for a first matched reader, then 250 ms more for the
  // tool's other readers (the topics are volatile: what is written before a match is lost).
  int64_t wait_ms{2000};
  int64_t from{0}, to{-1};  // windows [from, to); to = -1: all
  bool quiet{false};
};
/// Returns the exit code (0: published, 1: DDS failure, 2: bad arguments or recording).
int PublishMain(const PublishArgs& args, std::ostream& err);

}  // namespace vorloop::orchestrator
