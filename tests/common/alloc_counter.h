// Allocation counting for the "no allocation in the loop" tests: linking the
// vorloop::test_alloc_counter library replaces the global operator new (every form: scalar and
// array, nothrow, aligned) by a counting one over malloc/free, for the whole test binary and the
// plugins it loads (the executable's definition interposes libstdc++'s).
//
//   vorloop::test::CountAllocations(true);   // count from 0
//   loop();
//   vorloop::test::CountAllocations(false);
//   EXPECT_EQ(vorloop::test::AllocationCount(), 0);
//
// Threads: the counter is atomic and counts the allocations of every thread while it is on.
#pragma once

#include <cstdint>

namespace vorloop::test {

/// on = true: resets the count to 0 and starts counting; on = false: stops (the count is kept).
void CountAllocations(bool on);

/// Calls of any global operator new since the last CountAllocations(true).
int64_t AllocationCount();

/// Counts while in scope: CountAllocations(true) on construction, (false) on destruction.
class ScopedAllocationCount {
 public:
  ScopedAllocationCount() { CountAllocations(true); }
  ~ScopedAllocationCount() { CountAllocations(false); }
  ScopedAllocationCount(const ScopedAllocationCount&) = delete;
  ScopedAllocationCount& operator=(const ScopedAllocationCount&) = delete;
  int64_t count() const { return AllocationCount(); }
};

}  // namespace vorloop::test
