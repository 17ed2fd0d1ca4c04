// A separate TU so that the replaced operator new/delete are never inlined into callers.
#include "tests/body/alloc_counter.h"

#include <cstdlib>
#include <new>

namespace vorloop::test {
std::atomic<bool> g_count_allocations{false};
std::atomic<int64_t> g_allocations{0};
}  // namespace vorloop::test

void* operator new(size_t size) {
  if (vorloop::test::g_count_allocations.load(std::memory_order_relaxed)) {
    ++vorloop::test::g_allocations;
  }
  if (void* p = std::malloc(size == 0 ? 1 : size)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, size_t) noexcept { std::free(p); }
