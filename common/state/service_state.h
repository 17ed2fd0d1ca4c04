// Saving and loading the state of an engine service (BrainService, BodyService: any type with
// SaveState(StateWriter&) const, LoadState(StateReader&) and next_window()), the same way for a
// server process (the step protocol's save_state/load_state) and for an in-process link.
#pragma once

#include <cstdint>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

#include "common/state/state_io.h"

namespace vorloop::state {

template <class Service>
std::vector<uint8_t> SaveServiceState(const Service& service) {
  StateWriter w;
  service.SaveState(w);
  return w.Take();
}

/// Loads `bytes` into `service`, which must then expect `window`. A state that does not parse,
/// has trailing bytes or resumes at another window is refused (StateError / runtime_error, named
/// after `what`) and the service keeps its previous state.
template <class Service>
void LoadServiceState(Service& service, std::span<const uint8_t> bytes, uint64_t window,
                      const std::string& what) {
  const std::vector<uint8_t> previous = SaveServiceState(service);
  StateReader r(bytes, what);
  service.LoadState(r);  // validates everything before it commits (throws with the field)
  try {
    r.ExpectEnd();
    if (service.next_window() != window)
      throw std::runtime_error(what + ": the state resumes at window " +
                               std::to_string(service.next_window()) + ", expected window " +
                               std::to_string(window));
  } catch (...) {
    StateReader back(previous, what + " (previous state)");
    service.LoadState(back);
    throw;
  }
}

}  // namespace vorloop::state
