// The experiment config (configs/experiments/*.yaml): which brain, which body, which
// transfer-function plugins in which order, how the processes talk, how long to run, where to
// write. Parsed once at the edge; every room then receives only its own file path / typed
// sub-config.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace vorloop::orchestrator {

/// One transfer-function plugin as listed in the experiment config, in evaluation order.
struct PluginSpec {
  std::string name;               // as written in the config (e.g. "head_twist")
  std::filesystem::path library;  // resolved path of the .so
  std::string params_yaml;        // the plugin's `params` mapping, re-emitted as YAML text
  std::string where;              // "file:line" of the entry, for messages
};

struct ExperimentConfig {
  std::filesystem::path file;  // the config file itself (absolute)
  std::string name{"rvor"};
  uint64_t seed{1};
  int trials{60};  // trials of `windows_per_trial` windows
  int windows_per_trial{100};
  int64_t window_ns{10'000'000};  // the barrier period (spec 1.2: 10 ms)
  double stimulus_hz{1.0};        // for the per-trial VOR gain/phase

  std::filesystem::path brain_config;  // configs/brain/*.yaml
  std::filesystem::path body_config;   // configs/body/*.yaml
  std::filesystem::path body_urdf;     // optional override of the body config's URDF

  std::string transport{"dds"};  // "dds": three processes over Fast DDS; "in-process": one process
  std::string dds_profile{"shm"};  // participant profile: shm | udp_loopback (docs/transport.md)
  std::filesystem::path dds_profiles_xml;
  int domain_id{-1};  // -1: derived from the orchestrator's pid (1..232)
  int64_t barrier_timeout_ms{5000};
  int64_t startup_timeout_ms{20000};

  std::vector<PluginSpec> plugins;

  // Names of the loop's signals recorded in cycles.csv (spec 8.4) and used for the metrics.
  std::string head_joint{"neck_yaw"};    // p_h, v_h and the head command
  std::string eye_joint{"eye_version"};  // p_e, v_e and the eye command
  std::string agonist_readout{"r_ag"};
  std::string antagonist_readout{"r_an"};
  std::string mf_device{"mf"};  // rate devices whose rates go into cycles.csv
  std::string cf_device{"cf"};

  bool write_spikes{true};  // spikes.bin of all populations
  bool draw_figures{true};  // run tools/plot_run.py at the end

  int64_t total_windows() const { return static_cast<int64_t>(trials) * windows_per_trial; }
};

/// Reads and validates an experiment config; relative paths are resolved against the config's
/// folder, plugin names without a '/' against `plugin_dir`. Throws vorloop::ConfigError (file:line:
/// key ...).
ExperimentConfig LoadExperimentConfig(const std::filesystem::path& file,
                                      const std::filesystem::path& plugin_dir);

}  // namespace vorloop::orchestrator
