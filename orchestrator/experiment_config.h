// The experiment config (configs/experiments/*.yaml): which participants (brain, body, ...) run
// where, which transfer-function plugins in which order, how the processes talk, how long to run,
// which experiment observers record what. Parsed once at the edge; every room then receives only
// its own file path / typed sub-config.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

namespace vorloop::orchestrator {

/// One transfer-function plugin as listed in the experiment config, in evaluation order.
struct PluginSpec {
  std::string name;               // as written in the config (e.g. "head_twist")
  std::filesystem::path library;  // resolved path of the .so
  std::string params_yaml;        // the plugin's `params` mapping, re-emitted as YAML text
  std::string where;              // "file:line" of the entry, for messages
  /// Optional explicit wiring: port name -> participant name. Ports not listed bind to the one
  /// participant that publishes (inputs) or reads (outputs) the port's IDL type.
  std::map<std::string, std::string> bind;
};

/// How the ssh launcher reaches a participant's host (launcher: ssh). Paths on the orchestrator's
/// side are resolved against the config file's folder; bin_dir and profiles_xml are paths on the
/// remote host and are taken as written.
struct SshSpec {
  std::string user;                     // "" = ssh's default (the current user or ~/.ssh/config)
  int port{22};                         // 1..65535
  std::filesystem::path identity_file;  // "" = ssh's default keys
  std::filesystem::path known_hosts;    // "" = ssh's default
  std::string bin_dir;                  // remote: where brain_server / body_server are
  std::string profiles_xml;             // remote: the Fast DDS profiles the server loads
  std::string participant_profile;      // "" = the run's transport.participant_profile
  std::string where;                    // "file:line" of the ssh mapping
};

/// One participant of the run: a named engine with a role, its config, how its process comes to
/// exist (launcher) and how window k's messages reach it (link).
struct ParticipantSpec {
  std::string name;              // unique in the run, e.g. "brain"; selects the DDS topics
  std::string role;              // "brain" or "body" (orchestrator/roles.h)
  std::filesystem::path config;  // the role's own config file
  std::filesystem::path urdf;    // body only: optional override of the body config's URDF
  /// "local": a child process; "in-process": inside the orchestrator; "attach": a server started
  /// by hand (`--serve --attach`) found through the lobby (orchestrator/attach.h); "ssh": started
  /// on `host` over OpenSSH, then attached.
  std::string launcher{"local"};
  std::string link;  // "dds" or "in-process" (default: follows the launcher)
  /// attach: optional, the host name the server must report; ssh: the ssh destination (required).
  std::string host;
  SshSpec ssh;  // launcher ssh only
  /// launcher local: the CPUs of its process (the `placement:` section; docs/transport.md "CPU
  /// placement"); empty = the scheduler's choice.
  std::vector<int> cpus;
  std::string where;  // "file:line" of the entry, for messages
};

struct ExperimentConfig {
  std::filesystem::path file;  // the config file itself (absolute)
  std::string name{"rvor"};
  /// Which experiment observers record the run: "rvor" (VOR metrics, cycles.csv, figures) or
  /// "tracking" (a joint following a sine velocity target). orchestrator/experiments/.
  std::string kind{"rvor"};
  uint64_t seed{1};
  int trials{60};  // trials of `windows_per_trial` windows
  int windows_per_trial{100};
  int64_t window_ns{10'000'000};  // the barrier period (docs/model.md §1.2: 10 ms)
  double stimulus_hz{1.0};        // for the per-trial VOR gain/phase, and the tracking target

  std::vector<ParticipantSpec> participants;

  std::string dds_profile{"shm"};  // a <participant> profile of dds_profiles_xml (shm, ...)
  std::filesystem::path dds_profiles_xml;
  std::filesystem::path dds_security_dir;  // DDS-Security material (docs/security.md); "" = off
  int domain_id{-1};                       // -1: derived from the orchestrator's pid (1..101)
  int64_t barrier_timeout_ms{5000};
  int64_t startup_timeout_ms{20000};
  /// The servers' idle backstop (--idle-timeout-s): 0 = max(10 s, (startup + 2 x barrier timeout)
  /// / 1000 + 5 s). It must outlast any silence of a running orchestrator: the other servers'
  /// start-up and a barrier timeout (a pause does not count: the orchestrator holds the servers).
  int64_t server_idle_timeout_s{0};

  std::vector<PluginSpec> plugins;

  // r-VOR: names of the loop's signals recorded in cycles.csv (docs/model.md §8.4).
  std::string head_joint{"neck_yaw"};    // p_h, v_h and the head command
  std::string eye_joint{"eye_version"};  // p_e, v_e and the eye command
  std::string agonist_readout{"r_ag"};
  std::string antagonist_readout{"r_an"};
  std::string mf_device{"mf"};  // rate devices whose rates go into cycles.csv
  std::string cf_device{"cf"};

  // tracking: the joint whose velocity is compared with the velocity command of the window before.
  std::string tracking_joint{"neck_yaw"};

  bool write_spikes{true};  // spikes.bin of all populations
  bool draw_figures{true};  // run tools/plot_run.py at the end

  /// CPU placement of the orchestrator process (the `placement:` section's "orchestrator";
  /// common/transport/cpu_placement.h, docs/transport.md "CPU placement"); empty = the
  /// scheduler's choice. A participant's is ParticipantSpec::cpus.
  std::vector<int> orchestrator_cpus;
  std::string placement_where;  // "file:line" of the placement section, for messages

  int64_t total_windows() const { return static_cast<int64_t>(trials) * windows_per_trial; }
  /// The participant called `name`, or nullptr.
  const ParticipantSpec* Find(const std::string& name) const;
};

/// Reads and validates an experiment config; relative paths are resolved against the config's
/// folder, plugin names without a '/' against `plugin_dir`. Throws vorloop::ConfigError (file:line:
/// key ...).
ExperimentConfig LoadExperimentConfig(const std::filesystem::path& file,
                                      const std::filesystem::path& plugin_dir);

}  // namespace vorloop::orchestrator
