// Description of a spiking network and its devices (what configs/brain/*.yaml contain), and the
// YAML reader. See docs/brain.md for the config reference; configs/brain/cerebellum.yaml is the
// spec default (model.md sections 1-4, 6.4, 6.5).
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "brain_server/neurons.h"
#include "common/config.h"

namespace vorloop::brain {

struct PfPcParams;
struct MfVnParams;

struct PopulationSpec {
  std::string name;
  NeuronModel model{NeuronModel::kParrot};
  int size{1};
  LifParams params;
};

enum class ConnectRule {
  kOneToOne,   ///< pre i -> post i (sizes must match)
  kAllToAll,   ///< every pre -> every post
  kMfWindow,   ///< MF i -> GrC block B_i = [c_i, c_i + block) (docs/model.md §4.2)
  kGocWindow,  ///< GoC i -> GrC flanks L_i and U_i (docs/model.md §4.2)
  /// every post neuron receives exactly `indegree` distinct pre neurons, drawn uniformly without
  /// replacement (NEST's fixed_indegree with allow_multapses = false); with indegree = n_pre the
  /// topology equals all_to_all
  kFixedIndegree,
};

/// Geometry of the MF->GrC / GoC->GrC windows (docs/model.md §4.2): c_i = round(n_post i / n_pre),
/// L_i = [max(0, c_i - flank), c_i), B_i = [c_i, c_i + block), U_i = [c_i + block, c_i + block +
/// flank) clipped to [0, n_post). B_i exists only if L_i is non-empty unless connect_mf0_to_grc.
struct WindowSpec {
  int block{20};
  int flank{40};
  bool connect_mf0_to_grc{false};
};

enum class PlasticityKind { kNone, kPfPc, kMfVn };

struct ProjectionSpec {
  std::string name;
  int pre{0};   ///< population index
  int post{0};  ///< population index
  ConnectRule rule{ConnectRule::kOneToOne};
  WindowSpec window;
  int indegree{0};  ///< kFixedIndegree only: pre neurons per post neuron, in [1, n_pre]
  Channel channel{Channel::kEx};
  double weight_lo_nS{0.0};  ///< weight ~ U[lo, hi) nS; constant if lo == hi (always >= 0)
  double weight_hi_nS{0.0};
  double delay_lo_ms{1.0};  ///< delay ~ U[lo, hi) ms, then D = floor(d / h + 0.5) steps
  double delay_hi_ms{1.0};
  PlasticityKind plasticity{PlasticityKind::kNone};
};

/// A bank of independent Poisson sources, one per neuron of `target` (a parrot population), each
/// feeding a relay parrot (relay_delay_ms) that projects to its target neuron (delay_ms)
/// (docs/model.md §4.1 E1/E2, 6.5). Rate CSV columns are named "<name>_<index>".
struct PoissonSpec {
  std::string name;
  int target{0};
  double relay_delay_ms{0.5};
  double delay_ms{1.0};
};

/// Population-rate read-out (docs/model.md §6.4): a current-based LIF (exponential current
/// tau_rise, membrane tau_fall, capacitance C_m, never spikes) fed by neurons [from, to) of
/// `source` with weight k_rate * unit_weight_pA and delay delay_ms. Its V (mV) is sampled at the
/// end of each window.
struct ReadoutSpec {
  std::string name;
  int source{0};
  int from{0};
  int to{0};
  double k_rate{0.2};
  double unit_weight_pA{5000.0};
  double tau_rise_ms{10.0};
  double tau_fall_ms{20.0};
  double C_m_pF{1000.0};
  double delay_ms{0.5};
};

struct NetworkSpec {
  double h_ms{0.5};
  int steps_per_window{20};
  int substeps{1};  ///< membrane steps per grid step (docs/model.md §3.6, "In vorloop")
  int threads{1};   ///< worker threads of the step loop (results are identical for any count)
  uint64_t seed{1};
  std::vector<PopulationSpec> populations;
  std::vector<ProjectionSpec> projections;
  std::vector<PoissonSpec> poisson;
  std::vector<ReadoutSpec> readouts;
  /// Parameters of the two plasticity rules (set when a projection uses them).
  std::shared_ptr<const PfPcParams> pfpc;
  std::shared_ptr<const MfVnParams> mfvn;

  /// Index of a population by name, or -1.
  int FindPopulation(const std::string& name) const;
};

/// Reads a network from the root mapping of a brain config. Throws vorloop::ConfigError naming
/// file:line, key, value and the expected range for every invalid or unknown entry.
NetworkSpec ReadNetworkSpec(const ConfigNode& root);
NetworkSpec LoadNetworkSpec(const std::filesystem::path& file);

/// Whether this build contains the plasticity component (brain_server/plasticity/).
bool PlasticityAvailable();

}  // namespace vorloop::brain
