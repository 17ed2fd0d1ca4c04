// Offline runs of the brain engine without DDS (the `brain_server --offline` mode).
//
//   brain_server --offline --config FILE --out DIR [--seed N] [--duration-s S]
//                [--rates FILE.csv] [--spikes FILE.csv] [--drive open-loop-vor]
//                [--record-v POP:INDEX,...] [--quiet]
//
// Inputs: a rates CSV (header = device channel names "<device>_<index>", one row per window;
// absent channels are 0 Hz; after the last row the last rates are held) and/or an injected-spikes
// CSV (header time_ms,population,index; parrot populations only, times on the h grid), or the
// open-loop VOR drive (head p_h = -0.8 sin 2 pi t, v_h = dp_h/dt, eye at rest; MF/CF rates from the
// transfer-function library, sampled like the closed loop at T_n + 9 ms and applied in window n+1).
// Outputs in DIR: spikes.csv, spikes.bin, rates.csv, vm.csv (with --record-v), weights_pfpc.bin /
// weights_mfvn.bin (plastic projections) and summary.json (formats in docs/brain.md).
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <ostream>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

#include "brain_server/network.h"

namespace vorloop::brain {

struct OfflineOptions {
  std::filesystem::path config;
  std::filesystem::path out_dir;
  std::optional<uint64_t> seed;
  std::optional<double> duration_s;
  std::filesystem::path rates_csv;
  std::filesystem::path spikes_csv;
  std::string drive;     ///< "" or "open-loop-vor"
  std::string record_v;  ///< "POP:INDEX,POP:INDEX"
  bool write_spikes_csv{true};
  bool progress{true};
};

/// Parses the command line (after the program name). Returns "" on success, else the error.
std::string ParseOfflineArgs(const std::vector<std::string>& args, OfflineOptions* options);

/// Writes the start-up report: neuron and synapse counts per population and projection
/// (docs/model.md §2.1, §4.1). Inline, so that the serve mode (vorloop::brain_service) prints it
/// too without linking this offline driver and, through it, the transfer-function library.
inline void PrintNetworkSummary(const Network& net, std::ostream& out) {
  const NetworkSpec& spec = net.spec();
  out << "brain: " << net.num_neurons() << " neurons, " << net.num_synapses()
      << " synapses, h = " << spec.h_ms << " ms, " << spec.steps_per_window
      << " steps/window, seed " << spec.seed << "\n";
  for (int p = 0; p < net.num_populations(); ++p) {
    out << "  population " << net.population(p).name() << ": " << net.population(p).size() << " "
        << NeuronModelName(net.population(p).model()) << "\n";
  }
  for (int j = 0; j < net.num_projections(); ++j) {
    const Projection& pr = net.projection(j);
    out << "  projection " << pr.spec.name << " (" << spec.populations[pr.spec.pre].name << " -> "
        << spec.populations[pr.spec.post].name << "): " << pr.Count() << " synapses\n";
  }
}

/// Runs the offline simulation. All user errors (config, CSV, options) are reported on `err` with
/// file/line/field and give exit code 2; I/O failures give 3; success 0.
int RunOffline(const OfflineOptions& options, std::ostream& out, std::ostream& err);

/// MF (100) and CF (200) Poisson rates of the open-loop VOR drive for window w (window_ms long):
/// 0 Hz in window 0 (docs/model.md §1.2), else the transfer functions of cycle w-1 evaluated on the
/// head state p_h = -0.8 sin 2 pi t, v_h = dp_h/dt at t = T_{w-1} + 9 ms (docs/model.md §7.5) with
/// the eye at rest. Returns false (and leaves the spans untouched) unless the spans hold 100 and
/// 200 rates.
bool OpenLoopVorRates(int64_t w, double window_ms, std::span<double> mf_hz,
                      std::span<double> cf_hz);

/// A user error in the offline mode's inputs (CSV, options): exit code 2.
class InputError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Rates per window of --rates: rows[w][channel] for every device channel of the network (the
/// channels of all Poisson devices, concatenated in device order).
struct RatesTable {
  std::vector<std::vector<double>> rows;
};

/// One spike of --spikes: parrot `index` of population `pop` emits at the end of step `tick`.
struct Injected {
  int64_t tick;
  int pop;
  int index;
  int line;  ///< in the spikes CSV
};

/// The --rates CSV (header: channel names "<device>_<i>", each at most once; a UTF-8 byte order
/// mark is ignored). Throws InputError "file:line: field '...': ...".
RatesTable ReadRatesCsv(const std::filesystem::path& file, const Network& net);
/// The --spikes CSV (header time_ms,population,index), sorted by tick. Throws InputError.
std::vector<Injected> ReadSpikesCsv(const std::filesystem::path& file, const Network& net);

/// Usage text of the offline mode.
const char* OfflineUsage();

}  // namespace vorloop::brain
