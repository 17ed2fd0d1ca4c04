#include "brain_server/offline.h"

#include <algorithm>
#include <array>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>

#include "brain_server/network.h"
#include "brain_server/network_spec.h"
#include "common/checked_io.h"
#include "common/config.h"

#include "transfer_functions/vor_tfs.h"

namespace vorloop::brain {

namespace {

std::vector<std::string> SplitCsv(const std::string& line) {
  std::vector<std::string> out;
  std::string cur;
  for (char c : line) {
    if (c == ',') {
      out.push_back(cur);
      cur.clear();
    } else if (c != '\r') {
      cur.push_back(c);
    }
  }
  out.push_back(cur);
  for (std::string& s : out) {
    const auto b = s.find_first_not_of(" \t");
    const auto e = s.find_last_not_of(" \t");
    s = b == std::string::npos ? std::string() : s.substr(b, e - b + 1);
  }
  return out;
}

// Opens an input CSV: a directory or an unreadable file is named as such (issue 11, defect 9).
std::ifstream OpenCsv(const std::filesystem::path& file, const char* what) {
  if (std::filesystem::is_directory(file))
    throw InputError(file.string() + ": is a directory; expected a " + what + " CSV file");
  std::ifstream in(file);
  if (!in) throw InputError(file.string() + ": cannot open " + what + " CSV");
  return in;
}

// A header line without the UTF-8 byte order mark that some spreadsheet programs write.
std::string WithoutBom(std::string line) {
  if (line.rfind("\xEF\xBB\xBF", 0) == 0) line.erase(0, 3);
  return line;
}

double ParseNumber(const std::string& text, const std::string& where, const std::string& field) {
  size_t used = 0;
  double v = 0.0;
  try {
    v = std::stod(text, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used == 0 || used != text.size() || !std::isfinite(v)) {
    throw InputError(where + ": field '" + field + "': value '" + text +
                     "' is not a finite number");
  }
  return v;
}

}  // namespace

RatesTable ReadRatesCsv(const std::filesystem::path& file, const Network& net) {
  std::ifstream in = OpenCsv(file, "rates");
  std::map<std::string, size_t> channel_of;
  size_t n_channels = 0;
  for (int d = 0; d < net.num_poisson(); ++d) {
    for (size_t i = 0; i < net.poisson(d).rate_Hz.size(); ++i) {
      channel_of[net.poisson(d).spec.name + "_" + std::to_string(i)] = n_channels++;
    }
  }
  std::string line;
  if (!std::getline(in, line))
    throw InputError(file.string() + ":1: empty rates CSV (need a header)");
  const std::vector<std::string> header = SplitCsv(WithoutBom(line));
  std::vector<size_t> column_channel;
  std::map<std::string, size_t> column_of;
  for (const std::string& h : header) {
    const auto [first, fresh] = column_of.emplace(h, column_channel.size() + 1);
    if (!fresh) {
      throw InputError(file.string() + ":1: column '" + h + "' is given twice (columns " +
                       std::to_string(first->second) + " and " +
                       std::to_string(column_channel.size() + 1) + ")");
    }
    auto it = channel_of.find(h);
    if (it == channel_of.end()) {
      std::string hint =
          net.num_poisson() > 0 ? net.poisson(0).spec.name + "_0" : std::string("none");
      throw InputError(file.string() + ":1: column '" + h +
                       "' is not a device channel (expected names like '" + hint + "')");
    }
    column_channel.push_back(it->second);
  }
  RatesTable table;
  int line_no = 1;
  while (std::getline(in, line)) {
    ++line_no;
    if (line.empty() || line == "\r") continue;
    const std::vector<std::string> f = SplitCsv(line);
    const std::string where = file.string() + ":" + std::to_string(line_no);
    if (f.size() != header.size()) {
      throw InputError(where + ": " + std::to_string(f.size()) + " fields, expected " +
                       std::to_string(header.size()));
    }
    std::vector<double> row(n_channels, 0.0);
    for (size_t c = 0; c < f.size(); ++c) {
      const double r = ParseNumber(f[c], where, header[c]);
      if (r < 0.0 || r > 1e6) {
        throw InputError(where + ": field '" + header[c] + "': rate " + f[c] +
                         " Hz is not in [0, 1e6]");
      }
      row[column_channel[c]] = r;
    }
    table.rows.push_back(std::move(row));
  }
  return table;
}

std::vector<Injected> ReadSpikesCsv(const std::filesystem::path& file, const Network& net) {
  std::ifstream in = OpenCsv(file, "spikes");
  std::string line;
  if (!std::getline(in, line) ||
      SplitCsv(WithoutBom(line)) != std::vector<std::string>{"time_ms", "population", "index"}) {
    throw InputError(file.string() + ":1: header must be 'time_ms,population,index'");
  }
  const double h = net.spec().h_ms;
  std::vector<Injected> out;
  int line_no = 1;
  while (std::getline(in, line)) {
    ++line_no;
    if (line.empty() || line == "\r") continue;
    const std::string where = file.string() + ":" + std::to_string(line_no);
    const std::vector<std::string> f = SplitCsv(line);
    if (f.size() != 3) throw InputError(where + ": expected 3 fields time_ms,population,index");
    const double t_ms = ParseNumber(f[0], where, "time_ms");
    const double ticks = t_ms / h;
    const auto tick = static_cast<int64_t>(std::llround(ticks));
    if (std::fabs(ticks - static_cast<double>(tick)) > 1e-6 || ticks > 1e15) {
      throw InputError(where + ": field 'time_ms': value " + f[0] +
                       " is not a multiple of h = " + std::to_string(h) + " ms");
    }
    if (tick < 1) {
      // A parrot emits at the end of a step: the first spike time of a run is h, not 0.
      throw InputError(where + ": field 'time_ms': value " + f[0] +
                       " is before the end of the first step; the earliest spike time is h = " +
                       std::to_string(h) + " ms");
    }
    const int pop = net.spec().FindPopulation(f[1]);
    if (pop < 0)
      throw InputError(where + ": field 'population': unknown population '" + f[1] + "'");
    if (net.population(pop).model() != NeuronModel::kParrot) {
      throw InputError(where + ": field 'population': '" + f[1] +
                       "' is not a parrot population (spikes can be injected into parrots only)");
    }
    const double idx = ParseNumber(f[2], where, "index");
    if (idx < 0 || idx >= net.population(pop).size() || idx != std::floor(idx)) {
      throw InputError(where + ": field 'index': value " + f[2] + " is not in [0, " +
                       std::to_string(net.population(pop).size() - 1) + "]");
    }
    out.push_back(Injected{tick, pop, static_cast<int>(idx), line_no});
  }
  std::stable_sort(out.begin(), out.end(),
                   [](const Injected& a, const Injected& b) { return a.tick < b.tick; });
  if (in.bad()) throw InputError(file.string() + ": read error");
  return out;
}

namespace {

/// Records V of selected neurons after every step into a preallocated per-window buffer.
class VmRecorder : public StepObserver {
 public:
  struct Target {
    int pop;
    int index;
  };
  VmRecorder(const Network& net, std::vector<Target> targets)
      : net_(net), targets_(std::move(targets)) {
    values_.resize(targets_.size() * static_cast<size_t>(net.spec().steps_per_window));
  }
  void OnStep(int64_t step) override {
    const size_t s = static_cast<size_t>(step % net_.spec().steps_per_window);
    for (size_t t = 0; t < targets_.size(); ++t) {
      values_[s * targets_.size() + t] =
          net_.population(targets_[t].pop).v_mV()[static_cast<size_t>(targets_[t].index)];
    }
  }
  void Flush(std::FILE* f, int64_t first_step) const {
    const double h = net_.spec().h_ms;
    for (int s = 0; s < net_.spec().steps_per_window; ++s) {
      for (size_t t = 0; t < targets_.size(); ++t) {
        std::fprintf(f, "%.1f,%s,%d,%.9g\n", static_cast<double>(first_step + s + 1) * h,
                     net_.population(targets_[t].pop).name().c_str(), targets_[t].index,
                     values_[static_cast<size_t>(s) * targets_.size() + t]);
      }
    }
  }

 private:
  const Network& net_;
  std::vector<Target> targets_;
  std::vector<double> values_;
};

std::vector<VmRecorder::Target> ParseRecordV(const std::string& text, const Network& net) {
  std::vector<VmRecorder::Target> out;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    const auto colon = item.find(':');
    if (colon == std::string::npos) throw InputError("--record-v: '" + item + "' is not POP:INDEX");
    const std::string pop_name = item.substr(0, colon);
    const int pop = net.spec().FindPopulation(pop_name);
    if (pop < 0) throw InputError("--record-v: unknown population '" + pop_name + "'");
    if (!IsLif(net.population(pop).model())) {
      throw InputError("--record-v: population '" + pop_name +
                       "' is a parrot (no membrane potential)");
    }
    char* end = nullptr;
    const std::string idx_text = item.substr(colon + 1);
    const long idx = std::strtol(idx_text.c_str(), &end, 10);
    if (idx_text.empty() || *end != '\0' || idx < 0 || idx >= net.population(pop).size()) {
      throw InputError("--record-v: index '" + idx_text + "' of '" + pop_name + "' is not in [0, " +
                       std::to_string(net.population(pop).size() - 1) + "]");
    }
    out.push_back({pop, static_cast<int>(idx)});
  }
  return out;
}

// An output file. Every write is checked (issue 11): Check() after a batch of writes (a failed
// fwrite/fprintf sets the stream's error flag), Close() at the end (flush and close can fail too).
class File {
 public:
  File(const std::filesystem::path& p, const char* mode)
      : path_(p), f_(std::fopen(p.c_str(), mode)) {
    if (!f_) ThrowWriteError(p, "open for writing", errno);
  }
  ~File() {
    if (f_) std::fclose(f_);  // only on an exception: the error is already on its way
  }
  File(const File&) = delete;
  File& operator=(const File&) = delete;
  std::FILE* get() const { return f_; }
  void Check() const {
    if (std::ferror(f_)) ThrowWriteError(path_, "write", errno);
  }
  void Close() {
    std::FILE* f = f_;
    f_ = nullptr;
    CloseChecked(f, path_);
  }

 private:
  std::filesystem::path path_;
  std::FILE* f_;
};

template <typename T>
void WriteLe(std::FILE* f, T v) {
  static_assert(std::endian::native == std::endian::little,
                "spikes.bin writer assumes little-endian");
  std::fwrite(&v, sizeof(T), 1, f);
}

void WriteWeights(const std::filesystem::path& file, const Network& net, int j) {
  File f(file, "wb");
  const Projection& pr = net.projection(j);
  const std::span<const double> w = net.weights(j);
  std::fwrite("VLWEIGH1", 1, 8, f.get());
  WriteLe<uint64_t>(f.get(), w.size());
  for (size_t pre = 0; pre + 1 < pr.row_begin.size(); ++pre) {
    for (int32_t e = pr.row_begin[pre]; e < pr.row_begin[pre + 1]; ++e) {
      WriteLe<uint32_t>(f.get(), static_cast<uint32_t>(pre));
      WriteLe<uint32_t>(f.get(), static_cast<uint32_t>(pr.post[static_cast<size_t>(e)]));
      WriteLe<double>(f.get(), w[static_cast<size_t>(e)]);
    }
  }
  f.Close();
}

}  // namespace

bool OpenLoopVorRates(int64_t w, double window_ms, std::span<double> mf_hz,
                      std::span<double> cf_hz) {
  if (mf_hz.size() != tf::kNumMf || cf_hz.size() != tf::kNumCf) return false;
  std::fill(mf_hz.begin(), mf_hz.end(), 0.0);
  std::fill(cf_hz.begin(), cf_hz.end(), 0.0);
  if (w == 0) return true;
  const double t_state_s = (static_cast<double>(w - 1) * window_ms + 9.0) * 1e-3;
  const double p_h = -0.8 * std::sin(2.0 * M_PI * t_state_s);
  const double v_h = -0.8 * 2.0 * M_PI * std::cos(2.0 * M_PI * t_state_s);
  tf::MfRates(p_h, v_h, tf::MfParams{}, std::span<double, tf::kNumMf>(mf_hz.data(), tf::kNumMf));
  tf::CfRates(p_h, 0.0, v_h, 0.0, tf::CfParams{},
              std::span<double, tf::kNumCf>(cf_hz.data(), tf::kNumCf));
  return true;
}

const char* OfflineUsage() {
  return "usage: brain_server --offline --config FILE --out DIR [--seed N] [--duration-s S]\n"
         "                    [--rates RATES.csv] [--spikes SPIKES.csv] [--drive open-loop-vor]\n"
         "                    [--record-v POP:INDEX,...] [--no-spikes-csv] [--quiet]\n";
}

std::string ParseOfflineArgs(const std::vector<std::string>& args, OfflineOptions* o) {
  bool offline = false;
  for (size_t i = 0; i < args.size(); ++i) {
    const std::string& a = args[i];
    auto value = [&](std::string* v) -> bool {
      if (i + 1 >= args.size()) return false;
      *v = args[++i];
      return true;
    };
    std::string v;
    if (a == "--offline") {
      offline = true;
    } else if (a == "--quiet") {
      o->progress = false;
    } else if (a == "--no-spikes-csv") {
      o->write_spikes_csv = false;
    } else if (a == "--config" || a == "--out" || a == "--seed" || a == "--duration-s" ||
               a == "--rates" || a == "--spikes" || a == "--drive" || a == "--record-v") {
      if (!value(&v)) return "option " + a + " needs a value";
      if (a == "--config") {
        o->config = v;
      } else if (a == "--out") {
        o->out_dir = v;
      } else if (a == "--rates") {
        o->rates_csv = v;
      } else if (a == "--spikes") {
        o->spikes_csv = v;
      } else if (a == "--record-v") {
        o->record_v = v;
      } else if (a == "--drive") {
        if (v != "open-loop-vor") return "--drive: value '" + v + "' is not one of: open-loop-vor";
        o->drive = v;
      } else if (a == "--seed") {
        char* end = nullptr;
        const unsigned long long s = std::strtoull(v.c_str(), &end, 10);
        if (v.empty() || *end != '\0' || v[0] == '-')
          return "--seed: value '" + v + "' is not a non-negative integer";
        o->seed = s;
      } else {
        char* end = nullptr;
        const double d = std::strtod(v.c_str(), &end);
        if (v.empty() || *end != '\0' || !(d > 0.0) || d > 1e6) {
          return "--duration-s: value '" + v + "' is not a number in (0, 1e6]";
        }
        o->duration_s = d;
      }
    } else {
      return "unknown option '" + a + "'";
    }
  }
  if (!offline) return "only --offline mode is implemented in this build";
  if (o->config.empty()) return "--config FILE is required";
  if (o->out_dir.empty()) return "--out DIR is required";
  if (!o->drive.empty() && !o->rates_csv.empty()) return "--drive and --rates are exclusive";
  return "";
}

int RunOffline(const OfflineOptions& opt, std::ostream& out, std::ostream& err) {
  try {
    NetworkSpec spec = LoadNetworkSpec(opt.config);
    if (opt.seed) spec.seed = *opt.seed;
    Network net(spec);
    net.SetThreads(spec.threads);
    const double window_ms = spec.h_ms * spec.steps_per_window;

    RatesTable rates;
    if (!opt.rates_csv.empty()) rates = ReadRatesCsv(opt.rates_csv, net);
    std::vector<Injected> injected;
    if (!opt.spikes_csv.empty()) injected = ReadSpikesCsv(opt.spikes_csv, net);
    const std::vector<VmRecorder::Target> vm_targets = ParseRecordV(opt.record_v, net);

    int mf_dev = -1;
    int cf_dev = -1;
    if (!opt.drive.empty()) {
      mf_dev = net.FindPoisson("mf");
      cf_dev = net.FindPoisson("cf");
      // The scaled networks (cerebellum_x*.yaml) have f times as many sources: channel m of the
      // transfer function drives sources [m f, (m + 1) f).
      const size_t n_mf = mf_dev < 0 ? 0 : net.poisson(mf_dev).rate_Hz.size();
      const size_t n_cf = cf_dev < 0 ? 0 : net.poisson(cf_dev).rate_Hz.size();
      if (mf_dev < 0 || cf_dev < 0 || n_mf == 0 || n_mf % tf::kNumMf != 0 || n_cf == 0 ||
          n_cf % tf::kNumCf != 0 || n_mf / tf::kNumMf != n_cf / tf::kNumCf) {
        throw InputError(opt.config.string() +
                         ": --drive open-loop-vor needs Poisson devices 'mf' (100 f sources) and "
                         "'cf' (200 f sources) for one integer f >= 1; found " +
                         std::to_string(n_mf) + " and " + std::to_string(n_cf));
      }
    }

    // Per-window rates of the drive for all sources (allocated once, before the window loop).
    std::vector<double> mf_all(mf_dev < 0 ? 0 : net.poisson(mf_dev).rate_Hz.size());
    std::vector<double> cf_all(cf_dev < 0 ? 0 : net.poisson(cf_dev).rate_Hz.size());
    int64_t n_windows = 0;
    if (opt.duration_s) {
      n_windows = static_cast<int64_t>(std::llround(*opt.duration_s * 1000.0 / window_ms));
    } else if (!rates.rows.empty()) {
      n_windows = static_cast<int64_t>(rates.rows.size());
    } else if (!opt.drive.empty()) {
      n_windows = static_cast<int64_t>(std::llround(60000.0 / window_ms));
    } else if (!injected.empty()) {
      n_windows = (injected.back().tick + spec.steps_per_window - 1) / spec.steps_per_window + 1;
    } else {
      throw InputError("nothing to simulate: give --duration-s, --rates, --spikes or --drive");
    }
    if (n_windows < 1) throw InputError("--duration-s is shorter than one window");
    if (!injected.empty() && injected.back().tick > n_windows * spec.steps_per_window) {
      const Injected& late = injected.back();
      throw InputError(opt.spikes_csv.string() + ":" + std::to_string(late.line) +
                       ": field 'time_ms': spike at " +
                       std::to_string(static_cast<double>(late.tick) * spec.h_ms) +
                       " ms is after the end of the run (" +
                       std::to_string(static_cast<double>(n_windows) * window_ms) +
                       " ms); lengthen --duration-s or drop the spike");
    }

    PrintNetworkSummary(net, out);
    out.flush();

    std::filesystem::create_directories(opt.out_dir);
    File spikes_bin(opt.out_dir / "spikes.bin", "wb");
    std::unique_ptr<File> spikes_csv;
    if (opt.write_spikes_csv) {
      spikes_csv = std::make_unique<File>(opt.out_dir / "spikes.csv", "w");
      std::fprintf(spikes_csv->get(), "time_ms,population,index\n");
    }
    File rates_csv(opt.out_dir / "rates.csv", "w");
    std::unique_ptr<File> vm_csv;
    std::unique_ptr<VmRecorder> vm;
    if (!vm_targets.empty()) {
      vm_csv = std::make_unique<File>(opt.out_dir / "vm.csv", "w");
      std::fprintf(vm_csv->get(), "time_ms,population,index,v_mV\n");
      vm = std::make_unique<VmRecorder>(net, vm_targets);
    }

    std::fwrite("VLSPIKE1", 1, 8, spikes_bin.get());
    WriteLe<double>(spikes_bin.get(), spec.h_ms);
    WriteLe<uint32_t>(spikes_bin.get(), static_cast<uint32_t>(net.num_populations()));
    for (int p = 0; p < net.num_populations(); ++p) {
      const std::string& name = net.population(p).name();
      WriteLe<uint32_t>(spikes_bin.get(), static_cast<uint32_t>(name.size()));
      std::fwrite(name.data(), 1, name.size(), spikes_bin.get());
      WriteLe<uint32_t>(spikes_bin.get(), static_cast<uint32_t>(net.population(p).size()));
    }
    std::fprintf(rates_csv.get(), "window,t_ms");
    for (int p = 0; p < net.num_populations(); ++p) {
      std::fprintf(rates_csv.get(), ",%s_Hz", net.population(p).name().c_str());
    }
    for (size_t r = 0; r < spec.readouts.size(); ++r)
      std::fprintf(rates_csv.get(), ",%s", spec.readouts[r].name.c_str());
    std::fprintf(rates_csv.get(), "\n");

    const int64_t windows_per_s = std::max<int64_t>(1, std::llround(1000.0 / window_ms));
    std::vector<std::vector<int64_t>> per_second(static_cast<size_t>(net.num_populations()));
    std::vector<int64_t> window_count(static_cast<size_t>(net.num_populations()));
    std::vector<double> all_rates;
    size_t inj_next = 0;
    double engine_s = 0.0;
    const auto t_start = std::chrono::steady_clock::now();

    for (int64_t w = 0; w < n_windows; ++w) {
      // Inputs of window w.
      if (!rates.rows.empty()) {
        const auto& row =
            rates.rows[std::min<size_t>(static_cast<size_t>(w), rates.rows.size() - 1)];
        size_t c = 0;
        for (int d = 0; d < net.num_poisson(); ++d) {
          const size_t n = net.poisson(d).rate_Hz.size();
          net.SetPoissonRates(d, std::span<const double>(row.data() + c, n));
          c += n;
        }
      }
      if (!opt.drive.empty()) {
        std::array<double, 100> mf{};
        std::array<double, 200> cf{};
        OpenLoopVorRates(w, window_ms, mf, cf);
        const size_t f = mf_all.size() / mf.size();
        for (size_t i = 0; i < mf_all.size(); ++i) mf_all[i] = mf[i / f];
        for (size_t i = 0; i < cf_all.size(); ++i) cf_all[i] = cf[i / f];
        net.SetPoissonRates(mf_dev, mf_all);
        net.SetPoissonRates(cf_dev, cf_all);
      }
      const int64_t last_tick = net.current_step() + spec.steps_per_window;
      while (inj_next < injected.size() && injected[inj_next].tick <= last_tick) {
        const Injected& s = injected[inj_next++];
        if (!net.InjectSpike(s.pop, s.index, s.tick)) {
          throw InputError("injected spike at tick " + std::to_string(s.tick) +
                           " could not be queued");
        }
      }
      const int64_t first_step = net.current_step();
      const auto t0 = std::chrono::steady_clock::now();
      net.AdvanceWindow(vm.get());
      engine_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

      // Outputs of window w.
      std::fill(window_count.begin(), window_count.end(), 0);
      for (const SpikeRecord& s : net.window_spikes()) {
        window_count[s.pop] += s.multiplicity;  // rates count multiplicity (run_outputs.md)
        if (spikes_csv) {
          std::fprintf(spikes_csv->get(), "%.1f,%s,%u\n", s.tick * spec.h_ms,
                       net.population(s.pop).name().c_str(), s.index);
        }
      }
      std::fwrite(net.window_spikes().data(), sizeof(SpikeRecord), net.window_spikes().size(),
                  spikes_bin.get());
      std::fprintf(rates_csv.get(), "%lld,%.1f", static_cast<long long>(w), w * window_ms);
      const size_t second = static_cast<size_t>(w / windows_per_s);
      for (int p = 0; p < net.num_populations(); ++p) {
        std::fprintf(rates_csv.get(), ",%.6g",
                     window_count[p] / (net.population(p).size() * window_ms * 1e-3));
        auto& ps = per_second[static_cast<size_t>(p)];
        if (ps.size() <= second) ps.resize(second + 1, 0);
        ps[second] += window_count[p];
      }
      for (double r : net.readouts()) std::fprintf(rates_csv.get(), ",%.9g", r);
      std::fprintf(rates_csv.get(), "\n");
      if (vm) vm->Flush(vm_csv->get(), first_step);
      spikes_bin.Check();  // stop at the first lost record, not at the end
      rates_csv.Check();
      if (spikes_csv) spikes_csv->Check();
      if (vm_csv) vm_csv->Check();

      if (opt.progress && (w + 1) % windows_per_s == 0) {
        const double wall =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
        std::ostringstream line;
        line << "brain: t = " << (w + 1) * window_ms / 1000.0 << " s, wall " << wall << " s, rates";
        for (int p = 0; p < net.num_populations(); ++p) {
          line << " " << net.population(p).name() << "="
               << per_second[static_cast<size_t>(p)][second] /
                      static_cast<double>(net.population(p).size());
        }
        err << line.str() << "\n";
      }
    }
    const double wall_s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
    spikes_bin.Close();
    rates_csv.Close();
    if (spikes_csv) spikes_csv->Close();
    if (vm_csv) vm_csv->Close();

    for (int j = 0; j < net.num_projections(); ++j) {
      const Projection& pr = net.projection(j);
      if (pr.spec.plasticity == PlasticityKind::kNone) continue;
      std::string file =
          pr.spec.plasticity == PlasticityKind::kPfPc ? "weights_pfpc" : "weights_mfvn";
      int same_kind = 0;
      for (int i = 0; i < net.num_projections(); ++i) {
        same_kind += net.projection(i).spec.plasticity == pr.spec.plasticity;
      }
      if (same_kind > 1) file += "_" + pr.spec.name;
      WriteWeights(opt.out_dir / (file + ".bin"), net, j);
    }

    const double sim_s = static_cast<double>(n_windows) * window_ms * 1e-3;
    nlohmann::json summary;
    summary["config"] = opt.config.string();
    summary["seed"] = spec.seed;
    summary["h_ms"] = spec.h_ms;
    summary["windows"] = n_windows;
    summary["steps"] = net.current_step();
    summary["simulated_s"] = sim_s;
    summary["wall_s"] = wall_s;
    summary["engine_s"] = engine_s;
    summary["neurons"] = net.num_neurons();
    summary["synapses"] = net.num_synapses();
    summary["synaptic_events"] = net.synaptic_events();
    summary["synaptic_events_per_s"] = net.synaptic_events() / std::max(engine_s, 1e-9);
    summary["neuron_updates_per_s"] =
        static_cast<double>(net.num_neurons()) * net.current_step() / std::max(engine_s, 1e-9);
    for (int p = 0; p < net.num_populations(); ++p) {
      nlohmann::json pj;
      pj["size"] = net.population(p).size();
      pj["model"] = NeuronModelName(net.population(p).model());
      pj["spikes"] = net.spike_count(p);
      pj["mean_rate_Hz"] = net.spike_count(p) / (net.population(p).size() * sim_s);
      std::vector<double> per_s;
      for (int64_t c : per_second[static_cast<size_t>(p)])
        per_s.push_back(c / static_cast<double>(net.population(p).size()));
      pj["rate_Hz_per_second"] = per_s;
      summary["populations"][net.population(p).name()] = pj;
    }
    for (int j = 0; j < net.num_projections(); ++j) {
      summary["projections"][net.projection(j).spec.name] = net.projection(j).Count();
    }
    WriteFileChecked(opt.out_dir / "summary.json", summary.dump(2) + "\n");
    out << "brain: done, " << sim_s << " s simulated in " << wall_s << " s wall (engine "
        << engine_s << " s), " << net.synaptic_events() << " synaptic events\n";
    return 0;
  } catch (const ConfigError& e) {
    err << "error: " << e.what() << "\n";
    return 2;
  } catch (const InputError& e) {
    err << "error: " << e.what() << "\n";
    return 2;
  } catch (const std::invalid_argument& e) {
    err << "error: " << opt.config.string() << ": " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    err << "error: " << e.what() << "\n";
    return 3;
  }
}

}  // namespace vorloop::brain
