#include "orchestrator/replay.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <thread>

#include <nlohmann/json.hpp>

#include "common/config.h"
#include "common/mcap/mcap.h"
#include "common/sha256.h"
#include "orchestrator/closed_loop.h"
#include "orchestrator/control.h"
#include "orchestrator/participants.h"
#include "orchestrator/recording/recorder.h"
#include "orchestrator/roles.h"
#include "orchestrator/tf_chain.h"
#include "ros2/ros2_msgs.h"

namespace vorloop::orchestrator {

namespace fs = std::filesystem;
using recording::InputTopic;
using recording::OutputTopic;

const std::vector<uint8_t>* RecordedRun::Find(const std::string& topic, uint64_t window) const {
  const auto t = topics.find(topic);
  if (t == topics.end() || window < first_window || window - first_window >= t->second.size())
    return nullptr;
  const auto& v = t->second[window - first_window];
  return v.empty() ? nullptr : &v;
}

RecordedRun LoadRecordedRun(const fs::path& file) {
  RecordedRun run;
  run.file = file;
  const mcap::Reader r(file);
  if (r.truncated())
    throw std::runtime_error(file.string() + ": cut off at byte " + std::to_string(r.stopped_at()) +
                             " (no footer): run `orchestrator recover` on it first");
  for (const mcap::Metadata& m : r.ReadMetadata())
    if (m.name == "provenance") run.provenance = m.entries;
  if (run.provenance.empty() || !run.provenance.count("first_window"))
    throw std::runtime_error(file.string() +
                             ": not a recording of `orchestrator run` (no \"provenance\" "
                             "metadata record with first_window)");
  run.first_window = std::stoull(run.provenance.at("first_window"));
  run.end_window = run.first_window;
  for (const auto& [id, c] : r.channels()) {
    const auto s = r.schemas().find(c.schema_id);
    if (s != r.schemas().end()) run.types[c.topic] = s->second.name;
  }
  for (const mcap::Message& m : r.Messages()) {
    if (m.channel->topic == recording::kEventsTopic) {
      run.events.emplace_back(m.sequence, std::string(m.data.begin(), m.data.end()));
      continue;
    }
    if (m.channel->message_encoding != "cdr") continue;
    if (m.sequence < run.first_window)
      throw std::runtime_error(file.string() + ": message of window " + std::to_string(m.sequence) +
                               " on " + m.channel->topic + " (chunk at offset " +
                               std::to_string(m.chunk_offset) + ") precedes first_window " +
                               std::to_string(run.first_window));
    auto& v = run.topics[m.channel->topic];
    const uint64_t i = m.sequence - run.first_window;
    if (v.size() <= i) v.resize(i + 1);
    v[i].assign(m.data.begin(), m.data.end());
    run.end_window = std::max<uint64_t>(run.end_window, m.sequence + 1);
  }
  return run;
}

std::vector<RecordedSwap> RecordedSwaps(const RecordedRun& run) {
  std::vector<RecordedSwap> out;
  for (const auto& [window, text] : run.events) {
    const std::string where = run.file.string() + ": " + recording::kEventsTopic + " window " +
                              std::to_string(window) + ": ";
    const nlohmann::json j = nlohmann::json::parse(text, nullptr, false);
    if (j.is_discarded() || !j.is_object())
      throw std::runtime_error(where + "not a JSON object: " + text.substr(0, 80));
    if (j.value("event", "") != "control" || j.value("command", "") != "swap") continue;
    const auto field = [&](const nlohmann::json& o, const char* key) -> std::string {
      if (!o.contains(key) || !o[key].is_string())
        throw std::runtime_error(where + "swap event without the string field \"" + key + "\"");
      return o[key].get<std::string>();
    };
    if (!j.contains("swap") || !j["swap"].is_object())
      throw std::runtime_error(where + "swap event without the object \"swap\"");
    const nlohmann::json& sw = j["swap"];
    if (field(sw, "result") != "swapped") continue;  // a refused swap changed nothing
    RecordedSwap r;
    r.window = window;
    r.tf = field(sw, "tf");
    r.plugin = field(sw, "plugin");
    r.sha256 = field(sw, "sha256");
    if (r.sha256.size() != 64)
      throw std::runtime_error(where + "swap of '" + r.tf + "': sha256 \"" + r.sha256 +
                               "\" is not 64 hex digits");
    if (sw.contains("params")) r.params_yaml = field(sw, "params");
    out.push_back(std::move(r));
  }
  std::stable_sort(out.begin(), out.end(), [](const RecordedSwap& a, const RecordedSwap& b) {
    return a.window < b.window;
  });
  return out;
}

fs::path FindPlugin(const RecordedSwap& swap, const std::vector<fs::path>& dirs,
                    std::map<fs::path, std::string>* hashes, std::string* searched) {
  const auto hash_of = [&](const fs::path& f) -> std::string {
    const auto it = hashes->find(f);
    if (it != hashes->end()) return it->second;
    std::string h;
    try {
      h = Sha256OfFile(f);
    } catch (const std::exception&) {  // unreadable: not the file we look for
    }
    return (*hashes)[f] = h;
  };
  searched->clear();
  std::error_code ec;
  const fs::path recorded = swap.plugin;
  if (fs::is_regular_file(recorded, ec)) {
    const std::string h = hash_of(recorded);
    if (h == swap.sha256) return recorded;
    *searched = "the recorded path " + recorded.string() + " (a different file: SHA-256 " +
                (h.empty() ? std::string("unreadable") : h) + ")";
  } else {
    *searched = "the recorded path " + recorded.string() + " (no such file)";
  }
  if (dirs.empty()) *searched += "; no --plugin-path DIR given";
  for (const fs::path& dir : dirs) {
    std::vector<fs::path> files;
    for (const auto& e : fs::directory_iterator(dir, ec))
      if (e.is_regular_file(ec)) files.push_back(e.path());
    if (ec) {
      *searched += "; --plugin-path " + dir.string() + " (cannot be listed: " + ec.message() + ")";
      ec.clear();
      continue;
    }
    std::sort(files.begin(), files.end());
    for (const fs::path& f : files)
      if (hash_of(f) == swap.sha256) return f;
    *searched += "; --plugin-path " + dir.string() + " (" + std::to_string(files.size()) +
                 (files.size() == 1 ? " file" : " files") + ", none with that SHA-256)";
  }
  return {};
}

namespace {

/// A message's numbers with their field paths, for differences and MAE.
using Fields = std::vector<std::pair<std::string, double>>;

bool Flatten(const std::string& type, const std::vector<uint8_t>& cdr, Fields* f) {
  f->clear();
  if (type == "vorloop::msg::JointState") {
    msg::JointState m;
    if (!tf::DecodeCdr(cdr, &m)) return false;
    f->emplace_back("sim_time_ns", static_cast<double>(m.sim_time_ns()));
    for (const auto& q : m.joints()) {
      f->emplace_back("joints[" + q.joint() + "].position", q.position());
      f->emplace_back("joints[" + q.joint() + "].velocity", q.velocity());
      f->emplace_back("joints[" + q.joint() + "].effort", q.effort());
    }
  } else if (type == "vorloop::msg::BrainOutput") {
    msg::BrainOutput m;
    if (!tf::DecodeCdr(cdr, &m)) return false;
    for (std::size_t i = 0; i < m.readout_names().size() && i < m.readout_values().size(); ++i)
      f->emplace_back("readout_values[" + m.readout_names()[i] + "]", m.readout_values()[i]);
    for (const auto& p : m.populations()) {
      f->emplace_back("populations[" + p.population() + "].spikes",
                      static_cast<double>(p.index().size()));
      for (std::size_t i = 0; i < p.index().size(); ++i) {
        f->emplace_back("populations[" + p.population() + "].index[" + std::to_string(i) + "]",
                        p.index()[i]);
        if (i < p.tick().size())
          f->emplace_back("populations[" + p.population() + "].tick[" + std::to_string(i) + "]",
                          p.tick()[i]);
      }
    }
    for (std::size_t i = 0; i < m.stat_names().size() && i < m.stat_values().size(); ++i)
      f->emplace_back("stat_values[" + m.stat_names()[i] + "]", m.stat_values()[i]);
  } else if (type == "vorloop::msg::JointCommands") {
    msg::JointCommands m;
    if (!tf::DecodeCdr(cdr, &m)) return false;
    for (const auto& c : m.commands())
      f->emplace_back(
          "commands[" + c.joint() + "," + std::to_string(static_cast<int>(c.mode())) + "].value",
          c.value());
  } else if (type == "vorloop::msg::BrainInput") {
    msg::BrainInput m;
    if (!tf::DecodeCdr(cdr, &m)) return false;
    for (const auto& d : m.devices())
      for (std::size_t i = 0; i < d.rates_hz().size(); ++i)
        f->emplace_back("devices[" + d.device() + "].rates_hz[" + std::to_string(i) + "]",
                        d.rates_hz()[i]);
    f->emplace_back("spikes.size", static_cast<double>(m.spikes().size()));
    f->emplace_back("weight_stats", m.weight_stats() ? 1.0 : 0.0);
  } else {
    return false;
  }
  return true;
}

std::string Num(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.17g", v);
  return b;
}

}  // namespace

std::string FirstDifference(const std::string& type, const std::vector<uint8_t>& live,
                            const std::vector<uint8_t>& recorded) {
  Fields a, b;
  if (!Flatten(type, live, &a) || !Flatten(type, recorded, &b)) return "";
  for (std::size_t i = 0; i < a.size() && i < b.size(); ++i) {
    if (a[i].first != b[i].first)
      return "field " + a[i].first + " (live) vs " + b[i].first + " (recorded)";
    if (std::memcmp(&a[i].second, &b[i].second, sizeof(double)) != 0)
      return a[i].first + ": live " + Num(a[i].second) + ", recorded " + Num(b[i].second);
  }
  if (a.size() != b.size())
    return "number of fields: live " + std::to_string(a.size()) + ", recorded " +
           std::to_string(b.size());
  return "";
}

namespace {

/// A participant replaced by the recording: window k's output is the recorded one.
template <class Role>
class ReplayLink final : public RoleLink<Role> {
 public:
  ReplayLink(std::string name, const RecordedRun& rec)
      : RoleLink<Role>(std::move(name)), rec_(rec), topic_(OutputTopic(this->name())) {
    const auto it = rec.types.find(topic_);
    if (it == rec.types.end())
      throw std::runtime_error(rec.file.string() + ": no channel " + topic_ +
                               " to replay participant '" + this->name() + "' from");
    if (it->second != Role::kOutType)
      throw std::runtime_error(rec.file.string() + ": channel " + topic_ + " has type " +
                               it->second + ", expected " + Role::kOutType);
  }
  typename Role::In& input() override { return in_; }
  const typename Role::In& input() const override { return in_; }
  const typename Role::Out& output() const override { return out_; }
  bool StepLocal(uint64_t window, uint64_t, std::string* detail) override {
    in_.window(window);
    const std::vector<uint8_t>* b = rec_.Find(topic_, window);
    if (b == nullptr) {
      *detail = rec_.file.string() + " has no message of window " + std::to_string(window) +
                " on " + topic_;
      return false;
    }
    std::string why;
    if (!tf::DecodeCdr(*b, &out_, &why)) {
      *detail = rec_.file.string() + ": " + topic_ + " window " + std::to_string(window) +
                " does not decode as " + Role::kOutType + ": " + why;
      return false;
    }
    return true;
  }
  std::chrono::nanoseconds last_compute() const override { return {}; }
  std::vector<uint8_t> SaveState(uint64_t) override {
    throw std::runtime_error("participant '" + this->name() +
                             "' is replayed from a recording: it has no state to checkpoint");
  }
  void LoadState(uint64_t, std::span<const uint8_t>) override {
    throw std::runtime_error("participant '" + this->name() +
                             "' is replayed from a recording: it cannot load a state");
  }
  std::string config_sha256() const override {
    const auto it = rec_.provenance.find("participant." + this->name() + ".config_sha256");
    return it == rec_.provenance.end() ? "" : it->second;
  }
  std::string where() const override { return "replay of " + rec_.file.string(); }

 private:
  const RecordedRun& rec_;
  std::string topic_;
  typename Role::In in_;
  typename Role::Out out_;
};

/// Applies the recorded swaps: RequestSwap before window k (as the run's controller did when the
/// request arrived), so that window k's TF step is the new plugin's first, as recorded. A swap
/// that the replay cannot make, or whose first step fails, ends the replay (aborted): the live
/// side would no longer be the recorded one.
class ReplaySwaps final : public LoopControl {
 public:
  struct Planned {
    RecordedSwap swap;
    fs::path file;  // the file found with the recorded SHA-256
  };
  ReplaySwaps(TfChain& tfs, std::vector<Planned> plan, std::string origin)
      : tfs_(tfs), plan_(std::move(plan)), origin_(std::move(origin)) {}

  bool BeforeWindow(uint64_t k) override {
    for (; next_ < plan_.size() && plan_[next_].swap.window == k; ++next_) {
      const Planned& p = plan_[next_];
      if (!tfs_.RequestSwap({p.swap.tf, p.file, p.swap.params_yaml, origin_}, k))
        throw std::runtime_error(Describe(p) + " was refused: " + tfs_.swaps().back().reason);
    }
    return true;
  }
  void AfterWindow(uint64_t k) override {
    // Every swap requested before window k was decided by its TF step.
    const std::vector<SwapRecord>& done = tfs_.swaps();
    for (std::size_t i = checked_; i < done.size(); ++i)
      if (!done[i].ok)
        throw std::runtime_error(Describe(plan_[i]) + " failed at window " + std::to_string(k) +
                                 ": " + done[i].reason);
    checked_ = done.size();
  }

 private:
  std::string Describe(const Planned& p) const {
    return "the recorded swap of TF '" + p.swap.tf + "' at window " +
           std::to_string(p.swap.window) + " (plugin " + p.file.string() + ", SHA-256 " +
           p.swap.sha256 + ")";
  }
  TfChain& tfs_;
  std::vector<Planned> plan_;
  std::string origin_;
  std::size_t next_{0}, checked_{0};
};

/// Compares every live message with the recorded one; paces the run if asked.
class ReplayCheck final : public StepTap {
 public:
  ReplayCheck(const RecordedRun& rec, uint64_t from, uint64_t to, int windows_per_trial,
              int64_t window_ns, double rate, std::vector<std::string> topics)
      : rec_(rec),
        topics_(std::move(topics)),
        from_(from),
        to_(to),
        wpt_(windows_per_trial),
        window_ns_(window_ns),
        rate_(rate),
        start_(std::chrono::steady_clock::now()) {}

  void AfterStep(uint64_t k, const std::vector<Link*>& links) override {
    if (k >= from_ && k < to_) {
      for (Link* l : links) {
        std::string why;
        if (const std::string t = InputTopic(l->name()); TopicSelected(topics_, t)) {
          live_.clear();  // zero padding, as the recorder writes it
          if (!l->EncodeInput(&live_, &why))
            throw std::runtime_error("replay: cannot encode the input of '" + l->name() +
                                     "': " + why);
          Compare(k, t);
        }
        if (const std::string t = OutputTopic(l->name()); TopicSelected(topics_, t)) {
          live_.clear();
          if (!l->EncodeOutput(&live_, &why))
            throw std::runtime_error("replay: cannot encode the output of '" + l->name() +
                                     "': " + why);
          Compare(k, t);
        }
      }
    }
    if (rate_ > 0) {
      const auto due = start_ + std::chrono::nanoseconds(static_cast<int64_t>(
                                    static_cast<double>((k + 1) * window_ns_) / rate_));
      std::this_thread::sleep_until(due);
    }
  }

  std::string Json(const std::string& as, const std::vector<std::string>& changed) const {
    nlohmann::json j;
    j["recording"] = rec_.file.string();
    j["as"] = as;
    j["compared_windows"] = {from_, to_};
    j["compared_messages"] = compared_;
    j["topics"] = topics_.empty() ? nlohmann::json("all") : nlohmann::json(topics_);
    j["replay_mismatches"] = mismatches_;
    j["configs_changed"] = changed;
    if (first_.is_null())
      j["first_mismatch"] = nullptr;
    else
      j["first_mismatch"] = first_;
    nlohmann::json per = nlohmann::json::array();
    for (const auto& [trial, t] : trials_) {
      nlohmann::json tj = {{"trial", trial}, {"mismatched_messages", t.mismatches}};
      for (const auto& [topic, acc] : t.mae)
        tj["mae"][topic] = acc.second > 0 ? acc.first / static_cast<double>(acc.second) : 0.0;
      per.push_back(tj);
    }
    j["per_trial"] = per;
    return j.dump();
  }
  uint64_t mismatches() const { return mismatches_; }
  const nlohmann::json& first() const { return first_; }

 private:
  struct Trial {
    uint64_t mismatches{0};
    std::map<std::string, std::pair<double, uint64_t>> mae;  // topic -> (sum |live - rec|, n)
  };

  void Compare(uint64_t k, const std::string& topic) {
    recording::ZeroRunId(&live_);
    const std::vector<uint8_t>* rec = rec_.Find(topic, k);
    ++compared_;
    const int trial = static_cast<int>(k / static_cast<uint64_t>(wpt_)) + 1;
    Trial& t = trials_[trial];
    if (rec != nullptr && *rec == live_) {
      for (auto& [name, acc] : t.mae) ++acc.second;
      return;
    }
    ++mismatches_;
    ++t.mismatches;
    const auto type = rec_.types.find(topic);
    const std::string type_name = type == rec_.types.end() ? "" : type->second;
    if (rec != nullptr &&
        (topic.size() > 7 && topic.compare(topic.size() - 7, 7, "/output") == 0)) {
      // MAE over the message's numbers (joint positions/velocities/efforts, read-outs, ...).
      Fields a, b;
      if (Flatten(type_name, live_, &a) && Flatten(type_name, *rec, &b) && a.size() == b.size()) {
        double sum = 0;
        for (std::size_t i = 0; i < a.size(); ++i) sum += std::fabs(a[i].second - b[i].second);
        auto& acc = t.mae[topic];
        acc.first += a.empty() ? 0.0 : sum / static_cast<double>(a.size());
        ++acc.second;
      }
    }
    if (!first_.is_null()) return;
    first_ = {{"window", k}, {"trial", trial}, {"topic", topic}};
    if (rec == nullptr) {
      first_["field"] = "(no recorded message)";
    } else {
      std::string d = FirstDifference(type_name, live_, *rec);
      if (d.empty()) {
        std::size_t i = 0;
        while (i < rec->size() && i < live_.size() && (*rec)[i] == live_[i]) ++i;
        d = "CDR bytes differ at offset " + std::to_string(i);
      }
      first_["field"] = d;
    }
  }

  const RecordedRun& rec_;
  std::vector<std::string> topics_;  // compared topics (exact or glob); all if empty
  uint64_t from_, to_;
  int wpt_;
  int64_t window_ns_;
  double rate_;
  std::chrono::steady_clock::time_point start_;
  std::vector<uint8_t> live_;
  uint64_t compared_{0}, mismatches_{0};
  nlohmann::json first_;
  std::map<int, Trial> trials_;
};

}  // namespace

int ReplayMain(const ReplayArgs& a, const fs::path& bin_dir, const fs::path& plot_tool,
               std::ostream& err) {
  RecordedRun rec;
  ExperimentConfig config;
  try {
    rec = LoadRecordedRun(a.recording);
    if (rec.first_window != 0)
      throw std::runtime_error(a.recording.string() + ": records a resumed run (from window " +
                               std::to_string(rec.first_window) +
                               "); replay needs a recording from window 0");
    fs::path cfg = a.config;
    if (cfg.empty()) {
      cfg = rec.provenance.at("experiment_config");
      if (!fs::exists(cfg) || Sha256OfFile(cfg) != rec.provenance.at("experiment_config_sha256"))
        throw std::runtime_error(
            cfg.string() + ": missing or changed since the recording " + a.recording.string() +
            " was made (its text is the attachment experiment_config.yaml); pass --config FILE");
    }
    config = LoadExperimentConfig(cfg, bin_dir.parent_path() / "lib");
    config.seed = std::stoull(rec.provenance.at("seed"));
    config.trials = std::stoi(rec.provenance.at("trials"));
    config.draw_figures = false;
    if (a.in_process)
      for (auto& p : config.participants) p.launcher = p.link = "in-process";
  } catch (const std::exception& e) {
    err << "error: " << e.what() << "\n";
    return 2;
  }
  const uint64_t end = rec.end_window;
  uint64_t to = a.to < 0 ? end : std::min<uint64_t>(static_cast<uint64_t>(a.to), end);
  // The live side runs whole trials from window 0 (it has no state to start later from).
  const int64_t wpt = config.windows_per_trial;
  config.trials = static_cast<int>((static_cast<int64_t>(to) + wpt - 1) / wpt);
  const uint64_t from = static_cast<uint64_t>(std::max<int64_t>(a.from, 0));

  const bool tfs = a.as == "tfs";

  // The recorded swaps, each with its plugin file found by SHA-256 before anything is launched.
  std::vector<ReplaySwaps::Planned> plan;
  std::vector<RecordedSwap> swaps;
  try {
    swaps = RecordedSwaps(rec);
  } catch (const std::exception& e) {
    err << "error: " << e.what() << "\n";
    return 2;
  }
  const uint64_t live_windows = static_cast<uint64_t>(config.trials) * static_cast<uint64_t>(wpt);
  if (tfs && !swaps.empty())
    err << "orchestrator replay: " << swaps.size()
        << " recorded swap(s) not applied: with --as tfs the recording stands in for the "
           "transfer functions\n";
  if (!tfs) {
    std::map<fs::path, std::string> hashes;
    std::string missing;
    for (const RecordedSwap& s : swaps) {
      if (s.window >= live_windows) continue;  // after --to: that part is not run
      const bool known = std::any_of(config.plugins.begin(), config.plugins.end(),
                                     [&](const PluginSpec& p) { return p.name == s.tf; });
      if (!known) {
        missing += "error: " + a.recording.string() + ": the recorded swap of TF '" + s.tf +
                   "' at window " + std::to_string(s.window) + ": the experiment config " +
                   config.file.string() + " has no transfer function of that name\n";
        continue;
      }
      std::string searched;
      const fs::path file = FindPlugin(s, a.plugin_paths, &hashes, &searched);
      if (file.empty()) {
        missing += "error: " + a.recording.string() + ": the recorded swap of TF '" + s.tf +
                   "' at window " + std::to_string(s.window) +
                   " needs the plugin file with SHA-256 " + s.sha256 + "; not found in " +
                   searched + " (give --plugin-path DIR with that build)\n";
        continue;
      }
      plan.push_back({s, file});
    }
    if (!missing.empty()) {
      err << missing << "orchestrator replay: refused before the first window\n";
      return 2;
    }
  }
  const ParticipantSpec* replaced = nullptr;
  if (!tfs) {
    for (const ParticipantSpec& p : config.participants)
      if (p.role == a.as || p.name == a.as) replaced = &p;
    if (replaced == nullptr) {
      err << "error: --as " << a.as << ": the experiment has no participant with that role or "
          << "name (body, brain or tfs)\n";
      return 2;
    }
  }

  RunOptions o;
  o.out_dir = fs::absolute(a.out_dir.empty() ? fs::path("runs") / (config.name + "-replay-" + a.as)
                                             : a.out_dir);
  o.bin_dir = bin_dir;
  o.plot_tool = plot_tool;
  o.progress = !a.quiet;
  o.record = false;
  if (!a.topics.empty()) {
    bool any = false;
    for (const ParticipantSpec& p : config.participants)
      any = any || TopicSelected(a.topics, InputTopic(p.name)) ||
            TopicSelected(a.topics, OutputTopic(p.name));
    if (!any) {
      err << "error: --topic selects none of the compared topics (/<participant>/input, "
             "/<participant>/output; see orchestrator inspect "
          << a.recording.string() << ")\n";
      return 2;
    }
  }
  ReplayCheck check(rec, from, to, config.windows_per_trial, config.window_ns, a.rate, a.topics);
  o.tap = &check;
  const std::string replaced_name = replaced ? replaced->name : "";
  if (replaced) {
    o.replace_participant = [&](const ParticipantSpec& s) -> std::unique_ptr<Link> {
      if (s.name != replaced_name) return nullptr;
      if (s.role == "brain") return std::make_unique<ReplayLink<BrainRole>>(s.name, rec);
      if (s.role == "body") return std::make_unique<ReplayLink<BodyRole>>(s.name, rec);
      throw std::runtime_error("cannot replay role '" + s.role + "'");
    };
  }
  std::vector<std::string> changed;
  std::vector<Link*> links;
  if (tfs) {
    // Replaces TfChain::Run after window k: window k+1's inputs are the recorded ones.
    // Past the recording's last window (its inputs for the next window were never sent), the
    // live TFs run.
    o.replace_tfs = [&](uint64_t k) {
      if (k + 1 >= rec.end_window) return false;
      for (Link* l : links) {
        const std::vector<uint8_t>* b = rec.Find(InputTopic(l->name()), k + 1);
        if (b == nullptr)
          throw std::runtime_error(rec.file.string() + ": no message of window " +
                                   std::to_string(k + 1) + " on " + InputTopic(l->name()));
        std::string why;
        if (!l->DecodeInput(*b, &why))
          throw std::runtime_error(rec.file.string() + ": " + InputTopic(l->name()) + " window " +
                                   std::to_string(k + 1) + " does not decode: " + why);
      }
      return true;
    };
  }
  // The links are known once the run has launched them: the tap sees them first.
  struct LinkGrab final : StepTap {
    std::vector<Link*>* out;
    bool done{false};
    void AfterStep(uint64_t, const std::vector<Link*>& l) override {
      if (!done) *out = l;
      done = true;
    }
  };
  LinkGrab grab;
  grab.out = &links;
  struct Both final : StepTap {
    StepTap *a, *b;
    void AfterStep(uint64_t k, const std::vector<Link*>& l) override {
      a->AfterStep(k, l);
      b->AfterStep(k, l);
    }
  } both;
  both.a = &grab;
  both.b = &check;
  o.tap = &both;
  if (!plan.empty())
    o.loop_control = [&](TfChain& chain) -> std::unique_ptr<LoopControl> {
      return std::make_unique<ReplaySwaps>(chain, plan, "replay of " + a.recording.string());
    };
  o.summary_replay = [&] {
    for (Link* l : links) {
      const auto it = rec.provenance.find("participant." + l->name() + ".config_sha256");
      if (it != rec.provenance.end() && it->second != l->config_sha256())
        changed.push_back(l->name());
    }
    nlohmann::json j = nlohmann::json::parse(check.Json(a.as, changed));
    // What the recording holds and what this replay applied (summary.json's "swaps" lists the
    // outcome of each applied one, as for a live run).
    j["recorded_swaps"] = swaps.size();
    nlohmann::json applied = nlohmann::json::array();
    for (const ReplaySwaps::Planned& p : plan)
      applied.push_back({{"window", p.swap.window},
                         {"tf", p.swap.tf},
                         {"sha256", p.swap.sha256},
                         {"recorded_plugin", p.swap.plugin},
                         {"file", p.file.string()}});
    j["applied_swaps"] = applied;
    return j.dump();
  };
  std::error_code ec;
  fs::create_directories(o.out_dir, ec);
  err << "orchestrator replay: " << a.recording.string() << " as " << a.as << ", windows " << from
      << ".." << to << ", output " << o.out_dir.string() << "\n";
  RunOutcome outcome;
  try {
    outcome = RunExperiment(config, o, err);
  } catch (const std::exception& e) {
    err << "orchestrator replay: " << e.what() << "\n";
    return 1;
  }
  if (!outcome.completed) {
    err << "orchestrator replay: ABORTED: " << outcome.error << "\n";
    return 1;
  }
  err << "orchestrator replay: " << check.mismatches() << " mismatches";
  if (!check.first().is_null())
    err << "; first at window " << check.first()["window"] << " on "
        << check.first()["topic"].get<std::string>() << ": "
        << check.first()["field"].get<std::string>();
  err << " (" << (o.out_dir / "summary.json").string() << ")\n";
  return check.mismatches() == 0 ? 0 : 3;
}

}  // namespace vorloop::orchestrator
