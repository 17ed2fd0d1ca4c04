// Counting replacement of the global operator new, for allocation-free hot-path tests.
#pragma once

#include <atomic>
#include <cstdint>

namespace vorloop::test {

/// While armed, every global operator new (scalar and array forms) increments the count.
extern std::atomic<bool> g_count_allocations;
extern std::atomic<int64_t> g_allocations;

}  // namespace vorloop::test
