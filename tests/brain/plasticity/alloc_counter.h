// Counts calls of the global operator new while enabled (replacement in alloc_counter.cpp; kept in
// its own translation unit so that the compiler never sees new and free side by side).
#pragma once

#include <atomic>

namespace vorloop::brain::testing {
extern std::atomic<bool> g_count_allocations;
extern std::atomic<long> g_allocations;
}  // namespace vorloop::brain::testing
