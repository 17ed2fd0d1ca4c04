#include "orchestrator/experiments/experiments.h"

#include <stdexcept>

namespace vorloop::orchestrator {

std::vector<std::unique_ptr<RunObserver>> MakeObservers(RunContext& ctx, bool resume) {
  std::vector<std::unique_ptr<RunObserver>> out;
  if (ctx.config.kind == "rvor")
    out.push_back(MakeRvorObserver(ctx, resume));
  else if (ctx.config.kind == "tracking")
    out.push_back(MakeTrackingObserver(ctx, resume));
  else
    throw std::runtime_error("unknown experiment kind '" + ctx.config.kind + "'");
  return out;
}

}  // namespace vorloop::orchestrator
