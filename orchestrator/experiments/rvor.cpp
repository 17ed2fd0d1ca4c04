// The r-VOR experiment's observers (docs/model.md §8): per window the loop's signals (cycles.csv)
// and spikes (spikes.bin), per trial the MAE, VOR gain and phase, rates and plastic-weight
// statistics (trials.csv) and a progress line, at the end the summary fields and the figures.
#include <chrono>
#include <cstdio>

#include "common/transport/child_process.h"
#include "orchestrator/experiments/experiments.h"
#include "orchestrator/roles.h"
#include "orchestrator/run_recorder.h"
#include "transfer_functions/vor_tfs.h"

namespace vorloop::orchestrator {

namespace {

using Clock = std::chrono::steady_clock;
using BrainLink = TypedLink<msg::BrainInput, msg::BrainOutput>;
using BodyLink = TypedLink<msg::JointCommands, msg::JointState>;

/// Decimals of the real-time factor in the progress line: "0.2x" or "9.4x" rather than "0x"
/// or "9x" below 10, whole numbers above.
int SpeedDecimals(double sim_s, double wall_s) { return wall_s > 0 && sim_s < 10 * wall_s ? 1 : 0; }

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

template <class L>
L* Require(const LinkSet& links, const char* role) {
  L* l = dynamic_cast<L*>(links.FindRole(role));
  if (l == nullptr)
    throw std::runtime_error(std::string("experiment kind rvor needs a participant with role ") +
                             role);
  return l;
}

class RvorObserver final : public RunObserver {
 public:
  RvorObserver(RunContext& ctx, bool resume)
      : ctx_(ctx),
        c_(ctx.config),
        brain_(Require<BrainLink>(ctx.links, "brain")),
        body_(Require<BodyLink>(ctx.links, "body")),
        recorder_(ctx.out_dir, c_.windows_per_trial, static_cast<double>(c_.window_ns) * 1e-9,
                  c_.stimulus_hz, c_.write_spikes, c_.mf_device, c_.cf_device, resume) {}

  const char* name() const override { return "rvor"; }

  void BeforeWindow(uint64_t k) override {
    // Weight statistics (docs/model.md §8.2) at the end of window 0 (names for the trials.csv
    // header) and of every trial's last window.
    brain_->input().weight_stats(k == 0 || (k + 1) % c_.windows_per_trial == 0);
  }

  void AfterWindow(uint64_t k) override {
    const msg::JointState& joints = body_->output();
    const msg::BrainOutput& brain = brain_->output();
    if (head_ < 0) Resolve(joints, brain);
    CycleSignals s;
    s.t_s = static_cast<double>(static_cast<int64_t>(k) * c_.window_ns) * 1e-9;
    s.p_h = joints.joints()[head_].position();
    s.v_h = joints.joints()[head_].velocity();
    s.p_e = joints.joints()[eye_].position();
    s.v_e = joints.joints()[eye_].velocity();
    s.cmd_head = CommandFor(body_->input(), c_.head_joint);
    s.cmd_eye = CommandFor(body_->input(), c_.eye_joint);
    s.r_ag = brain.readout_values()[r_ag_];
    s.r_an = brain.readout_values()[r_an_];
    s.e = tf::GazeError(s.p_h, s.p_e, s.v_h, s.v_e, gaze_error_params_);
    recorder_.AddWindow(k, s, brain, brain_->input());
    if (ctx_.show_progress) ProgressWithinTrial(k);
  }

  void AfterTrial(int) override {
    if (!ctx_.show_progress || recorder_.trials().empty()) return;
    const TrialMetrics& m = recorder_.trials().back();
    const double window_s = static_cast<double>(c_.window_ns) * 1e-9;
    const double wall = std::chrono::duration<double>(Clock::now() - ctx_.loop_start).count();
    const double sim = static_cast<double>(static_cast<int64_t>(m.trial) * c_.windows_per_trial -
                                           static_cast<int64_t>(ctx_.first_window)) *
                       window_s;
    const double left =
        static_cast<double>(c_.total_windows() - int64_t{m.trial} * c_.windows_per_trial) *
        window_s;
    double cf = 0;
    for (std::size_t g = 0; g < recorder_.groups().size(); ++g)
      if (recorder_.groups()[g].name == "CF") cf = m.rates_hz[g];
    char line[200];
    std::snprintf(line, sizeof line,
                  "trial %3d/%d  MAE %.3f rad/s  gain %.2f  CF %5.2f Hz  %.*fx real time  "
                  "ETA %.1f s\n",
                  m.trial, c_.trials, m.mae_rad_s, m.vor_gain, cf, SpeedDecimals(sim, wall),
                  wall > 0 ? sim / wall : 0.0, sim > 0 ? wall / sim * left : 0.0);
    ctx_.progress << line << std::flush;
    last_progress_ = Clock::now();
  }

  /// A line at least every kProgressEvery of wall time also inside a trial, however long the trial
  /// (issue 11, defect 10: a trial of 10^6 windows printed nothing for minutes). One clock read per
  /// window (a vDSO call, ~25 ns against a window of ~1 ms).
  void ProgressWithinTrial(uint64_t k) {
    static constexpr auto kProgressEvery = std::chrono::seconds(5);
    const auto now = Clock::now();
    if (last_progress_ == Clock::time_point{}) last_progress_ = ctx_.loop_start;
    if (now - last_progress_ < kProgressEvery) return;
    last_progress_ = now;
    const int64_t per_trial = c_.windows_per_trial;
    const int64_t w = static_cast<int64_t>(k);
    const double window_s = static_cast<double>(c_.window_ns) * 1e-9;
    const double wall = std::chrono::duration<double>(now - ctx_.loop_start).count();
    const double sim =
        static_cast<double>(w + 1 - static_cast<int64_t>(ctx_.first_window)) * window_s;
    const double left = static_cast<double>(c_.total_windows() - w - 1) * window_s;
    char line[200];
    std::snprintf(line, sizeof line,
                  "trial %3lld/%d  window %lld/%lld of the trial  %.*fx real time  ETA %.1f s\n",
                  static_cast<long long>(w / per_trial + 1), c_.trials,
                  static_cast<long long>(w % per_trial + 1), static_cast<long long>(per_trial),
                  SpeedDecimals(sim, wall), wall > 0 ? sim / wall : 0.0,
                  sim > 0 ? wall / sim * left : 0.0);
    ctx_.progress << line << std::flush;
  }

  void AtRunEnd(const RunEnd&, nlohmann::json* summary) override {
    recorder_.Flush();
    nlohmann::json& out = *summary;
    const auto& trials = recorder_.trials();
    out["trials"] = trials.size();
    nlohmann::json mae = nlohmann::json::array(), gain = nlohmann::json::array(),
                   phase = nlohmann::json::array(), rates = nlohmann::json::object();
    for (const TrialMetrics& m : trials) {
      mae.push_back(m.mae_rad_s);
      gain.push_back(m.vor_gain);
      phase.push_back(m.vor_phase_deg);
    }
    for (std::size_t g = 0; g < recorder_.groups().size(); ++g) {
      nlohmann::json r = nlohmann::json::array();
      for (const TrialMetrics& m : trials) r.push_back(m.rates_hz[g]);
      rates[recorder_.groups()[g].name] = r;
    }
    out["mae_per_trial"] = mae;
    out["vor_gain_per_trial"] = gain;
    out["vor_phase_deg_per_trial"] = phase;
    out["rates_hz_per_trial"] = rates;
    out["spike_raster_sha256"] = recorder_.RasterSha256();
    nlohmann::json weights = nlohmann::json::object();
    for (std::size_t i = 0; i < recorder_.weight_stat_names().size(); ++i) {
      nlohmann::json v = nlohmann::json::array();
      for (const auto& t : recorder_.weight_stats())
        v.push_back(i < t.size() ? nlohmann::json(t[i]) : nlohmann::json());
      weights[recorder_.weight_stat_names()[i]] = v;
    }
    out["weights_nS_per_trial"] = weights;
    figures_wanted_ = c_.draw_figures && !trials.empty();
  }

  /// The figures: the plot tool reads summary.json, cycles.csv, trials.csv and spikes.bin.
  void AfterSummary() override {
    if (ctx_.plot_tool.empty() || !figures_wanted_) return;
    transport::ChildSpec plot;
    plot.executable = "/usr/bin/python3";
    plot.args = {ctx_.plot_tool.string(), ctx_.out_dir.string()};
    plot.stdout_file = ctx_.out_dir / "plot.log";
    plot.stderr_file = ctx_.out_dir / "plot.err.log";
    plot.kill_with_parent = true;
    try {
      transport::ChildProcess p(plot);
      const auto st = p.WaitFor(std::chrono::minutes(5));
      if (!st || !st->ok())
        ctx_.progress << "figures: plot tool failed (" << (st ? st->Describe() : "timed out")
                      << "), see " << (ctx_.out_dir / "plot.err.log").string() << "\n";
      else
        ctx_.progress << "figures: " << (ctx_.out_dir / "figures").string() << "\n";
    } catch (const std::exception& e) {
      ctx_.progress << "figures: cannot run the plot tool: " << e.what() << "\n";
    }
  }

  std::vector<uint8_t> SaveState() const override {
    state::StateWriter w;
    recorder_.SaveState(w);
    return w.Take();
  }
  void LoadState(std::span<const uint8_t> bytes) override {
    state::StateReader r(bytes, "r-VOR observer state");
    recorder_.LoadState(r);
    r.ExpectEnd();
  }

 private:
  void Resolve(const msg::JointState& joints, const msg::BrainOutput& brain) {
    head_ = FindJoint(joints, c_.head_joint);
    eye_ = FindJoint(joints, c_.eye_joint);
    r_ag_ = FindReadout(brain, c_.agonist_readout);
    r_an_ = FindReadout(brain, c_.antagonist_readout);
    if (head_ < 0 || eye_ < 0)
      throw std::runtime_error("the body's joint state has no joint '" +
                               (head_ < 0 ? c_.head_joint : c_.eye_joint) +
                               "' (signals.head_joint / signals.eye_joint)");
    if (r_ag_ < 0 || r_an_ < 0)
      throw std::runtime_error("the brain's output has no read-out '" +
                               (r_ag_ < 0 ? c_.agonist_readout : c_.antagonist_readout) +
                               "' (signals.agonist_readout / signals.antagonist_readout)");
  }

  RunContext& ctx_;
  const ExperimentConfig& c_;
  BrainLink* brain_;
  BodyLink* body_;
  mutable RunRecorder recorder_;
  const tf::CfParams gaze_error_params_;  // docs/model.md §6.3 defaults, for the recorded e only
  int head_{-1}, eye_{-1}, r_ag_{-1}, r_an_{-1};
  bool figures_wanted_{false};
  Clock::time_point last_progress_{};  // the last progress line (trial end or within a trial)
};

}  // namespace

std::unique_ptr<RunObserver> MakeRvorObserver(RunContext& ctx, bool resume) {
  return std::make_unique<RvorObserver>(ctx, resume);
}

}  // namespace vorloop::orchestrator
