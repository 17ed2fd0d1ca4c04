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

#include <atomic>
#include <chrono>
#include <filesystem>
#include <mutex>
#include <string>
#include <thread>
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

/// Removes the dead port files of DDS domain `domain_id` (ports 7400 + 250 * domain_id ... + 249):
/// those whose "_el" and "_sl" nobody locks and that no process other than this one maps, with
/// their lock files and "sem.<port>_mutex". For a process that owns its domain (a test process
/// whose domain comes from its pid): the ports that its own writers re-created for a killed
/// listener have no lock file to prove whose they are, and only the domain says they are its
/// own. Call it after this process's participants are deleted. Returns the names removed.
std::vector<std::string> RemoveDeadDomainPorts(int domain_id,
                                               const std::filesystem::path& shm_dir = "/dev/shm");

/// Every Fast DDS file in `shm_dir` that nobody uses any more, whoever left it: a segment or port
/// whose "_el" and "_sl" (if any) are locked by no process and that no process maps (this one
/// included), with those lock files and, for a port, its "sem.<port>_mutex"; and a lock file or
/// port semaphore whose segment or port is gone, if unlocked. Only looks (reads /proc/locks,
/// /proc/*/maps and `shm_dir`; takes no lock, removes nothing): it is the leftover check of the
/// tests (tests/faults/shm_check.cpp), not a clean-up, because a participant between creating its
/// "_el" and locking it looks dead for that moment; a caller that judges looks twice.
std::vector<ShmFile> DeadShmFiles(const std::filesystem::path& shm_dir = "/dev/shm");

/// Records what processes own while they live, for a clean-up after them whichever way they end
/// (a test's peers: killed by the test, or by SIGTERM from ChildProcess's destructor): a thread
/// polls OwnedShmFiles() of every added process every `period` until it has exited (through a
/// pidfd of its own, so a reused pid is never looked at). RemoveDead() then stops the thread and
/// calls RemoveDeadShmFiles() on the union. Threads: Add() and RemoveDead() from any one thread.
class ShmOwnerWatch {
 public:
  explicit ShmOwnerWatch(std::filesystem::path shm_dir = "/dev/shm",
                         std::chrono::milliseconds period = std::chrono::milliseconds(20));
  ~ShmOwnerWatch();
  ShmOwnerWatch(const ShmOwnerWatch&) = delete;
  ShmOwnerWatch& operator=(const ShmOwnerWatch&) = delete;

  /// Watches `pid` (a child of this process, or any process this user may pidfd_open) from now on.
  void Add(pid_t pid);
  /// Stops watching; removes the recorded files that are dead (RemoveDeadShmFiles). Call it
  /// after the watched processes have ended and this process's own participants are deleted.
  std::vector<std::string> RemoveDead();

 private:
  struct Watched {
    pid_t pid;
    int pidfd;
  };
  void Loop();
  void Poll();
  void Record(const std::vector<ShmFile>& files);  // with mu_ held

  const std::filesystem::path dir_;
  const std::chrono::milliseconds period_;
  std::mutex mu_;
  std::vector<Watched> watched_;  // guarded by mu_
  std::vector<ShmFile> owned_;    // guarded by mu_; each (name, inode) once
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

}  // namespace vorloop::transport
