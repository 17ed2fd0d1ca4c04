#include "common/transport/shm_cleanup.h"

#include <sys/stat.h>
#include <sys/sysmacros.h>
#include <unistd.h>

#include <charconv>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <utility>

namespace vorloop::transport {
namespace {

namespace fs = std::filesystem;
using FileId = std::pair<dev_t, ino_t>;

bool StartsWith(const std::string& s, const std::string& p) { return s.rfind(p, 0) == 0; }
bool EndsWith(const std::string& s, const std::string& p) {
  return s.size() >= p.size() && s.compare(s.size() - p.size(), p.size(), p) == 0;
}

// "fe:00" (hex major:minor, as /proc/maps and /proc/locks write a device).
bool ParseDev(const std::string& s, dev_t* dev) {
  const std::size_t colon = s.find(':');
  if (colon == std::string::npos) return false;
  unsigned major = 0, minor = 0;
  if (std::from_chars(s.data(), s.data() + colon, major, 16).ec != std::errc()) return false;
  if (std::from_chars(s.data() + colon + 1, s.data() + s.size(), minor, 16).ec != std::errc())
    return false;
  *dev = makedev(major, minor);
  return true;
}

// Every flock/POSIX lock of the machine as (device, inode) -> holder pids, from /proc/locks:
//   "1: FLOCK  ADVISORY  WRITE 23554 fe:00:10955193 0 EOF" (waiters, "1: -> FLOCK ...", hold
// nothing and are skipped).
std::map<FileId, std::set<pid_t>> Locks() {
  std::map<FileId, std::set<pid_t>> out;
  std::ifstream in("/proc/locks");
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream f(line);
    std::string id, kind, mode, access, dev_ino;
    pid_t pid = 0;
    if (!(f >> id >> kind) || kind == "->") continue;
    if (!(f >> mode >> access >> pid >> dev_ino)) continue;
    const std::size_t last = dev_ino.rfind(':');
    if (last == std::string::npos) continue;
    dev_t dev{};
    unsigned long ino = 0;
    if (!ParseDev(dev_ino.substr(0, last), &dev)) continue;
    if (std::from_chars(dev_ino.data() + last + 1, dev_ino.data() + dev_ino.size(), ino).ec !=
        std::errc())
      continue;
    out[{dev, static_cast<ino_t>(ino)}].insert(pid);
  }
  return out;
}

// Every (device, inode) that some other process maps. Processes whose maps cannot be read
// (another user's, or non-dumpable ones) are assumed not to map the run's files. This process is
// left out (see RemoveDeadShmFiles).
std::set<FileId> MappedByOthers() {
  std::set<FileId> out;
  std::error_code ec;
  const std::string self = std::to_string(::getpid());
  for (const auto& e : fs::directory_iterator("/proc", ec)) {
    const std::string pid = e.path().filename();
    if (pid.empty() || pid.find_first_not_of("0123456789") != std::string::npos) continue;
    if (pid == self) continue;
    std::ifstream maps(e.path() / "maps");
    if (!maps) continue;  // exited meanwhile, or not readable (see above)
    std::string line;
    while (std::getline(maps, line)) {
      // address perms offset dev inode path
      std::istringstream f(line);
      std::string addr, perms, offset, dev_s;
      unsigned long inode = 0;
      if (!(f >> addr >> perms >> offset >> dev_s >> inode) || inode == 0) continue;
      dev_t dev{};
      if (ParseDev(dev_s, &dev)) out.insert({dev, static_cast<ino_t>(inode)});
    }
  }
  return out;
}

bool Stat(const fs::path& p, FileId* id) {
  struct stat st {};
  if (::stat(p.c_str(), &st) != 0) return false;
  *id = {st.st_dev, st.st_ino};
  return true;
}

}  // namespace

std::vector<ShmFile> OwnedShmFiles(pid_t pid, const fs::path& shm_dir) {
  std::set<FileId> held;
  for (const auto& [id, pids] : Locks())
    if (pids.count(pid) != 0) held.insert(id);
  std::vector<ShmFile> owned;
  if (held.empty()) return owned;
  std::error_code ec;
  std::set<std::string> names;
  for (const auto& e : fs::directory_iterator(shm_dir, ec)) {
    const std::string n = e.path().filename();
    if (!StartsWith(n, "fastrtps_") || !(EndsWith(n, "_el") || EndsWith(n, "_sl"))) continue;
    FileId lock{}, base{};
    if (!Stat(e.path(), &lock) || held.count(lock) == 0) continue;
    // The lock file itself too: a port's file can be unlinked by its last user while the lock
    // file of its dead listener stays.
    owned.push_back({n, lock.first, lock.second});
    const std::string name = n.substr(0, n.size() - 3);
    if (names.insert(name).second && Stat(shm_dir / name, &base))
      owned.push_back({name, base.first, base.second});
  }
  return owned;
}

std::vector<std::string> RemoveDeadShmFiles(const std::vector<ShmFile>& owned,
                                            const fs::path& shm_dir) {
  std::vector<std::string> removed;
  if (owned.empty()) return removed;
  const std::map<FileId, std::set<pid_t>> locks = Locks();
  std::set<FileId> mapped;
  bool mapped_read = false;
  std::set<std::string> done;
  const auto remove = [&](const std::string& name) {
    std::error_code rm;
    if (fs::remove(shm_dir / name, rm)) removed.push_back(name);
  };
  for (const ShmFile& f : owned) {
    if (!done.insert(f.name).second) continue;
    FileId now{}, el{};
    if (!Stat(shm_dir / f.name, &now) || now != FileId{f.dev, f.ino}) continue;  // not ours now
    if (EndsWith(f.name, "_el") || EndsWith(f.name, "_sl")) {
      // A lock file whose segment or port is gone already; with it, it goes with that file.
      const std::string base = f.name.substr(0, f.name.size() - 3);
      if (!fs::exists(shm_dir / base) && locks.count(now) == 0) remove(f.name);
      continue;
    }
    const std::string el_name = f.name + "_el", sl_name = f.name + "_sl";
    if (Stat(shm_dir / el_name, &el) && locks.count(el) != 0) continue;  // owned again
    if (Stat(shm_dir / sl_name, &el) && locks.count(el) != 0) continue;  // a shared listener
    const bool port = StartsWith(f.name, "fastrtps_port");
    if (port) {
      if (!mapped_read) {
        mapped = MappedByOthers();
        mapped_read = true;
      }
      if (mapped.count(now) != 0) continue;  // a live writer still uses it
    }
    remove(f.name);
    remove(el_name);
    remove(sl_name);
    if (port) remove("sem." + f.name + "_mutex");
  }
  return removed;
}

}  // namespace vorloop::transport
