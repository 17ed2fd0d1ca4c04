#include "common/heap.h"

#include <malloc.h>

namespace vorloop {

void KeepFreedMemory() {
  // Setting either threshold switches off glibc's dynamic adjustment of both. mallopt returns 0
  // for a value out of range; these are within (32 MiB is DEFAULT_MMAP_THRESHOLD_MAX on 64 bits).
  mallopt(M_MMAP_THRESHOLD, 32 << 20);
  mallopt(M_TRIM_THRESHOLD, 256 << 20);
}

}  // namespace vorloop
