// Transparent huge pages for the brain's heap. The per-synapse arrays of a large network are
// hundreds of MB to GB, filled and then read in random order: with 4 KiB pages, building the
// 100x network (43 M synapses, 2.2 GB) spent 4.0-4.7 s in page faults and 4.1 s of user time,
// mostly TLB misses of the scattered CSR writes; with 2 MiB pages 2.6-4.5 s and 0.9 s
// (docs/brain.md, "Huge pages"). Results do not depend on it (same raster, weight and state
// hashes).
//
// On this kernel configuration (transparent_hugepage/enabled = madvise) a region gets huge pages
// only if it is madvise(MADV_HUGEPAGE)d, which glibc's malloc does for its own mappings when the
// tunable glibc.malloc.hugetlb=1 is set (glibc >= 2.35). Tunables are read only when a process
// starts, so the process re-executes itself once with the tunable added.
#pragma once

#include <optional>
#include <string>

namespace vorloop::brain {

/// The decision of ReexecWithHugePageHeap: the GLIBC_TUNABLES value to re-execute with, or nullopt
/// to run on as is. `tunables`: the current GLIBC_TUNABLES (nullptr if unset); `thp_mode`: the
/// first line of /sys/kernel/mm/transparent_hugepage/enabled ("" if unreadable); `switch_off`:
/// VL_HUGE_PAGES (nullptr if unset; "0" switches it off).
std::optional<std::string> HugePageTunables(const char* tunables, const std::string& thp_mode,
                                            const char* switch_off);

/// [main, first thing, before any thread or allocation that matters] If the kernel gives huge
/// pages only on request ("[madvise]") and GLIBC_TUNABLES has no glibc.malloc.hugetlb, adds
/// glibc.malloc.hugetlb=1 to GLIBC_TUNABLES and re-executes this program (same pid, arguments
/// and environment otherwise). Returns without doing anything if the tunable is already there,
/// if the kernel mode is "always" or "never", or if VL_HUGE_PAGES=0 is set; returns after
/// a failed execv (the program then simply runs with 4 KiB pages).
void ReexecWithHugePageHeap(char** argv);

}  // namespace vorloop::brain
