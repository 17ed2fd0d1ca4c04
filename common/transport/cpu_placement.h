// CPU placement of a run's processes (Linux CPU affinity), opt-in through the experiment config's
// `placement:` section or `orchestrator run --cpus NAME=LIST` (docs/transport.md, "CPU placement").
//
// On a machine with few cores the scheduler moves the brain's compute thread, its Fast DDS
// receive thread and the orchestrator between the cores; pinning the brain alone to one core and
// the orchestrator and body to another keeps each wake-up on a warm core. Off by default: runs
// that share a machine (parameter sweeps) must not all pin themselves to the same cores.
//
// Threads: the functions only read or change the calling thread's (or a child's) mask; threads
// created afterwards inherit it.
#pragma once

#include <string>
#include <string_view>
#include <vector>

namespace vorloop::transport {

/// Parses a CPU list as taskset and /proc/self/status write it: "1", "0,2", "0-3", "0-1,4".
/// Returns "" and sets *cpus (sorted, no duplicates), or a message saying what was expected.
std::string ParseCpuList(std::string_view text, std::vector<int>* cpus);

/// "0-1,4" for {0, 1, 4}.
std::string FormatCpuList(const std::vector<int>& cpus);

/// The CPUs this process may run on (sched_getaffinity), sorted.
std::vector<int> AllowedCpus();

/// Returns "" if every CPU of `cpus` is in `allowed`, else a message naming the first that is
/// not and the allowed list.
std::string CheckCpusAllowed(const std::vector<int>& cpus, const std::vector<int>& allowed);

/// Restricts the calling thread (and the threads it creates later) to `cpus`. Returns "" or the
/// error of sched_setaffinity.
std::string PinCallingThread(const std::vector<int>& cpus);

}  // namespace vorloop::transport
