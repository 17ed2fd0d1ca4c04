// A counting replacement of the global operator new (defined in alloc_counter.cpp, its own TU so
// that the compiler does not pair the inlined malloc with the library's delete).
#pragma once

#include <cstdint>

namespace vorloop::brain::testing {
/// Starts (true) or stops (false) counting; returns the count at the moment of the call.
void CountAllocations(bool on);
int64_t AllocationCount();
}  // namespace vorloop::brain::testing
