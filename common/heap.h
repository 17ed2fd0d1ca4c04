// The malloc settings of our processes (brain_server, body_server, orchestrator).
//
// glibc returns a freed block above its mmap threshold to the kernel at once, and raises the
// threshold only after such frees. So the first large buffers of a process (a checkpoint's 6 MB
// state: serialised, sent in 256 KiB chunks, reassembled) are fresh pages each time, and on the
// development VMs a fresh 4 KiB page costs about 9 us to fault in: 6 MiB took 13-15 ms, the same
// allocation from reused memory 0.1 ms (measured, docs/transport.md "Fresh pages for every
// checkpoint"). The first two checkpoints of a run took 68-83 ms against 14-20 ms for the later
// ones.
#pragma once

namespace vorloop {

/// [main, before any allocation that matters] Fixes the mmap threshold at 32 MiB (glibc's largest)
/// and the trim threshold at 256 MiB (mallopt), so that blocks up to 32 MiB come from the heap and
/// freed memory is kept for the next ones. Larger blocks (a 100x network's synapse arrays) are
/// still mapped and unmapped on their own. Costs up to the largest transient buffer in resident
/// memory that is not returned to the kernel. If glibc refused a setting the process runs on with
/// the defaults: nothing depends on it but speed.
void KeepFreedMemory();

}  // namespace vorloop
