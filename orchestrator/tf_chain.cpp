#include "orchestrator/tf_chain.h"

#include <algorithm>
#include <chrono>
#include <mutex>
#include <set>
#include <tuple>

#include "common/sha256.h"

namespace vorloop::orchestrator {

namespace {

std::size_t IndexOf(std::vector<Link*>* v, Link* l) {
  const auto it = std::find(v->begin(), v->end(), l);
  if (it != v->end()) return static_cast<std::size_t>(it - v->begin());
  v->push_back(l);
  return v->size() - 1;
}

std::string Candidates(const std::vector<Link*>& c) {
  std::string s;
  for (Link* l : c) s += (s.empty() ? "" : ", ") + l->name();
  return s.empty() ? "none" : s;
}

}  // namespace

TfChain::TfChain(const std::vector<PluginSpec>& plugins, const std::vector<Link*>& links,
                 tf::LogSink log)
    : log_(log) {
  for (const PluginSpec& spec : plugins) {
    auto library = std::make_shared<const tf::PluginLibrary>(spec.library);
    Entry e;
    e.instance = std::make_unique<tf::PluginInstance>(
        library, spec.name, spec.params_yaml, spec.where + ": params of plugin '" + spec.name + "'",
        log);
    std::vector<tf::PortBinding> in, out;
    for (const auto& [bound, to] : spec.bind) {
      bool found = false;
      std::string ports;
      for (const tf::PortInfo& port : e.instance->ports()) {
        found = found || port.name == bound;
        ports += (ports.empty() ? "" : ", ") + port.name;
      }
      if (!found)
        throw tf::PluginError(spec.where + ": plugin '" + spec.name + "': bind: '" + bound +
                              "' is not a port of the plugin (its ports: " + ports + ")");
    }
    for (const tf::PortInfo& port : e.instance->ports()) {
      const bool is_input = port.direction == tf::PortDirection::kInput;
      std::vector<Link*> candidates;
      for (Link* l : links)
        if (is_input ? port.type_name == l->output_type() : l->Accepts(port.type_name))
          candidates.push_back(l);
      const std::string what = spec.where + ": plugin '" + spec.name + "', " +
                               (is_input ? "input" : "output") + " port '" + port.name + "' (" +
                               port.type_name + ")";
      Link* target = nullptr;
      if (const auto b = spec.bind.find(port.name); b != spec.bind.end()) {
        for (Link* l : candidates)
          if (l->name() == b->second) target = l;
        if (target == nullptr)
          throw tf::PluginError(what + ": bind names participant '" + b->second + "', which " +
                                (is_input ? "does not publish" : "does not read") + " that type; " +
                                "participants that do: " + Candidates(candidates));
      } else if (candidates.size() == 1) {
        target = candidates[0];
      } else {
        std::string types;
        for (Link* l : links)
          types += (types.empty() ? "" : ", ") + l->name() + " publishes " + l->output_type() +
                   " and reads " + l->input_type();
        throw tf::PluginError(
            what + (candidates.empty()
                        ? ": no participant " + std::string(is_input ? "publishes" : "reads") +
                              " this type (" + types + ")"
                        : ": several participants could bind (" + Candidates(candidates) +
                              "); choose one with bind: {" + port.name + ": NAME}"));
      }
      const tf::PortBinding binding{port.name, port.type_name};
      if (is_input) {
        in.push_back(binding);
        e.inputs.push_back(IndexOf(&sources_, target));
      } else {
        out.push_back(binding);
        e.outputs.push_back(IndexOf(&sinks_, target));
        e.output_types.push_back(port.type_name);
      }
      bindings_.push_back(spec.name + "." + port.name + (is_input ? " <- " : " -> ") +
                          target->name() + " (" + port.type_name + ")");
    }
    e.instance->Bind(in, out);
    e.params_yaml = spec.params_yaml;
    e.in = std::move(in);
    e.out = std::move(out);
    names_.push_back(spec.name);
    entries_.push_back(std::move(e));
  }
  source_cdr_.resize(sources_.size());
  std::size_t max_inputs = 0;
  for (const Entry& e : entries_) max_inputs = std::max(max_inputs, e.inputs.size());
  inputs_scratch_.resize(max_inputs);
}

bool TfChain::Run(uint64_t run_id, uint64_t window, int64_t t_ns) {
  std::string why;
  for (std::size_t s = 0; s < sources_.size(); ++s)
    if (!sources_[s]->EncodeOutput(&source_cdr_[s], &why)) {
      error_ = "window " + std::to_string(window) + ": cannot encode the output of participant '" +
               sources_[s]->name() + "' for the TFs: " + why;
      return false;
    }
  has_last_ = true;
  last_window_ = window;
  last_t_ns_ = t_ns;
  for (Link* l : sinks_) l->ClearInput();
  for (std::size_t n = 0; n < entries_.size(); ++n) {
    Entry& e = entries_[n];
    for (std::size_t i = 0; i < e.inputs.size(); ++i) inputs_scratch_[i] = source_cdr_[e.inputs[i]];
    if (!pending_.empty() && TryPending(n, run_id, window, t_ns)) {
      // e.instance is the new one, already stepped on this window's inputs.
    } else if (!e.instance->Step(run_id, window, t_ns, {inputs_scratch_.data(), e.inputs.size()})) {
      error_ = e.instance->last_error();
      return false;
    }
    for (std::size_t j = 0; j < e.outputs.size(); ++j) {
      Link* sink = sinks_[e.outputs[j]];
      if (!sink->MergeInput(e.output_types[j], e.instance->Output(j), &why)) {
        error_ = "window " + std::to_string(window) + ": plugin '" + e.instance->name() +
                 "' wrote a malformed " + e.output_types[j] + " for participant '" + sink->name() +
                 "': " + why;
        return false;
      }
    }
  }
  for (Link* l : sinks_) l->FinishInput();
  return true;
}

std::vector<std::string> TfChain::Describe() const {
  std::vector<std::string> out;
  for (const Entry& e : entries_)
    out.push_back(e.instance->name() + " (" + std::string(e.instance->library().id()) + " " +
                  std::string(e.instance->library().version()) + ")");
  return out;
}

std::vector<std::string> TfChain::DescribeBindings() const { return bindings_; }

std::string TfChain::UncheckpointablePlugins() const {
  std::string out;
  for (const Entry& e : entries_)
    if (!e.instance->can_save_state())
      out += std::string(out.empty() ? "" : ", ") + "'" + e.instance->name() + "' (" +
             std::string(e.instance->library().id()) + ")";
  return out;
}

std::vector<std::vector<uint8_t>> TfChain::SaveStates() const {
  std::vector<std::vector<uint8_t>> out;
  std::string refused;
  for (const Entry& e : entries_) {
    tf::PluginInstance& p = *e.instance;
    if (p.has_state_extension()) {
      try {
        out.push_back(p.SaveState());
      } catch (const std::exception& ex) {
        refused += std::string(refused.empty() ? "" : "; ") + ex.what();
        out.emplace_back();
      }
    } else if (p.declares_stateless()) {
      out.emplace_back();
    } else {
      refused += std::string(refused.empty() ? "" : "; ") + "plugin '" + p.name() + "' (" +
                 std::string(p.library().id()) +
                 ") has neither the state extension nor declares itself stateless, so its "
                 "state cannot be checkpointed";
      out.emplace_back();
    }
  }
  if (!refused.empty()) throw std::runtime_error("transfer functions: " + refused);
  return out;
}

void TfChain::LoadStates(const std::vector<std::vector<uint8_t>>& states) {
  if (states.size() != entries_.size())
    throw std::runtime_error("transfer functions: the checkpoint has " +
                             std::to_string(states.size()) + " TF states, the run " +
                             std::to_string(entries_.size()) + " plugins");
  for (std::size_t i = 0; i < entries_.size(); ++i) {
    tf::PluginInstance& p = *entries_[i].instance;
    if (p.has_state_extension())
      p.LoadState(states[i]);
    else if (!states[i].empty())
      throw std::runtime_error("transfer function '" + p.name() + "': the checkpoint holds " +
                               std::to_string(states[i].size()) +
                               " bytes of state but the plugin has no state extension");
  }
}

namespace {

std::string PortSet(const std::vector<tf::PortInfo>& ports) {
  std::set<std::string> set;
  for (const tf::PortInfo& p : ports)
    set.insert(std::string(p.direction == tf::PortDirection::kInput ? "input" : "output") + " '" +
               p.name + "' (" + p.type_name + ")");
  std::string s;
  for (const std::string& p : set) s += (s.empty() ? "" : ", ") + p;
  return s;
}

double MsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

struct GuardedStep {
  tf::PluginInstance* instance;
  uint64_t run_id;
  uint64_t window;
  int64_t t_ns;
  std::span<const std::span<const uint8_t>> inputs;
  bool ok;
  static void Run(void* ctx) {
    auto* g = static_cast<GuardedStep*>(ctx);
    g->ok = g->instance->Step(g->run_id, g->window, g->t_ns, g->inputs);
  }
};

}  // namespace

void TfChain::Finish(SwapRecord record) {
  swaps_.push_back(std::move(record));
  if (on_swap_) on_swap_(swaps_.back());
}

// The log of an instance created on the loader thread: what it logs while the loop thread may
// be writing the run's log is kept, and passed on when the swap is adopted (loop thread); from
// then on each message goes straight to the run's sink. The mutex is taken only when a swapped-in
// plugin logs, which is not the TF step's steady state.
struct DeferredLog {
  tf::LogSink target;
  std::mutex mutex;
  bool live{false};
  std::vector<std::tuple<int32_t, std::string, std::string>> kept;

  void Log(int32_t level, std::string_view plugin, std::string_view msg) {
    const std::lock_guard<std::mutex> lock(mutex);
    if (live)
      target(level, plugin, msg);
    else
      kept.emplace_back(level, std::string(plugin), std::string(msg));
  }
  void GoLive() {
    const std::lock_guard<std::mutex> lock(mutex);
    for (const auto& [level, plugin, msg] : kept) target(level, plugin, msg);
    kept.clear();
    live = true;
  }
};

std::optional<TfChain::SwapLoad> TfChain::BeginSwap(const SwapRequest& request, uint64_t window) {
  const auto t0 = std::chrono::steady_clock::now();
  SwapRecord r;
  r.window = window;
  r.tf = request.tf;
  r.plugin = request.plugin.string();
  try {
    const auto it = std::find(names_.begin(), names_.end(), request.tf);
    const auto refuse = [&](const std::string& why) {
      r.ok = false;
      r.reason = why;
      r.prepare_ms = MsSince(t0);
      Finish(std::move(r));
      return std::nullopt;
    };
    if (it == names_.end()) {
      std::string all;
      for (const std::string& n : names_) all += (all.empty() ? "" : ", ") + n;
      return refuse("the run has no transfer function '" + request.tf + "' (it has: " + all + ")");
    }
    const std::size_t n = static_cast<std::size_t>(it - names_.begin());
    for (const PendingSwap& p : pending_)
      if (p.entry == n)
        return refuse("a swap of '" + request.tf + "' is already pending for window " +
                      std::to_string(p.record.window));
    if (std::find(loading_.begin(), loading_.end(), n) != loading_.end())
      return refuse("a swap of '" + request.tf + "' is already loading");
    const Entry& e = entries_[n];
    SwapLoad s;
    s.entry = n;
    s.running_ports = PortSet(e.instance->ports());
    s.origin = request.origin;
    s.log = std::make_shared<DeferredLog>();
    s.log->target = log_;
    s.file = request.plugin;
    r.params_yaml = request.params_yaml.value_or(e.params_yaml);
    r.prepare_ms = MsSince(t0);
    s.record = std::move(r);
    loading_.push_back(n);
    return s;
  } catch (const std::exception& ex) {  // out of memory while copying strings
    r.ok = false;
    r.reason = std::string("swap failed: ") + ex.what();
    Finish(std::move(r));
    return std::nullopt;
  }
}

void TfChain::Load(SwapLoad& s) {
  const auto t0 = std::chrono::steady_clock::now();
  SwapRecord& r = s.record;
  const auto refuse = [&](const std::string& why) {
    r.ok = false;
    r.reason = why;
    s.instance.reset();
    r.load_ms = MsSince(t0);
  };
  try {
    const std::string where = "plugin " + s.file.string() + ": ";
    if (const std::string bad = CheckSharedObjectFile(s.file); !bad.empty())
      return refuse(where + bad);
    try {
      r.sha256 = Sha256OfFile(s.file);
    } catch (const std::exception& ex) {
      return refuse(where + "cannot hash it: " + ex.what());
    }
    try {
      s.library = std::make_shared<const tf::PluginLibrary>(s.file);
      std::shared_ptr<DeferredLog> log = s.log;
      s.instance = std::make_unique<tf::PluginInstance>(
          s.library, r.tf, r.params_yaml, s.origin + ": params of plugin '" + r.tf + "'",
          [log](int32_t level, std::string_view plugin, std::string_view msg) {
            log->Log(level, plugin, msg);
          });
    } catch (const std::exception& ex) {
      return refuse(ex.what());
    }
    if (const std::string has = PortSet(s.instance->ports()); has != s.running_ports)
      return refuse(where + "its ports [" + has + "] differ from those of the running plugin [" +
                    s.running_ports + "]");
    r.ok = true;
    r.load_ms = MsSince(t0);
  } catch (const std::exception& ex) {  // e.g. out of memory while building a message
    refuse(std::string("swap failed: ") + ex.what());
  }
}

bool TfChain::AdoptSwap(SwapLoad s, uint64_t window) {
  const auto t0 = std::chrono::steady_clock::now();
  loading_.erase(std::remove(loading_.begin(), loading_.end(), s.entry), loading_.end());
  s.log->GoLive();
  SwapRecord r = std::move(s.record);
  r.window = window;
  const auto refuse = [&](const std::string& why) {
    r.ok = false;
    r.reason = why;
    r.prepare_ms += MsSince(t0);
    Finish(std::move(r));
    return false;
  };
  if (!r.ok) return refuse(r.reason);
  try {
    Entry& e = entries_[s.entry];
    try {
      s.instance->Bind(e.in, e.out);
    } catch (const std::exception& ex) {
      return refuse(ex.what());
    }
    tf::PluginInstance& old = *e.instance;
    std::optional<std::vector<uint8_t>> handed;
    if (old.has_state_extension() && s.instance->has_state_extension()) {
      try {
        std::vector<uint8_t> state = old.SaveState();
        s.instance->LoadState(state);
        r.reason = "state handed over (" + std::to_string(state.size()) + " bytes)";
        handed = std::move(state);
      } catch (const std::exception& ex) {
        return refuse(std::string("state handover failed: ") + ex.what());
      }
    } else {
      r.reason = std::string("fresh state (") +
                 (old.has_state_extension() ? "the new plugin has" : "the old plugin has") +
                 " no state extension)";
    }
    r.prepare_ms += MsSince(t0);
    std::string params = r.params_yaml;
    pending_.push_back({s.entry, std::move(s.instance), std::move(params), std::move(r),
                        std::move(s.library), std::move(s.origin), std::move(handed),
                        std::nullopt});
    return true;
  } catch (const std::exception& ex) {
    return refuse(std::string("swap failed: ") + ex.what());
  }
}

bool TfChain::RequestSwap(const SwapRequest& request, uint64_t window) {
  std::optional<SwapLoad> s = BeginSwap(request, window);
  if (!s) return false;
  Load(*s);
  return AdoptSwap(std::move(*s), window);
}

bool TfChain::DecideSwapNow(const std::string& tf, uint64_t run_id) {
  const auto it = std::find_if(pending_.begin(), pending_.end(), [&](const PendingSwap& p) {
    return names_[p.entry] == tf && !p.accepted;
  });
  if (it == pending_.end() || !has_last_ || last_window_ + 1 != it->record.window) return false;
  const auto t0 = std::chrono::steady_clock::now();
  const Entry& entry = entries_[it->entry];
  const std::string trial = "the trial step (on the inputs of window " +
                            std::to_string(last_window_) + ", the last one run)";
  std::string failure;
  std::unique_ptr<tf::PluginInstance> probe;
  try {
    probe = std::make_unique<tf::PluginInstance>(
        it->library, tf, it->params_yaml, it->origin + ": params of plugin '" + tf + "'", log_);
    probe->Bind(entry.in, entry.out);
    if (it->state) probe->LoadState(*it->state);
  } catch (const std::exception& ex) {
    failure = "creating the instance for " + trial + " failed: " + ex.what();
  }
  int sig = 0;
  if (failure.empty()) {
    std::vector<std::vector<uint8_t>> copies;
    std::vector<std::span<const uint8_t>> shadow;
    for (std::size_t i = 0; i < entry.inputs.size(); ++i)
      copies.emplace_back(source_cdr_[entry.inputs[i]].begin(), source_cdr_[entry.inputs[i]].end());
    for (const auto& c : copies) shadow.emplace_back(c);
    GuardedStep g{probe.get(), run_id, last_window_, last_t_ns_, shadow, false};
    sig = RunGuarded(&GuardedStep::Run, &g);
    if (sig != 0)
      failure = trial + " crashed with " + SignalName(sig);
    else if (!g.ok)
      failure = trial + " failed: " + probe->last_error();
  }
  PendingSwap& p = *it;
  p.record.first_step_ms = MsSince(t0);
  if (!failure.empty()) {
    // A crash leaves the library's memory untrusted: neither instance of it is destroyed.
    if (sig != 0) {
      probe->Abandon();
      p.instance->Abandon();
    }
    p.record.ok = false;
    p.record.reason = failure + "; the old plugin keeps running";
    p.record.prepare_ms += p.record.first_step_ms;
    SwapRecord r = std::move(p.record);
    pending_.erase(it);
    Finish(std::move(r));
    return true;
  }
  probe.reset();
  p.record.prepare_ms += p.record.first_step_ms;
  p.record.reason += "; " + trial + " passed, used from window " + std::to_string(p.record.window);
  p.accepted = swaps_.size();
  Finish(p.record);
  return true;
}

bool TfChain::TryPending(std::size_t e, uint64_t run_id, uint64_t window, int64_t t_ns) {
  const auto it = std::find_if(pending_.begin(), pending_.end(),
                               [&](const PendingSwap& p) { return p.entry == e; });
  if (it == pending_.end()) return false;
  const auto t_apply = std::chrono::steady_clock::now();
  PendingSwap p = std::move(*it);
  pending_.erase(it);
  Entry& entry = entries_[e];
  p.record.window = window;
  // Accepted by DecideSwapNow (already reported): its record is updated in place; only a
  // failure now is reported again.
  const auto conclude = [&](bool replaced) {
    if (!p.accepted) {
      Finish(std::move(p.record));
    } else if (!replaced) {
      p.record.reason = "accepted for window " + std::to_string(window) +
                        ", but then refused: " + p.record.reason;
      swaps_[*p.accepted] = p.record;
      if (on_swap_) on_swap_(swaps_[*p.accepted]);
    } else {
      swaps_[*p.accepted] = std::move(p.record);
    }
    return replaced;
  };
  // The shadow inputs: copies, so that whatever the new plugin does to them (it gets const
  // pointers, but it is untested code) the old instance still steps on the real ones.
  std::vector<std::vector<uint8_t>> copies;
  std::vector<std::span<const uint8_t>> shadow;
  for (std::size_t i = 0; i < entry.inputs.size(); ++i)
    copies.emplace_back(inputs_scratch_[i].begin(), inputs_scratch_[i].end());
  for (const auto& c : copies) shadow.emplace_back(c);
  const auto t0 = std::chrono::steady_clock::now();
  GuardedStep g{p.instance.get(), run_id, window, t_ns, shadow, false};
  const int sig = RunGuarded(&GuardedStep::Run, &g);
  p.record.first_step_ms = MsSince(t0);
  if (sig != 0) {
    p.instance->Abandon();
    p.record.apply_ms = MsSince(t_apply);
    p.record.ok = false;
    p.record.reason = "the first step (window " + std::to_string(window) + ") crashed with " +
                      SignalName(sig) + "; the old plugin keeps running";
    return conclude(false);
  }
  if (!g.ok) {
    p.record.ok = false;
    p.record.reason =
        "the first step failed: " + p.instance->last_error() + "; the old plugin keeps running";
    p.instance.reset();
    p.record.apply_ms = MsSince(t_apply);
    return conclude(false);
  }
  entry.instance = std::move(p.instance);  // the old instance (and maybe its library) goes here
  p.record.apply_ms = MsSince(t_apply);
  entry.params_yaml = std::move(p.params_yaml);
  return conclude(true);
}

}  // namespace vorloop::orchestrator
