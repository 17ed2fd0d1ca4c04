// Removes what Fast DDS's shared-memory transport leaves in /dev/shm when one of its processes is
// killed (kill -9, a crash): the dead process never unlinks its segment, and the ports it had
// open keep a reference that nobody releases, so about 12 MB per killed server would stay behind.
// The clean-up tests what `fastdds shm clean` tests (a segment or port whose "_el" lock file is no
// longer locked belongs to nobody) and, for the port files of one domain, whether any process
// still maps them (/proc/<pid>/maps, by device and inode; this process's own mappings do not
// count: Fast DDS keeps opened ports mapped until exit).
//
// Call it only after this process's own participants are deleted, and create no participant of
// that domain afterwards. Files of live processes are
// never touched, as far as /proc tells: a process whose maps cannot be read (another user's, a
// non-dumpable one) is assumed not to use this run's domain.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

namespace vorloop::transport {

/// Removes the dead Fast DDS files in `shm_dir` (normally /dev/shm): zombie segments and ports
/// of any domain, and the unmapped port files of domain `domain_id` (RTPS ports 7400 + 250 *
/// domain .. + 249). Returns the names of the files removed.
std::vector<std::string> RemoveDeadShmFiles(int domain_id,
                                            const std::filesystem::path& shm_dir = "/dev/shm");

}  // namespace vorloop::transport
