#include "brain_server/brain_service.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <span>

#include <nlohmann/json.hpp>

#include "common/checked_io.h"
#include "common/config.h"
#include "common/sha256.h"
#include "common/state/state_io.h"

namespace vorloop::brain {

namespace {
// The hash covers the file and the effective seed: two runs with equal hashes build the same
// network and draw the same Poisson streams.
std::string SeededSha256(const std::string& text_sha256, uint64_t seed) {
  return Sha256OfString(text_sha256 + " seed=" + std::to_string(seed));
}
}  // namespace

BrainService::BrainService(const std::filesystem::path& config, std::optional<uint64_t> seed) {
  Build(LoadNetworkSpec(config), seed, Sha256OfFile(config));
}

BrainService::BrainService(std::string_view config_text, const std::string& source_name,
                           std::optional<uint64_t> seed) {
  Build(ReadNetworkSpec(ConfigNode::LoadString(config_text, source_name)), seed,
        Sha256OfString(config_text));
}

std::string BrainService::ConfigSha256(std::string_view config_text, uint64_t seed) {
  return SeededSha256(Sha256OfString(config_text), seed);
}

void BrainService::Build(NetworkSpec spec, std::optional<uint64_t> seed,
                         const std::string& text_sha256) {
  if (seed) spec.seed = *seed;
  spec_seed_ = spec.seed;
  config_sha256_ = SeededSha256(text_sha256, spec.seed);
  network_ = std::make_unique<Network>(spec);
  network_->SetThreads(spec.threads);
  for (int p = 0; p < network_->num_populations(); ++p)
    population_names_.push_back(network_->population(p).name());
}

int64_t BrainService::window_ns() const {
  return std::llround(network_->spec().h_ms * 1e6) * network_->spec().steps_per_window;
}

uint64_t BrainService::next_window() const {
  return static_cast<uint64_t>(network_->window_index());
}

namespace {
constexpr uint32_t kServiceStateVersion = 1;
}  // namespace

void BrainService::SaveState(state::StateWriter& w) const {
  w.Begin("brain.service", kServiceStateVersion);
  w.PutString("config_sha256", config_sha256_);
  w.Put("next_window", next_window());
  network_->SaveState(w);
}

void BrainService::LoadState(state::StateReader& r) {
  r.Begin("brain.service", kServiceStateVersion);
  const std::string sha = r.GetString("config_sha256");
  if (sha != config_sha256_) {
    r.Fail("config_sha256", config_sha256_ + " (this service's config and seed)",
           sha.empty() ? std::string("an empty hash") : sha);
  }
  const uint64_t window = r.Get<uint64_t>("next_window");
  NetworkState s = network_->ReadState(r);
  const int64_t steps = network_->spec().steps_per_window;
  if (static_cast<uint64_t>(s.step / steps) != window) {  // ReadState: step is a multiple
    r.Fail("next_window",
           "window " + std::to_string(s.step / steps) + " (the network's step " +
               std::to_string(s.step) + ")",
           std::to_string(window));
  }
  network_->CommitState(std::move(s));
}

msg::StepStatus BrainService::Step(uint64_t window, uint64_t duration_ns, const msg::BrainInput& in,
                                   msg::BrainOutput* out, std::string* detail) {
  Network& net = *network_;
  const int64_t steps = net.spec().steps_per_window;
  if (static_cast<int64_t>(window) != net.window_index()) {
    *detail = "brain: asked for window " + std::to_string(window) +
              " but the network is at window " + std::to_string(net.window_index());
    return msg::STEP_HANDLER_FAILED;
  }
  if (static_cast<int64_t>(duration_ns) != window_ns()) {
    *detail = "brain: window " + std::to_string(window) + " is " + std::to_string(duration_ns) +
              " ns long, but the brain config makes windows of " + std::to_string(window_ns()) +
              " ns (simulation.steps_per_window x h_ms); the experiment's window_us must match";
    return msg::STEP_HANDLER_FAILED;
  }
  // Validate every device before applying any, so that a refused input changes nothing.
  for (const msg::DeviceRates& d : in.devices()) {
    const int dev = net.FindPoisson(d.device());
    if (dev < 0) {
      *detail = "brain: BrainInput of window " + std::to_string(window) + " names device '" +
                d.device() + "', which the network does not have";
      return msg::STEP_HANDLER_FAILED;
    }
    const auto n = net.poisson(dev).rate_Hz.size();
    if (d.rates_hz().size() != n) {
      *detail = "brain: device '" + d.device() + "' of window " + std::to_string(window) + " has " +
                std::to_string(d.rates_hz().size()) + " rates, expected " + std::to_string(n);
      return msg::STEP_HANDLER_FAILED;
    }
    for (std::size_t i = 0; i < n; ++i) {
      const double r = d.rates_hz()[i];
      if (!(r >= 0.0 && r <= 1e6)) {
        *detail = "brain: device '" + d.device() + "' source " + std::to_string(i) + " of window " +
                  std::to_string(window) + ": rate " + std::to_string(r) +
                  " Hz is outside [0, 1e6]";
        return msg::STEP_HANDLER_FAILED;
      }
    }
  }
  for (const msg::DeviceRates& d : in.devices())
    net.SetPoissonRates(net.FindPoisson(d.device()), d.rates_hz());
  const int64_t first_tick = static_cast<int64_t>(window) * steps;
  for (const msg::InjectedSpike& s : in.spikes()) {
    if (s.tick() >= steps ||
        !net.InjectSpike(s.pop(), static_cast<int>(s.index()), first_tick + s.tick() + 1)) {
      *detail = "brain: injected spike (tick " + std::to_string(s.tick()) + ", pop " +
                std::to_string(s.pop()) + ", index " + std::to_string(s.index()) + ") of window " +
                std::to_string(window) +
                " refused: the tick must be < steps per window, the target a parrot population, "
                "the index in range, and the injection queue not full";
      return msg::STEP_HANDLER_FAILED;
    }
  }

  net.AdvanceWindow();

  auto& pops = out->populations();
  if (pops.size() != population_names_.size()) {
    pops.resize(population_names_.size());
    for (std::size_t p = 0; p < pops.size(); ++p) {
      pops[p].population(population_names_[p]);
      pops[p].pop(static_cast<uint16_t>(p));
      pops[p].size(static_cast<uint32_t>(network_->population(static_cast<int>(p)).size()));
    }
  }
  for (auto& p : pops) {
    p.tick().clear();
    p.index().clear();
    p.multiplicity().clear();
  }
  for (const SpikeRecord& s : net.window_spikes()) {
    auto& p = pops[s.pop];
    p.tick().push_back(static_cast<uint32_t>(s.tick - 1 - first_tick));
    p.index().push_back(s.index);
    p.multiplicity().push_back(s.multiplicity);
  }
  if (out->readout_names().size() != net.spec().readouts.size()) {
    out->readout_names().clear();
    for (const ReadoutSpec& r : net.spec().readouts) out->readout_names().push_back(r.name);
  }
  const auto values = net.readouts();
  out->readout_values().assign(values.begin(), values.end());
  out->steps(static_cast<uint32_t>(steps));
  out->stat_names().clear();
  out->stat_values().clear();
  if (in.weight_stats()) AppendWeightStats(out);
  return msg::STEP_OK;
}

void BrainService::AppendWeightStats(msg::BrainOutput* out) const {
  const Network& net = *network_;
  for (int j = 0; j < net.num_projections(); ++j) {
    const Projection& proj = net.projection(j);
    if (proj.spec.plasticity == PlasticityKind::kNone) continue;
    std::string base = "w_";
    for (char c : proj.spec.name)
      if (c != '_') base += c;
    const int half = net.population(proj.spec.post).size() / 2;
    const std::span<const double> w = net.weights(j);
    double sum[2] = {0, 0}, lo[2] = {1e300, 1e300}, hi[2] = {-1e300, -1e300};
    int64_t n[2] = {0, 0};
    for (std::size_t e = 0; e < w.size(); ++e) {
      const int g = proj.post[e] < half ? 0 : 1;
      sum[g] += w[e];
      lo[g] = std::min(lo[g], w[e]);
      hi[g] = std::max(hi[g], w[e]);
      ++n[g];
    }
    for (int g = 0; g < 2; ++g) {
      if (n[g] == 0) continue;
      const std::string prefix = base + (g == 0 ? "_ag_" : "_an_");
      out->stat_names().push_back(prefix + "mean");
      out->stat_values().push_back(sum[g] / static_cast<double>(n[g]));
      out->stat_names().push_back(prefix + "min");
      out->stat_values().push_back(lo[g]);
      out->stat_names().push_back(prefix + "max");
      out->stat_values().push_back(hi[g]);
    }
  }
}

void BrainService::WriteWeights(const std::filesystem::path& dir) const {
  const Network& net = *network_;
  nlohmann::json index = nlohmann::json::array();
  for (int j = 0; j < net.num_projections(); ++j) {
    const Projection& proj = net.projection(j);
    if (proj.spec.plasticity == PlasticityKind::kNone) continue;
    const std::string file = "weights_" + proj.spec.name + ".bin";
    const std::span<const double> w = net.weights(j);
    WriteFileChecked(dir / file, std::string_view(reinterpret_cast<const char*>(w.data()),
                                                  w.size() * sizeof(double)));
    index.push_back({{"projection", proj.spec.name},
                     {"file", file},
                     {"format", "float64 little-endian, CSR order (row = presynaptic neuron)"},
                     {"pre", net.population(proj.spec.pre).name()},
                     {"post", net.population(proj.spec.post).name()},
                     {"n_pre", net.population(proj.spec.pre).size()},
                     {"n_post", net.population(proj.spec.post).size()},
                     {"count", proj.Count()},
                     {"unit", "nS"}});
  }
  WriteFileChecked(dir / "weights.json", index.dump(2) + "\n");
}

}  // namespace vorloop::brain
