// The closed loop of one experiment, in one place. Per window k (spec 1.2):
//
//   1. body  advances [T_k, T_k + 10 ms) under the joint commands the TFs produced in window k-1
//   2. brain advances 20 steps with the Poisson rates the TFs produced in window k-1
//      (1 and 2 run in parallel, in two server processes; window 0: position hold, 0 Hz)
//   3. TFs at t = T_k read window k's joint state and brain output and produce window k+1's
//      joint commands and rates: a one-window latency that is part of the model
//   4. the recorder appends window k (cycles.csv, spikes.bin; trials.csv at trial ends)
//
// Time is the integer window index k; T_k = k · window_ns.
#include "orchestrator/closed_loop.h"

#include <unistd.h>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <random>
#include <sstream>

#include <nlohmann/json.hpp>

#include "common/sha256.h"
#include "common/transport/child_process.h"
#include "common/transport/histogram.h"
#include "orchestrator/engines.h"
#include "orchestrator/run_recorder.h"
#include "orchestrator/tf_chain.h"
#include "transfer_functions/vor_tfs.h"

namespace vorloop::orchestrator {

namespace {

using Clock = std::chrono::steady_clock;

int FindJoint(const msg::JointState& s, const std::string& name) {
  for (std::size_t j = 0; j < s.joints().size(); ++j)
    if (s.joints()[j].joint() == name) return static_cast<int>(j);
  return -1;
}

int FindReadout(const msg::BrainOutput& b, const std::string& name) {
  for (std::size_t i = 0; i < b.readout_names().size(); ++i)
    if (b.readout_names()[i] == name) return static_cast<int>(i);
  return -1;
}

double CommandFor(const msg::JointCommands& c, const std::string& joint) {
  for (const msg::JointCommand& j : c.commands())
    if (j.joint() == joint) return j.value();
  return 0.0;
}

// A run id that differs between runs (so stale samples of another run are never taken for ours)
// but never enters the simulation: results depend only on the config and the seed.
uint64_t NewRunId() {
  std::random_device rd;
  return (static_cast<uint64_t>(rd()) << 32) ^ rd() ^ static_cast<uint64_t>(::getpid());
}

nlohmann::json HistogramJson(const transport::LogHistogram& h) {
  return nlohmann::json::parse(h.ToJson());
}

}  // namespace

RunOutcome RunExperiment(const ExperimentConfig& config, const RunOptions& options,
                         std::ostream& progress) {
  const auto wall_start = Clock::now();
  const uint64_t run_id = NewRunId();
  const int64_t n_windows = config.total_windows();
  const double window_s = static_cast<double>(config.window_ns) * 1e-9;

  RunOutcome outcome;
  nlohmann::json summary;
  summary["experiment"] = config.name;
  summary["seed"] = config.seed;
  summary["transport"] = config.transport;
  if (config.transport == "dds") summary["participant_profile"] = config.dds_profile;
  summary["trials_requested"] = config.trials;
  summary["config_file"] = config.file.string();

  transport::LogHistogram tf_hist, overhead_hist, round_trip_hist;
  std::unique_ptr<Engines> engines;
  std::unique_ptr<RunRecorder> recorder;
  int64_t k = 0;
  try {
    recorder = std::make_unique<RunRecorder>(options.out_dir, config.windows_per_trial, window_s,
                                             config.stimulus_hz, config.write_spikes,
                                             config.mf_device, config.cf_device);
    TfChain tfs(config.plugins);
    summary["plugins"] = tfs.Describe();
    engines = StartEngines(config, {run_id, config.seed, options.bin_dir, options.out_dir});
    summary["brain_config_sha256"] = engines->BrainConfigHash();
    summary["body_config_sha256"] = engines->BodyConfigHash();

    // Window 0 runs with no commands (all joints hold position 0) and no rates (0 Hz).
    engines->brain_input().devices().clear();
    engines->brain_input().spikes().clear();
    engines->body_input().commands().clear();

    int head = -1, eye = -1, r_ag = -1, r_an = -1;
    const tf::CfParams gaze_error_params;  // spec 6.3 defaults, for the recorded error e only
    const auto loop_start = Clock::now();
    for (k = 0; k < n_windows; ++k) {
      // Weight statistics (spec 8.2) at the end of window 0 (names for the trials.csv header) and
      // of every trial's last window.
      engines->brain_input().weight_stats(k == 0 || (k + 1) % config.windows_per_trial == 0);
      const EngineStepResult step = engines->Step(static_cast<uint64_t>(k));  // 1 + 2
      if (!step.ok) throw std::runtime_error(step.detail);
      round_trip_hist.Record(step.round_trip);
      overhead_hist.Record(step.round_trip - step.max_compute);

      const msg::JointState& joints = engines->body_output();
      const msg::BrainOutput& brain = engines->brain_output();
      const int64_t t_ns = k * config.window_ns;  // TF time argument T_k (spec 1.2)
      const auto tf_start = Clock::now();
      if (!tfs.Run(run_id, static_cast<uint64_t>(k), t_ns, joints, brain,  // 3
                   &engines->body_input(), &engines->brain_input()))
        throw std::runtime_error("transfer functions: " + tfs.error());
      tf_hist.Record(Clock::now() - tf_start);

      if (k == 0) {
        head = FindJoint(joints, config.head_joint);
        eye = FindJoint(joints, config.eye_joint);
        r_ag = FindReadout(brain, config.agonist_readout);
        r_an = FindReadout(brain, config.antagonist_readout);
        if (head < 0 || eye < 0)
          throw std::runtime_error("the body's joint state has no joint '" +
                                   (head < 0 ? config.head_joint : config.eye_joint) +
                                   "' (signals.head_joint / signals.eye_joint)");
        if (r_ag < 0 || r_an < 0)
          throw std::runtime_error("the brain's output has no read-out '" +
                                   (r_ag < 0 ? config.agonist_readout : config.antagonist_readout) +
                                   "' (signals.agonist_readout / signals.antagonist_readout)");
      }
      CycleSignals s;
      s.t_s = static_cast<double>(t_ns) * 1e-9;
      s.p_h = joints.joints()[head].position();
      s.v_h = joints.joints()[head].velocity();
      s.p_e = joints.joints()[eye].position();
      s.v_e = joints.joints()[eye].velocity();
      s.cmd_head = CommandFor(engines->body_input(), config.head_joint);
      s.cmd_eye = CommandFor(engines->body_input(), config.eye_joint);
      s.r_ag = brain.readout_values()[r_ag];
      s.r_an = brain.readout_values()[r_an];
      s.e = tf::GazeError(s.p_h, s.p_e, s.v_h, s.v_e, gaze_error_params);
      if (recorder->AddWindow(static_cast<uint64_t>(k), s, brain, engines->brain_input()) &&  // 4
          options.progress) {
        const TrialMetrics& m = recorder->trials().back();
        const double wall = std::chrono::duration<double>(Clock::now() - loop_start).count();
        const double sim = static_cast<double>(k + 1) * window_s;
        double cf = 0;
        for (std::size_t g = 0; g < recorder->groups().size(); ++g)
          if (recorder->groups()[g].name == "CF") cf = m.rates_hz[g];
        char line[200];
        std::snprintf(line, sizeof line,
                      "trial %3d/%d  MAE %.3f rad/s  gain %.2f  CF %5.2f Hz  %.0fx real time  "
                      "ETA %.1f s\n",
                      m.trial, config.trials, m.mae_rad_s, m.vor_gain, cf, sim / wall,
                      wall / sim * (static_cast<double>(n_windows) * window_s - sim));
        progress << line << std::flush;
      }
    }
    outcome.completed = true;
    outcome.windows_done = n_windows;
    summary["status"] = "completed";
  } catch (const std::exception& e) {
    outcome.completed = false;
    outcome.windows_done = k;
    outcome.error = e.what();
    summary["status"] = "aborted";
    summary["aborted_window"] = k;
    summary["error"] = outcome.error;
    progress << "run aborted at window " << k << ": " << outcome.error << "\n" << std::flush;
  }

  // Clean-up never loses the summary: each step that can fail records why instead of throwing.
  if (engines) {
    try {
      const std::string stop_report =
          engines->Stop(outcome.completed ? "run completed" : "run aborted: " + outcome.error);
      if (!stop_report.empty()) summary["shutdown"] = stop_report;
      summary["stage_us"] = nlohmann::json::parse(engines->TimingsJson());
    } catch (const std::exception& e) {
      summary["shutdown"] = std::string("stopping the engines failed: ") + e.what();
    }
  }
  summary["stage_us"]["transfer_functions"] = HistogramJson(tf_hist);
  summary["stage_us"]["step_round_trip"] = HistogramJson(round_trip_hist);
  summary["barrier_us"] = {{"median", overhead_hist.median().count() / 1e3},
                           {"p99", overhead_hist.p99().count() / 1e3},
                           {"definition",
                            "per window: step round trip minus the slower server's "
                            "compute time"}};

  const double wall = std::chrono::duration<double>(Clock::now() - wall_start).count();
  const double sim = static_cast<double>(outcome.windows_done) * window_s;
  summary["wall_seconds"] = wall;
  summary["sim_seconds"] = sim;
  summary["real_time_factor"] = wall > 0 ? sim / wall : 0.0;
  summary["windows"] = outcome.windows_done;
  try {
    summary["config_sha256"] = Sha256OfFile(config.file);
  } catch (const std::exception& e) {
    summary["config_sha256"] = std::string("unavailable: ") + e.what();
  }
  summary["versions"] = {{"vorloop", "0.1.0"},
                         {"fast_dds", "2.9 (Debian)"},
                         {"simbody", "3.7 (Debian)"},
                         {"compiler", __VERSION__}};
  if (recorder) {
    recorder->Flush();
    const auto& trials = recorder->trials();
    summary["trials"] = trials.size();
    nlohmann::json mae = nlohmann::json::array(), gain = nlohmann::json::array(),
                   phase = nlohmann::json::array(), rates = nlohmann::json::object();
    for (const TrialMetrics& m : trials) {
      mae.push_back(m.mae_rad_s);
      gain.push_back(m.vor_gain);
      phase.push_back(m.vor_phase_deg);
    }
    for (std::size_t g = 0; g < recorder->groups().size(); ++g) {
      nlohmann::json r = nlohmann::json::array();
      for (const TrialMetrics& m : trials) r.push_back(m.rates_hz[g]);
      rates[recorder->groups()[g].name] = r;
    }
    summary["mae_per_trial"] = mae;
    summary["vor_gain_per_trial"] = gain;
    summary["vor_phase_deg_per_trial"] = phase;
    summary["rates_hz_per_trial"] = rates;
    summary["spike_raster_sha256"] = recorder->RasterSha256();
    nlohmann::json weights = nlohmann::json::object();
    for (std::size_t i = 0; i < recorder->weight_stat_names().size(); ++i) {
      nlohmann::json v = nlohmann::json::array();
      for (const auto& t : recorder->weight_stats())
        v.push_back(i < t.size() ? nlohmann::json(t[i]) : nlohmann::json());
      weights[recorder->weight_stat_names()[i]] = v;
    }
    summary["weights_nS_per_trial"] = weights;
  }
  {
    std::ofstream os(options.out_dir / "summary.json");
    os << summary.dump(2) << "\n";
  }

  if (!options.plot_tool.empty() && config.draw_figures && recorder &&
      !recorder->trials().empty()) {
    transport::ChildSpec plot;
    plot.executable = "/usr/bin/python3";
    plot.args = {options.plot_tool.string(), options.out_dir.string()};
    plot.stdout_file = options.out_dir / "plot.log";
    plot.stderr_file = options.out_dir / "plot.err.log";
    plot.kill_with_parent = true;
    try {
      transport::ChildProcess p(plot);
      const auto st = p.WaitFor(std::chrono::minutes(5));
      if (!st || !st->ok())
        progress << "figures: plot tool failed (" << (st ? st->Describe() : "timed out")
                 << "), see " << (options.out_dir / "plot.err.log").string() << "\n";
      else
        progress << "figures: " << (options.out_dir / "figures").string() << "\n";
    } catch (const std::exception& e) {
      progress << "figures: cannot run the plot tool: " << e.what() << "\n";
    }
  }
  return outcome;
}

}  // namespace vorloop::orchestrator
