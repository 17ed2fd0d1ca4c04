// Removes what Fast DDS's shared-memory transport leaves in /dev/shm when one of its processes is
// killed (kill -9, a crash): the dead process never unlinks its segment, and the ports it had
// open keep a reference that nobody releases, so about 12 MB per killed server would stay behind.
//
// Only files that provably belonged to this run are touched. Fast DDS holds the flock of a
// segment's "_el" file for its owner's life and a port's "_el" for its listener's, so while the
// run's processes live, OwnedShmFiles() lists what each owns (from /proc/locks, by device and
// inode, without taking any lock itself). After a death, RemoveDeadShmFiles() removes those of
// the recorded files that are still the same files (same inode) and that nobody owns or uses any
// more. Files of other runs, other domains or other users are never candidates, whatever state
// they are in (the former clean-up did what `fastdds shm clean` does: any segment with an
// unlocked "_el", which races with a participant that is creating one, and probed each lock by
// taking it, which can make such a participant's own flock fail).
#pragma once

#include <sys/types.h>

#include <filesystem>
#include <string>
#include <vector>

namespace vorloop::transport {

/// A Fast DDS segment or port file ("fastrtps_<id>", "fastrtps_port<N>") by name and identity: a
/// name can be reused by a new file of another participant once the first one is unlinked.
struct ShmFile {
  std::string name;
  dev_t dev{};
  ino_t ino{};
};

/// The segments and ports in `shm_dir` (and those lock files themselves) whose "_el" lock
/// (exclusive owner or listener) or "_sl" lock (a listener sharing a port, e.g. the domain's
/// discovery port) process `pid` holds now. Reads /proc/locks and `shm_dir`; takes no lock.
std::vector<ShmFile> OwnedShmFiles(pid_t pid, const std::filesystem::path& shm_dir = "/dev/shm");

/// Removes, of `owned` (files this run's processes owned while they lived), every file that is
/// still the same file and is dead: its "_el" and "_sl" are locked by no process (any process,
/// this one included), and, for a port, no process other than this one maps it (a writer of another
/// participant keeps a port mapped; this process's own mappings do not count: Fast DDS keeps
/// opened ports mapped until exit). With the file go its "_el", "_sl" and, for a port, its
/// "sem.<port>_mutex". A recorded lock file whose segment or port is gone already is removed if
/// nobody holds it. Call it only after this process's own participants are deleted. Returns
/// the names of the files removed.
std::vector<std::string> RemoveDeadShmFiles(const std::vector<ShmFile>& owned,
                                            const std::filesystem::path& shm_dir = "/dev/shm");

}  // namespace vorloop::transport
