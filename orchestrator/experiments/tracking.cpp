// A second experiment, to keep the loop honest: one joint follows the velocity commands that its
// transfer functions produce (e.g. head_twist's sine), no brain and no learning. Per trial it
// reports the RMS of v_k − cmd_{k−1} (the joint's velocity at the end of window k against the
// command that acted during window k) and the largest |v| (tracking.csv, summary.json).
#include <cmath>
#include <fstream>
#include <limits>

#include "orchestrator/experiments/experiments.h"
#include "orchestrator/roles.h"

namespace vorloop::orchestrator {

namespace {

using BodyLink = TypedLink<msg::JointCommands, msg::JointState>;

class TrackingObserver final : public RunObserver {
 public:
  TrackingObserver(RunContext& ctx, bool resume)
      : ctx_(ctx), body_(dynamic_cast<BodyLink*>(ctx.links.FindRole("body"))) {
    if (body_ == nullptr)
      throw std::runtime_error("experiment kind tracking needs a participant with role body");
    const auto mode = resume ? std::ios::out | std::ios::app : std::ios::out | std::ios::trunc;
    csv_.open(ctx.out_dir / "tracking.csv", mode);
    if (!csv_) throw std::runtime_error((ctx.out_dir / "tracking.csv").string() + ": cannot open");
    csv_.precision(std::numeric_limits<double>::max_digits10);
    if (!resume) csv_ << "trial,rms_error_rad_s,max_abs_velocity_rad_s\n";
  }

  const char* name() const override { return "tracking"; }

  void AfterWindow(uint64_t) override {
    const msg::JointState& s = body_->output();
    if (joint_ < 0) {
      for (std::size_t j = 0; j < s.joints().size(); ++j)
        if (s.joints()[j].joint() == ctx_.config.tracking_joint) joint_ = static_cast<int>(j);
      if (joint_ < 0)
        throw std::runtime_error("the body's joint state has no joint '" +
                                 ctx_.config.tracking_joint + "' (signals.tracking_joint)");
    }
    const double v = s.joints()[joint_].velocity();
    sq_sum_ += (v - last_command_) * (v - last_command_);
    max_abs_ = std::max(max_abs_, std::abs(v));
    ++n_;
    last_command_ = 0.0;  // no command: the servo holds position, i.e. velocity 0
    for (const msg::JointCommand& c : body_->input().commands())
      if (c.joint() == ctx_.config.tracking_joint && c.mode() == msg::JOINT_VELOCITY)
        last_command_ = c.value();
  }

  void AfterTrial(int trial) override {
    const double rms = n_ > 0 ? std::sqrt(sq_sum_ / static_cast<double>(n_)) : 0.0;
    rms_.push_back(rms);
    max_.push_back(max_abs_);
    csv_ << trial << ',' << rms << ',' << max_abs_ << '\n';
    csv_.flush();
    if (ctx_.show_progress)
      ctx_.progress << "trial " << trial << "/" << ctx_.config.trials << "  tracking RMS error "
                    << rms << " rad/s  max |v| " << max_abs_ << " rad/s\n"
                    << std::flush;
    sq_sum_ = max_abs_ = 0.0;
    n_ = 0;
  }

  void AtRunEnd(const RunEnd&, nlohmann::json* summary) override {
    csv_.flush();
    (*summary)["trials"] = rms_.size();
    (*summary)["tracking_joint"] = ctx_.config.tracking_joint;
    (*summary)["tracking_rms_error_rad_s_per_trial"] = rms_;
    (*summary)["tracking_max_abs_velocity_rad_s_per_trial"] = max_;
  }

  std::vector<uint8_t> SaveState() const override {
    state::StateWriter w;
    w.Begin("tracking", 1);
    w.Put("sums", std::array<double, 3>{sq_sum_, max_abs_, last_command_});
    w.Put("n", n_);
    w.PutVec("rms", rms_);
    w.PutVec("max", max_);
    w.Put("csv_bytes",
          static_cast<uint64_t>(std::filesystem::file_size(ctx_.out_dir / "tracking.csv")));
    return w.Take();
  }
  void LoadState(std::span<const uint8_t> bytes) override {
    state::StateReader r(bytes, "tracking observer state");
    r.Begin("tracking", 1);
    const auto sums = r.Get<std::array<double, 3>>("sums");
    sq_sum_ = sums[0];
    max_abs_ = sums[1];
    last_command_ = sums[2];
    r.Get("n", &n_);
    r.GetVecResize("rms", &rms_, 10'000'000);
    r.GetVecResize("max", &max_, 10'000'000);
    const auto csv_bytes = r.Get<uint64_t>("csv_bytes");
    r.ExpectEnd();
    csv_.close();
    std::filesystem::resize_file(ctx_.out_dir / "tracking.csv", csv_bytes);
    csv_.open(ctx_.out_dir / "tracking.csv", std::ios::out | std::ios::app);
  }

 private:
  RunContext& ctx_;
  BodyLink* body_;
  std::ofstream csv_;
  int joint_{-1};
  double sq_sum_{0}, max_abs_{0}, last_command_{0};
  int64_t n_{0};
  std::vector<double> rms_, max_;
};

}  // namespace

std::unique_ptr<RunObserver> MakeTrackingObserver(RunContext& ctx, bool resume) {
  return std::make_unique<TrackingObserver>(ctx, resume);
}

}  // namespace vorloop::orchestrator
