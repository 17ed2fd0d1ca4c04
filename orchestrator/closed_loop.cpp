// The closed loop, in one place. Per window k (docs/model.md §1.2):
//
//   0. observers may add requests to window k's inputs (e.g. weight statistics at trial ends)
//   1. every participant advances [T_k, T_k + 10 ms) with the inputs the TFs produced in window
//      k-1 (the DDS servers in parallel, in-process engines meanwhile; window 0: empty inputs,
//      i.e. position hold and 0 Hz)
//   2. TFs at t = T_k read window k's outputs and produce window k+1's inputs: a one-window
//      latency that is part of the model
//   3. observers record window k; at a trial end they report it, and a checkpoint may be taken
//
// Time is the integer window index k; T_k = k · window_ns. The loop knows no experiment: what is
// recorded comes from the observers of the experiment's kind (orchestrator/experiments/).
#include "orchestrator/closed_loop.h"

#include "common/transport/cpu_placement.h"
#include "orchestrator/teardown_watchdog.h"

#include <signal.h>
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <fstream>
#include <optional>
#include <random>

#include <nlohmann/json.hpp>

#include "common/checked_io.h"
#include "common/sha256.h"
#include "common/state/state_io.h"
#include "common/transport/dds.h"
#include "common/transport/histogram.h"
#include "orchestrator/checkpoint.h"
#include "orchestrator/control.h"
#include "orchestrator/experiments/experiments.h"
#include "orchestrator/participants.h"
#include "orchestrator/recording/run_recording.h"
#include "orchestrator/tf_chain.h"
#include "vorloop/version.h"

namespace vorloop::orchestrator {

namespace {

using Clock = std::chrono::steady_clock;

// A run id that differs between runs (so stale samples of another run are never taken for ours)
// but never enters the simulation: results depend only on the config and the seed.
uint64_t NewRunId() {
  std::random_device rd;
  return (static_cast<uint64_t>(rd()) << 32) ^ rd() ^ static_cast<uint64_t>(::getpid());
}

nlohmann::json HistogramJson(const transport::LogHistogram& h) {
  return nlohmann::json::parse(h.ToJson());
}

/// The orchestrator's own state: the inputs the TFs produced for the next window (they are
/// part of the loop's state: the participants have not seen them yet) and the observers'.
std::vector<uint8_t> SaveOrchestratorState(const LinkSet& links,
                                           const std::vector<std::unique_ptr<RunObserver>>& obs) {
  state::StateWriter w;
  w.Begin("orchestrator", 1);
  std::vector<uint8_t> cdr;
  for (Link* l : links.links()) {
    std::string why;
    if (!l->EncodeInput(&cdr, &why))
      throw std::runtime_error("cannot encode the next input of '" + l->name() + "': " + why);
    w.PutString("participant", l->name());
    w.PutBytes("next_input_cdr", cdr);
  }
  for (const auto& o : obs) {
    w.PutString("observer", o->name());
    w.PutBytes("observer_state", o->SaveState());
  }
  return w.Take();
}

void LoadOrchestratorState(std::span<const uint8_t> bytes, const LinkSet& links,
                           const std::vector<std::unique_ptr<RunObserver>>& obs) {
  state::StateReader r(bytes, "orchestrator.state");
  r.Begin("orchestrator", 1);
  for (Link* l : links.links()) {
    const std::string name = r.GetString("participant");
    if (name != l->name()) r.Fail("participant", "'" + l->name() + "'", "'" + name + "'");
    const std::vector<uint8_t> cdr = r.GetBytes("next_input_cdr", 1u << 30);
    std::string why;
    if (!l->DecodeInput(cdr, &why))
      throw state::StateError("orchestrator.state: the next input of '" + name +
                              "' does not decode: " + why);
  }
  for (const auto& o : obs) {
    const std::string name = r.GetString("observer");
    if (name != o->name()) r.Fail("observer", std::string("'") + o->name() + "'", "'" + name + "'");
    o->LoadState(r.GetBytes("observer_state", 1u << 30));
  }
  r.ExpectEnd();
}

std::vector<uint8_t> SaveTfStates(const TfChain& tfs) {
  state::StateWriter w;
  w.Begin("transfer_functions", 1);
  const auto states = tfs.SaveStates();
  for (std::size_t i = 0; i < states.size(); ++i) {
    w.PutString("plugin", tfs.names()[i]);
    w.PutBytes("state", states[i]);
  }
  return w.Take();
}

void LoadTfStates(std::span<const uint8_t> bytes, TfChain& tfs) {
  state::StateReader r(bytes, "transfer_functions.state");
  r.Begin("transfer_functions", 1);
  std::vector<std::vector<uint8_t>> states;
  for (const std::string& n : tfs.names()) {
    const std::string name = r.GetString("plugin");
    if (name != n) r.Fail("plugin", "'" + n + "'", "'" + name + "'");
    states.push_back(r.GetBytes("state", 1u << 30));
  }
  r.ExpectEnd();
  tfs.LoadStates(states);
}

std::string TfConfigHash(const ExperimentConfig& c) {
  Sha256 h;
  for (const PluginSpec& p : c.plugins) {
    h.Update(p.name);
    h.Update(Sha256OfFile(p.library));
    h.Update(p.params_yaml);
  }
  return h.HexDigest();
}

}  // namespace

void RunWindows(LinkSet& links, TfChain& tfs, const std::vector<std::unique_ptr<RunObserver>>& obs,
                uint64_t run_id, uint64_t first, uint64_t last, int windows_per_trial,
                int64_t window_ns, const std::function<void(int, uint64_t)>& at_trial_end,
                LoopTimings* timings, int64_t* next_window, const std::atomic<int>* stop,
                const std::function<bool(uint64_t)>& replace_tfs, LoopControl* control) {
  // The observers of a window inside a trial run during the next window's Step, while the servers
  // compute (the links still hold that window's outputs and the next one's inputs): their work,
  // writing the run files, is then off the critical path. At a trial's last window, at the run's
  // last, and however else the loop ends (the catch below), they run at once, so that trial ends,
  // checkpoints and the run's end see every finished window observed.
  std::optional<uint64_t> deferred;
  const auto observe_deferred = [&] {
    if (!deferred) return;
    const uint64_t w = *deferred;
    deferred.reset();
    for (const auto& o : obs) o->AfterWindow(w);  // 3 (of window w)
  };
  const std::function<void()> observe_meanwhile = observe_deferred, nothing;
  try {
    for (uint64_t k = first; k < last; ++k) {
      *next_window = static_cast<int64_t>(k);
      if (stop != nullptr && stop->load() != 0) throw RunInterrupted(stop->load(), k);
      if (control != nullptr && !control->BeforeWindow(k)) throw RunStopped(k);
      for (const auto& o : obs) o->BeforeWindow(k);  // 0
      const LinkStepResult step =
          links.Step(k, deferred ? observe_meanwhile : nothing);  // 1 (and 3 of k-1)
      if (!step.ok) throw std::runtime_error(step.detail);
      timings->round_trip.Record(step.round_trip);
      timings->overhead.Record(step.round_trip - step.max_compute);

      const auto tf_start = Clock::now();
      const bool replayed = replace_tfs && replace_tfs(k);  // replay as tfs: recorded inputs k+1
      if (!replayed && !tfs.Run(run_id, k, static_cast<int64_t>(k) * window_ns))  // 2
        throw std::runtime_error("transfer functions: " + tfs.error());
      timings->tf.Record(Clock::now() - tf_start);

      deferred = k;
      const bool trial_end = (k + 1) % static_cast<uint64_t>(windows_per_trial) == 0;
      if (trial_end || k + 1 == last) observe_deferred();  // 3
      if (control != nullptr) control->AfterWindow(k);
      if (!trial_end) continue;
      const int trial = static_cast<int>((k + 1) / static_cast<uint64_t>(windows_per_trial));
      for (const auto& o : obs) o->AfterTrial(trial);
      if (at_trial_end) at_trial_end(trial, k + 1);
    }
  } catch (const std::exception& first_error) {
    // The loop ends (a stop, a signal, a failure) with the windows before it observed; an
    // observer that fails then too adds its message rather than hiding the first cause.
    try {
      observe_deferred();
    } catch (const std::exception& e) {
      throw std::runtime_error(std::string(first_error.what()) +
                               " (and the observers of the window before it failed: " + e.what() +
                               ")");
    }
    throw;
  }
  *next_window = static_cast<int64_t>(last);
}

RunInterrupted::RunInterrupted(int signal, uint64_t window)
    : std::runtime_error(std::string("interrupted by ") + SignalName(signal) + " before window " +
                         std::to_string(window)),
      signal_(signal) {}

std::string RunSha256(const ExperimentConfig& config) {
  return Sha256OfString(Sha256OfFile(config.file) + "\nseed=" + std::to_string(config.seed) +
                        "\ntrials=" + std::to_string(config.trials));
}

RunOutcome RunExperiment(const ExperimentConfig& config, const RunOptions& options,
                         std::ostream& progress) {
  const auto wall_start = Clock::now();
  const uint64_t run_id = NewRunId();
  const int64_t n_windows = config.total_windows();
  const double window_s = static_cast<double>(config.window_ns) * 1e-9;
  const bool resume = !options.resume_from.empty();
  const std::string run_sha = RunSha256(config);
  const std::filesystem::path checkpoints = options.out_dir / "checkpoints";

  RunOutcome outcome;
  nlohmann::json summary;
  summary["experiment"] = config.name;
  summary["kind"] = config.kind;
  summary["seed"] = config.seed;
  summary["trials_requested"] = config.trials;
  summary["config_file"] = config.file.string();
  summary["run_sha256"] = run_sha;
  if (std::any_of(config.participants.begin(), config.participants.end(),
                  [](const ParticipantSpec& p) { return p.link == "dds"; }))
    summary["participant_profile"] = config.dds_profile;
  nlohmann::json participants = nlohmann::json::array();
  for (const ParticipantSpec& p : config.participants) {
    participants.push_back({{"name", p.name},
                            {"role", p.role},
                            {"launcher", p.launcher},
                            {"link", p.link},
                            {"config", p.config.string()}});
    if (!p.cpus.empty()) participants.back()["cpus"] = transport::FormatCpuList(p.cpus);
  }
  summary["participants"] = participants;
  if (!config.orchestrator_cpus.empty())
    summary["orchestrator_cpus"] = transport::FormatCpuList(config.orchestrator_cpus);
  if (resume) summary["resumed_from"] = options.resume_from;

  std::filesystem::create_directories(options.out_dir);
  LoopTimings timings;
  transport::LogHistogram checkpoint_hist, checkpoint_collect_hist;  // total; states gathered
  std::unique_ptr<LinkSet> links;
  std::unique_ptr<recording::Recorder> recorder;
  std::unique_ptr<RunContext> ctx;
  std::vector<std::unique_ptr<RunObserver>> observers;
  std::unique_ptr<TfChain> tf_chain;
  std::unique_ptr<RunController> controller;    // after tf_chain: destroyed before it
  std::unique_ptr<LoopControl> replay_control;  // options.loop_control's (after tf_chain too)
  uint64_t first = 0;
  int64_t k = 0;
  Clock::time_point loop_start{}, loop_end{};  // for summary.json's phases_s
  try {
    // A checkpoint is read (and refused if unusable) before anything is launched.
    Checkpoint cp;
    if (resume) {
      std::vector<std::string> expected{"transfer_functions", "orchestrator"};
      for (const ParticipantSpec& p : config.participants) expected.push_back(p.name);
      cp = ReadCheckpoint(checkpoints, options.resume_from, run_sha, expected);
      first = cp.window;
      k = static_cast<int64_t>(first);
    }
    links = std::make_unique<LinkSet>(
        config, LaunchOptions{run_id, config.seed, options.bin_dir, options.out_dir, resume,
                              options.replace_participant});
    if (links->domain_id() >= 0) {  // where outside tools find the run (docs/interop.md)
      summary["dds"] = {{"domain_id", links->domain_id()},
                        {"participant_profile", config.dds_profile},
                        {"partition", transport::RunPartition(run_id)},
                        {"run_id", run_id}};
      progress << "dds: domain " << links->domain_id() << ", profile " << config.dds_profile
               << ", run partition " << transport::RunPartition(run_id) << "\n";
    }
    for (std::size_t i = 0; i < links->links().size(); ++i) {
      summary["participants"][i]["config_sha256"] = links->links()[i]->config_sha256();
      summary["participants"][i]["where"] = links->links()[i]->where();
    }
    tf_chain = std::make_unique<TfChain>(config.plugins, links->links());
    TfChain& tfs = *tf_chain;
    summary["plugins"] = tfs.Describe();
    summary["tf_bindings"] = tfs.DescribeBindings();
    if (options.checkpoint_every > 0 && !tfs.UncheckpointablePlugins().empty())
      throw std::runtime_error(
          "--checkpoint-every: the state of transfer function(s) " + tfs.UncheckpointablePlugins() +
          " cannot be saved (no state extension and not declared stateless; TF ABI 1.1, "
          "docs/writing_a_tf_plugin.md)");
    ctx = std::make_unique<RunContext>(RunContext{config, *links, options.out_dir, progress,
                                                  options.progress, options.plot_tool, Clock::now(),
                                                  first});
    observers = MakeObservers(*ctx, resume);
    const std::string tf_hash = TfConfigHash(config);

    const auto checkpoint = [&](int trial, uint64_t next) {
      if (options.checkpoint_every <= 0 || trial % options.checkpoint_every != 0) return;
      // A resume rebuilds the config's plugins: after a hot swap its TF states would not fit.
      if (std::any_of(tfs.swaps().begin(), tfs.swaps().end(),
                      [](const SwapRecord& r) { return r.ok; })) {
        progress << "checkpoint at trial " << trial
                 << " skipped: transfer functions were hot-swapped (a resume would load the "
                    "config's plugins)\n"
                 << std::flush;
        summary["checkpoints_skipped"].push_back(trial);
        return;
      }
      const auto c0 = Clock::now();
      Checkpoint out;
      out.trial = trial;
      out.window = next;
      out.run_sha256 = run_sha;
      for (Link* l : links->links())
        out.parts.push_back({l->name(), l->role(), l->config_sha256(), l->SaveState(next)});
      out.parts.push_back({"transfer_functions", "tf", tf_hash, SaveTfStates(tfs)});
      out.parts.push_back(
          {"orchestrator", "orchestrator", run_sha, SaveOrchestratorState(*links, observers)});
      const auto c1 = Clock::now();
      WriteCheckpoint(checkpoints, out);
      checkpoint_hist.Record(Clock::now() - c0);
      checkpoint_collect_hist.Record(c1 - c0);
      // Per checkpoint, in summary.json only: the recording depends on the config and seed alone.
      const auto ms = [](auto d) { return std::chrono::duration<double, std::milli>(d).count(); };
      summary["checkpoints_ms"].push_back(
          {{"trial", trial}, {"collect", ms(c1 - c0)}, {"total", ms(Clock::now() - c0)}});
      if (recorder)
        recorder->Event(next, nlohmann::json{{"event", "checkpoint"},
                                             {"window", next},
                                             {"trial", trial},
                                             {"name", "trial-" + std::to_string(trial)}}
                                  .dump());
    };
    const auto at_trial_end = [&](int trial, uint64_t next) {
      checkpoint(trial, next);
      if (recorder) recorder->Flush();  // a crash loses at most the current trial
    };

    if (resume) {
      for (Link* l : links->links()) {
        const CheckpointPart* part = cp.Find(l->name());
        if (part->config_sha256 != l->config_sha256())
          throw std::runtime_error(
              (checkpoints / options.resume_from / (l->name() + ".state")).string() +
              ": saved with config_sha256 " + part->config_sha256 + ", participant '" + l->name() +
              "' loaded " + l->config_sha256());
        l->LoadState(first, part->bytes);
      }
      if (cp.Find("transfer_functions")->config_sha256 != tf_hash)
        throw std::runtime_error(
            (checkpoints / options.resume_from / "transfer_functions.state").string() +
            ": the TF plugins or their parameters changed since the "
            "checkpoint");
      LoadTfStates(cp.Find("transfer_functions")->bytes, tfs);
      LoadOrchestratorState(cp.Find("orchestrator")->bytes, *links, observers);
      links->ResumeAt(first);
      progress << "resumed from " << (checkpoints / options.resume_from).string() << " at window "
               << first << "\n";
    }

    links->AddTap(options.tap);
    if (options.record) {
      recorder = recording::StartRecording(config, options, *links, run_id);
      links->AddTap(recorder.get());
      summary["recording"] = recorder->path().string();
    }
    if (options.control_topic || options.watch_plugins) {
      ControlOptions co;
      co.topic = options.control_topic;
      co.transport = DefaultControlTransport(config.dds_profiles_xml, config.dds_profile);
      co.watch_plugins = options.watch_plugins;
      co.start_paused = options.start_paused;
      co.run_id = run_id;
      co.run_name = options.out_dir.filename().string();
      co.run_dir = std::filesystem::absolute(options.out_dir).lexically_normal();
      co.windows = static_cast<uint64_t>(n_windows);
      co.hold = [&links](uint64_t window) { links->Hold(window); };
      controller = std::make_unique<RunController>(tfs, std::move(co), progress);
      // Control events (pause, step, stop, swaps with the plugin's SHA-256) go into the recording
      // at the window where they took effect.
      if (recorder)
        controller->OnControlEvent = [&recorder](const ControlEvent& e) {
          nlohmann::json j = {{"event", "control"}, {"command", e.command}, {"window", e.window},
                              {"origin", e.origin}, {"ok", e.ok},           {"detail", e.detail}};
          if (e.swap)
            j["swap"] = {{"tf", e.swap->tf},
                         {"plugin", e.swap->plugin},
                         {"sha256", e.swap->sha256},
                         {"params", e.swap->params_yaml},
                         {"result", e.swap->ok ? "swapped" : "refused"}};
          if (recorder) recorder->Event(e.window, j.dump());
        };
    }

    if (!controller && options.loop_control) replay_control = options.loop_control(tfs);

    ctx->loop_start = Clock::now();
    loop_start = ctx->loop_start;
    RunWindows(*links, tfs, observers, run_id, first, static_cast<uint64_t>(n_windows),
               config.windows_per_trial, config.window_ns, at_trial_end, &timings, &k,
               options.stop_signal, options.replace_tfs,
               controller ? static_cast<LoopControl*>(controller.get()) : replay_control.get());
    loop_end = Clock::now();
    if (recorder) {
      recorder->Event(static_cast<uint64_t>(n_windows),
                      nlohmann::json{{"event", "run_end"}, {"window", n_windows}}.dump());
      if (controller) controller->OnControlEvent = nullptr;  // nothing after the recording's end
      recorder->Close();
    }
    outcome.completed = true;
    outcome.windows_done = n_windows;
    summary["status"] = "completed";
  } catch (const RunStopped&) {
    outcome.stopped = true;
    outcome.windows_done = k;
    summary["status"] = "stopped";
    summary["stopped_window"] = k;
    progress << "run stopped before window " << k << "\n" << std::flush;
  } catch (const RunInterrupted& e) {
    // Between two windows: every file is complete up to window k-1.
    outcome.completed = false;
    outcome.windows_done = k;
    outcome.error = e.what();
    outcome.signal = e.signal();
    summary["status"] = "interrupted";
    summary["interrupted_window"] = k;
    summary["signal"] = SignalName(e.signal());
    summary["error"] = outcome.error;
    progress << "run " << outcome.error << "; stopping the participants\n" << std::flush;
  } catch (const std::exception& e) {
    outcome.completed = false;
    outcome.windows_done = k;
    outcome.error = e.what();
    summary["status"] = "aborted";
    summary["aborted_window"] = k;
    summary["error"] = outcome.error;
    progress << "run aborted at window " << k << ": " << outcome.error << "\n" << std::flush;
    // Before the clean-up writes anything more (the servers' final weights, which can fill what
    // a full disk has left): a summary that at least says "aborted" and why.
    try {
      ReplaceFileChecked(options.out_dir / "summary.json", summary.dump(2) + "\n");
    } catch (const WriteError& w) {
      progress << "cannot write even a short summary: " << w.what() << "\n" << std::flush;
    }
  }
  if (recorder) {  // an aborted run's recording is still closed as a complete file if possible
    try {
      if (controller) controller->OnControlEvent = nullptr;
      if (!outcome.completed) recorder->Close();
    } catch (const std::exception& e) {
      summary["recording_error"] = e.what();
    }
    summary["recording_messages"] = recorder->message_count();
    summary["recording_bytes"] = recorder->bytes_written();
    summary["recording_seconds"] = std::chrono::duration<double>(recorder->busy()).count();
  }

  // Clean-up never loses the summary: each step that can fail records why instead of throwing.
  if (links) {
    try {
      const std::string stop_report =
          links->Stop(outcome.completed     ? "run completed"
                      : outcome.stopped     ? "run stopped by request"
                      : outcome.signal != 0 ? "run " + outcome.error
                                            : "run aborted: " + outcome.error);
      if (!stop_report.empty()) summary["shutdown"] = stop_report;
      summary["stage_us"] = nlohmann::json::parse(links->TimingsJson());
      // CPU per process: on a machine with few cores the participants compete for them, so the
      // loop can take longer than the slowest server's compute plus the barrier.
      if (links->domain_id() >= 0) {
        const auto json = [](const transport::CpuTimes& c) {
          return nlohmann::json{{"user", c.user_s}, {"sys", c.sys_s}};
        };
        rusage self{};
        getrusage(RUSAGE_SELF, &self);
        summary["cpu_s"]["orchestrator"] = json(transport::CpuTimesOf(self));
        for (const LinkSet::ProcessCpu& c : links->process_cpu())
          summary["cpu_s"][c.name] = json(c.cpu);
      }
    } catch (const std::exception& e) {
      summary["shutdown"] = std::string("stopping the participants failed: ") + e.what();
    }
  }
  summary["stage_us"]["transfer_functions"] = HistogramJson(timings.tf);
  summary["stage_us"]["step_round_trip"] = HistogramJson(timings.round_trip);
  if (checkpoint_hist.count() > 0) {
    summary["stage_us"]["checkpoint"] = HistogramJson(checkpoint_hist);
    summary["stage_us"]["checkpoint_collect"] = HistogramJson(checkpoint_collect_hist);
  }
  summary["barrier_us"] = {{"median", timings.overhead.median().count() / 1e3},
                           {"p99", timings.overhead.p99().count() / 1e3},
                           {"mean", timings.overhead.mean().count() / 1e3},
                           {"definition",
                            "per window: step round trip minus the slowest participant's "
                            "compute time"}};

  const double wall = std::chrono::duration<double>(Clock::now() - wall_start).count();
  const double sim =
      static_cast<double>(outcome.windows_done - static_cast<int64_t>(first)) * window_s;
  summary["wall_seconds"] = wall;
  if (loop_end != Clock::time_point{}) {  // where the wall time went (a completed loop)
    const auto s_of = [](Clock::duration d) { return std::chrono::duration<double>(d).count(); };
    summary["phases_s"] = {{"startup", s_of(loop_start - wall_start)},
                           {"loop", s_of(loop_end - loop_start)},
                           {"shutdown", wall - s_of(loop_end - wall_start)}};
  }
  summary["sim_seconds"] = sim;
  summary["real_time_factor"] = wall > 0 ? sim / wall : 0.0;
  summary["windows"] = outcome.windows_done;
  try {
    summary["config_sha256"] = Sha256OfFile(config.file);
  } catch (const std::exception& e) {
    summary["config_sha256"] = std::string("unavailable: ") + e.what();
  }
  summary["versions"] = {{"vorloop", VL_VERSION},
                         {"fast_dds", "2.9 (Debian)"},
                         {"simbody", "3.7 (Debian)"},
                         {"compiler", __VERSION__}};
  if (options.summary_replay) {
    try {
      summary["replay"] = nlohmann::json::parse(options.summary_replay());
      summary["replay_mismatches"] = summary["replay"]["replay_mismatches"];
    } catch (const std::exception& e) {
      summary["replay"] = std::string("unavailable: ") + e.what();
    }
  }
  if (controller)
    controller->RefuseLoadingSwaps(summary["status"].get<std::string>(),
                                   static_cast<uint64_t>(outcome.windows_done));
  if (tf_chain) {
    nlohmann::json swaps = nlohmann::json::array();
    for (const SwapRecord& r : tf_chain->swaps())
      swaps.push_back({{"window", r.window},
                       {"tf", r.tf},
                       {"plugin", r.plugin},
                       {"sha256", r.sha256},
                       {"result", r.ok ? "swapped" : "refused"},
                       {"detail", r.reason},
                       {"load_ms", r.load_ms},
                       {"prepare_ms", r.prepare_ms},
                       {"first_step_ms", r.first_step_ms},
                       {"apply_ms", r.apply_ms}});
    summary["swaps"] = swaps;
    if (!tf_chain->swaps().empty()) summary["plugins_at_end"] = tf_chain->Describe();
  }
  if (controller) {
    summary["control"] = controller->SummaryJson();
    controller->Finish(summary["status"].get<std::string>(),
                       static_cast<uint64_t>(outcome.windows_done));
  }
  const RunEnd end{outcome.completed, outcome.windows_done};
  for (auto& o : observers) {
    try {
      o->AtRunEnd(end, &summary);
    } catch (const std::exception& e) {
      summary["observer_errors"][o->name()] = e.what();
    }
  }
  try {
    ReplaceFileChecked(options.out_dir / "summary.json", summary.dump(2) + "\n");
  } catch (const WriteError& e) {  // the full summary is lost (a short one may be there): not 0
    outcome.completed = false;
    outcome.error = e.what();
    progress << "run aborted: " << e.what() << "\n" << std::flush;
    return outcome;
  }
  for (auto& o : observers) o->AfterSummary();
  // Everything the run produces is written; what follows is the teardown of the participants,
  // the control server and the plugins (the locals above), which Fast DDS 2.9 once never
  // finished (docs/faults.md). The caller disarms the watchdog when it is done.
  if (options.teardown_watchdog != nullptr)
    options.teardown_watchdog->Arm(
        std::chrono::seconds(20), ExitCode(outcome),
        (options.out_dir / "summary.json").string() + " and the other files");
  return outcome;
}

}  // namespace vorloop::orchestrator
