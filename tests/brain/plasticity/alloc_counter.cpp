#include "tests/brain/plasticity/alloc_counter.h"

#include <cstdlib>
#include <new>

namespace vorloop::brain::testing {
std::atomic<bool> g_count_allocations{false};
std::atomic<long> g_allocations{0};
}  // namespace vorloop::brain::testing

void* operator new(std::size_t n) {
  if (vorloop::brain::testing::g_count_allocations.load(std::memory_order_relaxed)) {
    vorloop::brain::testing::g_allocations.fetch_add(1);
  }
  if (void* p = std::malloc(n == 0 ? 1 : n)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) { return operator new(n); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
