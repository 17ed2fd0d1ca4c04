// The experiments the orchestrator knows, by `experiment.kind`: each registers the observers
// that record and report a run. The loop itself (closed_loop.cpp) knows none of them.
//
//   rvor      the rotatory VOR (docs/model.md §8): cycles.csv, trials.csv, spikes.bin, VOR gain,
//             MAE and rates per trial, weight statistics, figures (rvor.cpp)
//   tracking  a joint following the velocity commands of its TFs, no brain needed (tracking.cpp)
#pragma once

#include <memory>
#include <vector>

#include "orchestrator/observer.h"

namespace vorloop::orchestrator {

/// The observers of `ctx.config.kind`. With `resume` they continue the files of the run
/// directory (their LoadState follows) instead of starting them. Throws std::runtime_error if the
/// participants lack what the experiment records (e.g. the r-VOR without a brain).
std::vector<std::unique_ptr<RunObserver>> MakeObservers(RunContext& ctx, bool resume);

std::unique_ptr<RunObserver> MakeRvorObserver(RunContext& ctx, bool resume);
std::unique_ptr<RunObserver> MakeTrackingObserver(RunContext& ctx, bool resume);

}  // namespace vorloop::orchestrator
