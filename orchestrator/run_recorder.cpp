#include "orchestrator/run_recorder.h"

#include <array>
#include <charconv>
#include <cstring>
#include <stdexcept>

#include "common/checked_io.h"

namespace vorloop::orchestrator {

namespace {
// The name a population's rates carry in trials.csv / summary.json (the IO parrots are the CFs).
std::string RateName(const std::string& population) {
  return population == "IO" ? "CF" : population;
}
std::string Lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}
// Populations that form the two micro-complexes (docs/model.md §2.1): first half agonist, second
// antagonist.
bool HasMicrocomplexes(const std::string& population) {
  return population == "PC" || population == "VN" || population == "IO";
}
// Appends `x` in the shortest form that reads back as the same double (std::to_chars): the files
// are compared bit for bit, and a window's line of ~300 numbers is formatted on the loop's thread
// between two barriers, where an ostream with 17 digits took ~110 us per window
// (docs/run_outputs.md).
void AppendNumber(std::string& line, double x) {
  char buf[32];  // the shortest form of any double needs at most 24 characters
  const std::to_chars_result r = std::to_chars(buf, buf + sizeof buf, x);
  line.append(buf, r.ptr);
}
void AppendNumber(std::string& line, uint64_t x) {
  char buf[24];
  const std::to_chars_result r = std::to_chars(buf, buf + sizeof buf, x);
  line.append(buf, r.ptr);
}
}  // namespace

RunRecorder::RunRecorder(const std::filesystem::path& dir, int windows_per_trial, double window_s,
                         double stimulus_hz, bool write_spikes, std::string mf_device,
                         std::string cf_device, bool resume)
    : dir_(dir),
      windows_per_trial_(windows_per_trial),
      window_s_(window_s),
      stimulus_hz_(stimulus_hz),
      write_spikes_(write_spikes),
      mf_name_(std::move(mf_device)),
      cf_name_(std::move(cf_device)) {
  std::filesystem::create_directories(dir_);
  if (!resume) OpenFiles(std::ios::out | std::ios::trunc);
  records_.reserve(1 << 16);
  line_.reserve(1 << 13);
}

void RunRecorder::OpenFiles(std::ios::openmode mode) {
  cycles_.open(dir_ / "cycles.csv", mode);
  trials_.open(dir_ / "trials.csv", mode);
  if (write_spikes_) spikes_.open(dir_ / "spikes.bin", mode | std::ios::binary);
  if (!cycles_ || !trials_ || (write_spikes_ && !spikes_))
    throw std::runtime_error(dir_.string() + ": cannot open the run files (cycles.csv, ...)");
}

void RunRecorder::SaveState(state::StateWriter& w) {
  Flush();
  w.Begin("run_recorder", 1);
  w.Put("begun", static_cast<uint8_t>(begun_));
  w.Put("steps_per_window", steps_per_window_);
  w.Put("devices", std::array<int, 2>{mf_device_, cf_device_});
  // Sizes on disk after the flush (an append-mode stream's tellp is not its file size).
  w.Put("cycles_bytes", static_cast<uint64_t>(std::filesystem::file_size(dir_ / "cycles.csv")));
  w.Put("trials_bytes", static_cast<uint64_t>(std::filesystem::file_size(dir_ / "trials.csv")));
  w.Put("spikes_bytes",
        static_cast<uint64_t>(write_spikes_ ? std::filesystem::file_size(dir_ / "spikes.bin") : 0));
  w.PutBytes("raster_sha256", raster_.SaveState());
  w.Put("n_stat_names", static_cast<uint64_t>(stat_names_.size()));
  for (const std::string& n : stat_names_) w.PutString("stat_name", n);
  w.Put("n_weight_stats", static_cast<uint64_t>(weight_stats_.size()));
  for (const auto& v : weight_stats_) w.PutVec("weight_stats", v);
  w.Put("n_pops", static_cast<uint64_t>(groups_of_pop_.size()));
  for (const auto& g : groups_of_pop_) w.PutVec("groups_of_pop", g);
  const auto& gs = groups();
  w.Put("n_groups", static_cast<uint64_t>(gs.size()));
  for (const RateGroup& g : gs) {
    w.PutString("group", g.name);
    w.Put("group_range", std::array<int32_t, 3>{g.population, g.begin, g.end});
  }
  if (acc_) acc_->SaveState(w);
}

void RunRecorder::LoadState(state::StateReader& r) {
  r.Begin("run_recorder", 1);
  begun_ = r.Get<uint8_t>("begun") != 0;
  r.Get("steps_per_window", &steps_per_window_);
  const auto devices = r.Get<std::array<int, 2>>("devices");
  mf_device_ = devices[0];
  cf_device_ = devices[1];
  const auto cycles_bytes = r.Get<uint64_t>("cycles_bytes");
  const auto trials_bytes = r.Get<uint64_t>("trials_bytes");
  const auto spikes_bytes = r.Get<uint64_t>("spikes_bytes");
  if (!raster_.LoadState(r.GetBytes("raster_sha256", 4096)))
    r.Fail("raster_sha256", "a SHA-256 state of this OpenSSL build", "another size");
  const auto read_count = [&](const char* f) {
    const auto n = r.Get<uint64_t>(f);
    if (n > 1'000'000) r.Fail(f, "at most 1000000", std::to_string(n));
    return n;
  };
  stat_names_.clear();
  for (uint64_t i = 0, n = read_count("n_stat_names"); i < n; ++i)
    stat_names_.push_back(r.GetString("stat_name"));
  weight_stats_.clear();
  for (uint64_t i = 0, n = read_count("n_weight_stats"); i < n; ++i) {
    std::vector<double> v;
    r.GetVecResize("weight_stats", &v, 1'000'000);
    weight_stats_.push_back(std::move(v));
  }
  groups_of_pop_.clear();
  for (uint64_t i = 0, n = read_count("n_pops"); i < n; ++i) {
    std::vector<int> g;
    r.GetVecResize("groups_of_pop", &g, 1'000'000);
    groups_of_pop_.push_back(std::move(g));
  }
  std::vector<RateGroup> groups;
  for (uint64_t i = 0, n = read_count("n_groups"); i < n; ++i) {
    RateGroup g;
    g.name = r.GetString("group");
    const auto range = r.Get<std::array<int32_t, 3>>("group_range");
    g.population = range[0];
    g.begin = range[1];
    g.end = range[2];
    groups.push_back(std::move(g));
  }
  counts_.assign(groups.size(), 0);
  if (begun_) {
    acc_ = std::make_unique<TrialAccumulator>(groups, windows_per_trial_, window_s_, stimulus_hz_);
    acc_->LoadState(r);
  }
  // Cut the files back to the checkpoint: windows after it are simulated again.
  const auto cut = [&](const char* file, uint64_t size) {
    const std::filesystem::path p = dir_ / file;
    std::error_code ec;
    const auto have = std::filesystem::file_size(p, ec);
    if (ec || have < size)
      throw std::runtime_error(
          p.string() + ": " +
          (ec ? "missing (" + ec.message() + ")" : "has " + std::to_string(have) + " bytes") +
          ", the checkpoint needs its first " + std::to_string(size) + " bytes");
    std::filesystem::resize_file(p, size);
  };
  cut("cycles.csv", cycles_bytes);
  cut("trials.csv", trials_bytes);
  if (write_spikes_) cut("spikes.bin", spikes_bytes);
  good_cycles_ = cycles_bytes;
  good_trials_ = trials_bytes;
  good_spikes_ = spikes_bytes;
  OpenFiles(std::ios::out | std::ios::app);
}

void RunRecorder::Begin(const msg::BrainOutput& first, const msg::BrainInput& rates) {
  std::vector<RateGroup> groups;
  groups_of_pop_.assign(first.populations().size(), {});
  for (const msg::PopulationSpikes& p : first.populations()) {
    const int size = static_cast<int>(p.size());
    groups_of_pop_[p.pop()].push_back(static_cast<int>(groups.size()));
    groups.push_back({RateName(p.population()), p.pop(), 0, size});
  }
  for (const msg::PopulationSpikes& p : first.populations()) {
    if (!HasMicrocomplexes(p.population()) || p.size() < 2) continue;
    const int half = static_cast<int>(p.size()) / 2;
    for (int h = 0; h < 2; ++h) {
      groups_of_pop_[p.pop()].push_back(static_cast<int>(groups.size()));
      groups.push_back({RateName(p.population()) + (h == 0 ? "_ag" : "_an"), p.pop(), h * half,
                        h == 0 ? half : static_cast<int>(p.size())});
    }
  }
  counts_.assign(groups.size(), 0);
  acc_ = std::make_unique<TrialAccumulator>(groups, windows_per_trial_, window_s_, stimulus_hz_);

  for (std::size_t d = 0; d < rates.devices().size(); ++d) {
    if (rates.devices()[d].device() == mf_name_) mf_device_ = static_cast<int>(d);
    if (rates.devices()[d].device() == cf_name_) cf_device_ = static_cast<int>(d);
  }
  // (Numbers are written in their shortest exact form, AppendNumber: the files are compared.)
  if (first.steps() == 0)
    throw std::runtime_error("BrainOutput of window 0 reports 0 brain steps per window");
  steps_per_window_ = static_cast<int>(first.steps());
  cycles_ << "window,t_s,p_h,v_h,p_e,v_e,cmd_head,cmd_eye,r_ag,r_an,e";
  for (int d : {mf_device_, cf_device_}) {
    if (d < 0) continue;
    const std::string prefix = d == mf_device_ ? "mf_" : "cf_";
    for (std::size_t i = 0; i < rates.devices()[d].rates_hz().size(); ++i)
      cycles_ << "," << prefix << i;
  }
  cycles_ << "\n";
  trials_ << "trial,mae,vor_gain,vor_phase_deg";
  for (const RateGroup& g : groups) trials_ << ",rate_" << Lower(g.name);
  // Weight statistics (if the brain reports them; the orchestrator asks in window 0 and at every
  // trial end), e.g. w_pfpc_ag_mean.
  stat_names_.assign(first.stat_names().begin(), first.stat_names().end());
  for (const std::string& n : stat_names_) trials_ << "," << n;
  trials_ << "\n";

  if (write_spikes_) {
    // spikes.bin header (docs/run_outputs.md): magic, h_ms, populations {name, size}.
    spikes_.write("VLSPIKE1", 8);
    const double h_ms = window_s_ * 1000.0 / steps_per_window_;
    spikes_.write(reinterpret_cast<const char*>(&h_ms), sizeof h_ms);
    const uint32_t n_pop = static_cast<uint32_t>(first.populations().size());
    spikes_.write(reinterpret_cast<const char*>(&n_pop), sizeof n_pop);
    for (const msg::PopulationSpikes& p : first.populations()) {
      const uint32_t len = static_cast<uint32_t>(p.population().size());
      const uint32_t size = p.size();
      spikes_.write(reinterpret_cast<const char*>(&len), sizeof len);
      spikes_.write(p.population().data(), len);
      spikes_.write(reinterpret_cast<const char*>(&size), sizeof size);
    }
  }
  begun_ = true;
}

bool RunRecorder::AddWindow(uint64_t window, const CycleSignals& s, const msg::BrainOutput& brain,
                            const msg::BrainInput& rates) {
  if (failed_)
    throw WriteError(dir_.string() + ": the run files were abandoned after a failed write");
  try {
    return WriteWindow(window, s, brain, rates);
  } catch (const WriteError&) {
    Abandon();
    throw;
  }
}

bool RunRecorder::WriteWindow(uint64_t window, const CycleSignals& s, const msg::BrainOutput& brain,
                              const msg::BrainInput& rates) {
  if (!begun_) Begin(brain, rates);
  records_.clear();
  std::fill(counts_.begin(), counts_.end(), 0);
  const uint32_t first_tick = static_cast<uint32_t>(window * steps_per_window_);
  const auto& groups = acc_->groups();
  for (const msg::PopulationSpikes& p : brain.populations()) {
    const auto& gs = groups_of_pop_[p.pop()];
    for (std::size_t j = 0; j < p.index().size(); ++j) {
      const uint32_t idx = p.index()[j];
      // Spike time = (window·steps + tick + 1)·h: the end of the step it was emitted in.
      records_.push_back({first_tick + p.tick()[j] + 1, idx, p.pop(), p.multiplicity()[j]});
      // A parrot's multiplicity-n event is n spikes for its rate (as the brain counts them).
      for (int g : gs)
        if (static_cast<int32_t>(idx) >= groups[g].begin &&
            static_cast<int32_t>(idx) < groups[g].end)
          counts_[g] += p.multiplicity()[j];
    }
  }
  raster_.Update(records_.data(), records_.size() * sizeof(Record));
  if (write_spikes_)
    spikes_.write(reinterpret_cast<const char*>(records_.data()),
                  static_cast<std::streamsize>(records_.size() * sizeof(Record)));

  line_.clear();
  AppendNumber(line_, window);
  for (double x : {s.t_s, s.p_h, s.v_h, s.p_e, s.v_e, s.cmd_head, s.cmd_eye, s.r_ag, s.r_an, s.e}) {
    line_ += ',';
    AppendNumber(line_, x);
  }
  for (int d : {mf_device_, cf_device_}) {
    if (d < 0 || d >= static_cast<int>(rates.devices().size())) continue;
    for (double r : rates.devices()[d].rates_hz()) {
      line_ += ',';
      AppendNumber(line_, r);
    }
  }
  line_ += '\n';
  cycles_.write(line_.data(), static_cast<std::streamsize>(line_.size()));
  // A failed stream only sets a flag: checking it every window costs nothing and stops the run at
  // the first lost byte rather than at the trial end.
  CheckStream(cycles_, dir_ / "cycles.csv");
  if (write_spikes_) CheckStream(spikes_, dir_ / "spikes.bin");

  if (!acc_->AddWindow(static_cast<int64_t>(window), s.v_h, s.v_e, counts_)) return false;
  const TrialMetrics& m = acc_->last();
  line_.clear();
  AppendNumber(line_, static_cast<uint64_t>(m.trial));
  for (double x : {m.mae_rad_s, m.vor_gain, m.vor_phase_deg}) {
    line_ += ',';
    AppendNumber(line_, x);
  }
  for (double r : m.rates_hz) {
    line_ += ',';
    AppendNumber(line_, r);
  }
  // The brain reports the statistics of the trial's last window iff it was asked to; a missing
  // report leaves the columns empty rather than misaligned.
  const bool have_stats =
      brain.stat_names().size() == stat_names_.size() &&
      std::equal(stat_names_.begin(), stat_names_.end(), brain.stat_names().begin());
  std::vector<double> stats;
  for (std::size_t i = 0; i < stat_names_.size(); ++i) {
    line_ += ',';
    if (have_stats) {
      AppendNumber(line_, brain.stat_values()[i]);
      stats.push_back(brain.stat_values()[i]);
    }
  }
  weight_stats_.push_back(std::move(stats));
  line_ += '\n';
  trials_.write(line_.data(), static_cast<std::streamsize>(line_.size()));
  FlushFiles();
  return true;
}

const std::vector<TrialMetrics>& RunRecorder::trials() const {
  static const std::vector<TrialMetrics> kNone;
  return acc_ ? acc_->trials() : kNone;
}

const std::vector<RateGroup>& RunRecorder::groups() const {
  static const std::vector<RateGroup> kNone;
  return acc_ ? acc_->groups() : kNone;
}

std::string RunRecorder::RasterSha256() {
  if (raster_hex_.empty()) raster_hex_ = raster_.HexDigest();
  return raster_hex_;
}

void RunRecorder::Flush() {
  if (failed_) return;  // the write error was reported when it happened
  try {
    FlushFiles();
  } catch (const WriteError&) {
    Abandon();
    throw;
  }
}

void RunRecorder::FlushFiles() {
  FlushChecked(cycles_, dir_ / "cycles.csv");
  FlushChecked(trials_, dir_ / "trials.csv");
  if (write_spikes_) FlushChecked(spikes_, dir_ / "spikes.bin");
  // What is on disk now is complete (whole trials): the sizes to cut back to after a failure.
  good_cycles_ = std::filesystem::file_size(dir_ / "cycles.csv");
  good_trials_ = std::filesystem::file_size(dir_ / "trials.csv");
  if (write_spikes_) good_spikes_ = std::filesystem::file_size(dir_ / "spikes.bin");
}

void RunRecorder::Abandon() noexcept {
  failed_ = true;
  // Closing flushes what is buffered, which fails again on a full disk; the cut below removes it.
  cycles_.close();
  trials_.close();
  spikes_.close();
  std::error_code ec;
  std::filesystem::resize_file(dir_ / "cycles.csv", good_cycles_, ec);
  std::filesystem::resize_file(dir_ / "trials.csv", good_trials_, ec);
  if (write_spikes_) std::filesystem::resize_file(dir_ / "spikes.bin", good_spikes_, ec);
}

}  // namespace vorloop::orchestrator
