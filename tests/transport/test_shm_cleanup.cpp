// The clean-up of a killed server's shared memory (shm_cleanup.h) on files laid out as Fast DDS
// lays them out, in a directory of the test: what a process owns is what it holds the "_el" (or
// "_sl") flock of; only such files of this run's dead processes are ever removed. The e2e proof
// with real servers is the kill9_* cases of the fault matrix and
// Faults.KillNineCleanUpLeavesARunOnAnotherDomainAlone (tests/e2e/test_faults.cpp).
#include <gtest/gtest.h>

#include <fcntl.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/mman.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "common/transport/shm_cleanup.h"

namespace vorloop::transport {
namespace {

namespace fs = std::filesystem;

fs::path FreshDir() {
  const fs::path d = fs::temp_directory_path() / ("vl_shm_cleanup_" + std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

void Touch(const fs::path& p, std::size_t size = 64) { std::ofstream(p) << std::string(size, 'x'); }

/// A process that holds an exclusive flock on each of `locks` and maps each of `maps`, until
/// killed (its pid; the parent waits until it holds them).
pid_t Holder(const std::vector<fs::path>& locks, const std::vector<fs::path>& maps = {}) {
  int ready[2];
  if (::pipe(ready) != 0) return -1;
  const pid_t pid = ::fork();
  if (pid == 0) {
    for (const fs::path& p : locks) {
      const int fd = ::open(p.c_str(), O_RDONLY);
      if (fd < 0 || ::flock(fd, LOCK_EX | LOCK_NB) != 0) ::_exit(1);
    }
    for (const fs::path& p : maps) {
      const int fd = ::open(p.c_str(), O_RDWR);
      if (fd < 0 || ::mmap(nullptr, 64, PROT_READ, MAP_SHARED, fd, 0) == MAP_FAILED) ::_exit(1);
    }
    const char c = 1;
    if (::write(ready[1], &c, 1) != 1) ::_exit(1);
    for (;;) ::pause();
  }
  ::close(ready[1]);
  char c = 0;
  const bool ok = ::read(ready[0], &c, 1) == 1;
  ::close(ready[0]);
  return ok ? pid : -1;
}

void Kill(pid_t pid) {
  ::kill(pid, SIGKILL);
  ::waitpid(pid, nullptr, 0);
}

bool Has(const std::vector<std::string>& v, const std::string& s) {
  return std::find(v.begin(), v.end(), s) != v.end();
}

TEST(ShmCleanup, RemovesWhatADeadProcessOwnedAndNothingElse) {
  const fs::path d = FreshDir();
  // Ours: a segment and a listening port of the process that will be killed.
  for (const char* n : {"fastrtps_00000000000000aa", "fastrtps_port7411"}) {
    Touch(d / n);
    Touch(d / (std::string(n) + "_el"), 0);
  }
  Touch(d / "sem.fastrtps_port7411_mutex");
  // Another run's leftovers that look just as dead (their "_el" locked by nobody), and a file of
  // another run whose lock is not taken yet (a participant between open and flock).
  for (const char* n : {"fastrtps_00000000000000bb", "fastrtps_port7661"}) {
    Touch(d / n);
    Touch(d / (std::string(n) + "_el"), 0);
  }
  Touch(d / "sem.fastrtps_port7661_mutex");

  const pid_t server = Holder({d / "fastrtps_00000000000000aa_el", d / "fastrtps_port7411_el"});
  ASSERT_GT(server, 0);
  const std::vector<ShmFile> owned = OwnedShmFiles(server, d);
  ASSERT_EQ(owned.size(), 4u);  // the two files and their lock files
  // While it lives nothing is removed.
  EXPECT_TRUE(RemoveDeadShmFiles(owned, d).empty());
  Kill(server);

  const std::vector<std::string> removed = RemoveDeadShmFiles(owned, d);
  for (const char* n :
       {"fastrtps_00000000000000aa", "fastrtps_00000000000000aa_el", "fastrtps_port7411",
        "fastrtps_port7411_el", "sem.fastrtps_port7411_mutex"}) {
    EXPECT_TRUE(Has(removed, n)) << n;
    EXPECT_FALSE(fs::exists(d / n)) << n;
  }
  EXPECT_EQ(removed.size(), 5u);
  for (const char* n : {"fastrtps_00000000000000bb", "fastrtps_00000000000000bb_el",
                        "fastrtps_port7661", "fastrtps_port7661_el", "sem.fastrtps_port7661_mutex"})
    EXPECT_TRUE(fs::exists(d / n)) << "another run's file was removed: " << n;
  fs::remove_all(d);
}

TEST(ShmCleanup, KeepsFilesThatAreOwnedAgainReplacedOrStillMapped) {
  const fs::path d = FreshDir();
  for (const char* n : {"fastrtps_00000000000000aa", "fastrtps_port7411", "fastrtps_port7412",
                        "fastrtps_port7650"}) {
    Touch(d / n);
    Touch(d / (std::string(n) + (std::string(n) == "fastrtps_port7650" ? "_sl" : "_el")), 0);
  }
  const pid_t dead = Holder({d / "fastrtps_00000000000000aa_el", d / "fastrtps_port7411_el",
                             d / "fastrtps_port7412_el", d / "fastrtps_port7650_sl"});
  ASSERT_GT(dead, 0);
  const std::vector<ShmFile> owned = OwnedShmFiles(dead, d);
  ASSERT_EQ(owned.size(), 8u);
  Kill(dead);
  // The segment's name now belongs to a new file (another participant's); port 7411 is listened
  // on again; port 7412 is mapped by a live writer; the shared discovery port 7650 has another
  // listener.
  Touch(d / "new_segment");  // exists next to the old one: another inode
  fs::rename(d / "new_segment", d / "fastrtps_00000000000000aa");
  const pid_t live =
      Holder({d / "fastrtps_port7411_el", d / "fastrtps_port7650_sl"}, {d / "fastrtps_port7412"});
  ASSERT_GT(live, 0);
  EXPECT_TRUE(RemoveDeadShmFiles(owned, d).empty());
  Kill(live);
  // Once nobody uses them, the ports of the dead process go (the new segment is not its file).
  const std::vector<std::string> removed = RemoveDeadShmFiles(owned, d);
  EXPECT_TRUE(Has(removed, "fastrtps_port7411"));
  EXPECT_TRUE(Has(removed, "fastrtps_port7412"));
  EXPECT_TRUE(Has(removed, "fastrtps_port7650"));
  EXPECT_FALSE(Has(removed, "fastrtps_00000000000000aa"));
  EXPECT_TRUE(fs::exists(d / "fastrtps_00000000000000aa"));
  fs::remove_all(d);
}

TEST(ShmCleanup, RemovesTheLockFileOfADeadListenerWhosePortIsGone) {
  const fs::path d = FreshDir();
  Touch(d / "fastrtps_port7411");
  Touch(d / "fastrtps_port7411_el", 0);
  const pid_t dead = Holder({d / "fastrtps_port7411_el"});
  ASSERT_GT(dead, 0);
  const std::vector<ShmFile> owned = OwnedShmFiles(dead, d);
  Kill(dead);
  // The last writer unlinked the port file (Fast DDS does); the dead listener's lock file stays.
  fs::remove(d / "fastrtps_port7411");
  const std::vector<std::string> removed = RemoveDeadShmFiles(owned, d);
  EXPECT_TRUE(Has(removed, "fastrtps_port7411_el"));
  EXPECT_TRUE(fs::is_empty(d));
  fs::remove_all(d);
}

TEST(ShmCleanup, DeadFilesAreThoseNobodyLocksOrMaps) {
  const fs::path d = FreshDir();
  // Dead: a segment and a port whose "_el" nobody holds, with the port's semaphore; a lock file
  // and a semaphore whose segment or port is gone.
  for (const char* n : {"fastrtps_00000000000000aa", "fastrtps_port7411", "fastrtps_port7412",
                        "fastrtps_port7413", "fastrtps_00000000000000cc"}) {
    Touch(d / n);
    Touch(d / (std::string(n) + "_el"), 0);
  }
  Touch(d / "sem.fastrtps_port7411_mutex");
  Touch(d / "fastrtps_00000000000000dd_el", 0);
  Touch(d / "sem.fastrtps_port7999_mutex");
  Touch(d / "not_fast_dds");
  // Alive: port 7412's listener holds its "_el", port 7413 is mapped by a writer, and segment
  // cc's "_el" is held by its owner.
  const pid_t live = Holder({d / "fastrtps_port7412_el", d / "fastrtps_00000000000000cc_el"},
                            {d / "fastrtps_port7413"});
  ASSERT_GT(live, 0);
  std::vector<std::string> dead;
  for (const ShmFile& f : DeadShmFiles(d)) dead.push_back(f.name);
  std::sort(dead.begin(), dead.end());
  const std::vector<std::string> expected = {
      "fastrtps_00000000000000aa",  "fastrtps_00000000000000aa_el", "fastrtps_00000000000000dd_el",
      "fastrtps_port7411",          "fastrtps_port7411_el",         "sem.fastrtps_port7411_mutex",
      "sem.fastrtps_port7999_mutex"};
  EXPECT_EQ(dead, expected);
  EXPECT_TRUE(fs::exists(d / "fastrtps_00000000000000aa")) << "DeadShmFiles removed a file";
  Kill(live);
  // Once the holder is gone, its files are dead too.
  dead.clear();
  for (const ShmFile& f : DeadShmFiles(d)) dead.push_back(f.name);
  EXPECT_TRUE(Has(dead, "fastrtps_port7412"));
  EXPECT_TRUE(Has(dead, "fastrtps_port7413"));
  EXPECT_TRUE(Has(dead, "fastrtps_00000000000000cc_el"));
  fs::remove_all(d);
}

TEST(ShmCleanup, OwnerWatchCleansUpAfterAProcessThatTookItsFilesAfterItWasAdded) {
  const fs::path d = FreshDir();
  for (const char* n : {"fastrtps_00000000000000aa", "fastrtps_port7411"}) {
    Touch(d / n);
    Touch(d / (std::string(n) + "_el"), 0);
  }
  Touch(d / "fastrtps_00000000000000bb");  // another's dead segment: never recorded
  Touch(d / "fastrtps_00000000000000bb_el", 0);
  ShmOwnerWatch watch(d, std::chrono::milliseconds(5));
  // A process that takes its locks only after it was added (as a peer creates its participant
  // after it started), lives a while and is killed.
  // The paths are made before fork: the watch's thread may hold malloc's lock at the fork.
  const std::string locks[] = {(d / "fastrtps_00000000000000aa_el").string(),
                               (d / "fastrtps_port7411_el").string()};
  int go[2];
  ASSERT_EQ(::pipe(go), 0);
  const pid_t pid = ::fork();
  if (pid == 0) {
    char c = 0;
    if (::read(go[0], &c, 1) != 1) ::_exit(1);
    for (const std::string& p : locks) {
      const int fd = ::open(p.c_str(), O_RDONLY);
      if (fd < 0 || ::flock(fd, LOCK_EX | LOCK_NB) != 0) ::_exit(1);
    }
    for (;;) ::pause();
  }
  watch.Add(pid);
  const char c = 1;
  ASSERT_EQ(::write(go[1], &c, 1), 1);
  for (int i = 0; i < 200 && OwnedShmFiles(pid, d).size() < 4; ++i) ::usleep(5000);
  ASSERT_EQ(OwnedShmFiles(pid, d).size(), 4u);
  ::usleep(50000);  // several polls of the watch
  Kill(pid);
  const std::vector<std::string> removed = watch.RemoveDead();
  for (const char* n : {"fastrtps_00000000000000aa", "fastrtps_00000000000000aa_el",
                        "fastrtps_port7411", "fastrtps_port7411_el"})
    EXPECT_TRUE(Has(removed, n)) << n;
  EXPECT_EQ(removed.size(), 4u);
  EXPECT_TRUE(fs::exists(d / "fastrtps_00000000000000bb"));
  ::close(go[0]);
  ::close(go[1]);
  fs::remove_all(d);
}

TEST(ShmCleanup, DeadPortsOfADomainGoAndLivePortsAndOtherDomainsStay) {
  const fs::path d = FreshDir();
  // Domain 5: ports 8650..8899. Dead: 8650 (no lock file at all: re-created by a writer) and
  // 8660 (its "_el" unlocked). Alive: 8662 (listened on), 8663 (mapped by a writer). Domain 6's
  // dead port 8900 and a segment are not ports of domain 5.
  for (const char* n : {"fastrtps_port8650", "fastrtps_port8660", "fastrtps_port8662",
                        "fastrtps_port8663", "fastrtps_port8900", "fastrtps_00000000000000aa"}) {
    Touch(d / n);
    Touch(d / ("sem." + std::string(n) + "_mutex"));
  }
  Touch(d / "fastrtps_port8660_el", 0);
  Touch(d / "fastrtps_port8662_el", 0);
  const pid_t live = Holder({d / "fastrtps_port8662_el"}, {d / "fastrtps_port8663"});
  ASSERT_GT(live, 0);
  std::vector<std::string> removed = RemoveDeadDomainPorts(5, d);
  std::sort(removed.begin(), removed.end());
  const std::vector<std::string> expected = {"fastrtps_port8650", "fastrtps_port8660",
                                             "fastrtps_port8660_el", "sem.fastrtps_port8650_mutex",
                                             "sem.fastrtps_port8660_mutex"};
  EXPECT_EQ(removed, expected);
  for (const char* n :
       {"fastrtps_port8662", "fastrtps_port8663", "fastrtps_port8900", "fastrtps_00000000000000aa"})
    EXPECT_TRUE(fs::exists(d / n)) << n;
  Kill(live);
  fs::remove_all(d);
}

}  // namespace
}  // namespace vorloop::transport
