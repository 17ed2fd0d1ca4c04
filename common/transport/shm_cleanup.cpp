#include "common/transport/shm_cleanup.h"

#include <poll.h>
#include <sys/stat.h>
#include <sys/syscall.h>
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

// Every (device, inode) that some process maps. Processes whose maps cannot be read (another
// user's, or non-dumpable ones) are assumed not to map the run's files. This process is left out
// unless `with_self` (see RemoveDeadShmFiles).
std::set<FileId> Mapped(bool with_self) {
  std::set<FileId> out;
  std::error_code ec;
  const std::string self = std::to_string(::getpid());
  for (const auto& e : fs::directory_iterator("/proc", ec)) {
    const std::string pid = e.path().filename();
    if (pid.empty() || pid.find_first_not_of("0123456789") != std::string::npos) continue;
    if (pid == self && !with_self) continue;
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
        mapped = Mapped(/*with_self=*/false);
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

std::vector<std::string> RemoveDeadDomainPorts(int domain_id, const fs::path& shm_dir) {
  std::vector<std::string> removed;
  const long first = 7400L + 250L * domain_id, last = first + 249;
  const std::map<FileId, std::set<pid_t>> locks = Locks();
  std::set<FileId> mapped;
  bool mapped_read = false;
  const auto locked = [&](const fs::path& p) {
    FileId id{};
    return Stat(p, &id) && locks.count(id) != 0;
  };
  const auto remove = [&](const std::string& name) {
    std::error_code rm;
    if (fs::remove(shm_dir / name, rm)) removed.push_back(name);
  };
  std::error_code ec;
  std::vector<std::string> ports;
  for (const auto& e : fs::directory_iterator(shm_dir, ec)) {
    const std::string n = e.path().filename();
    const std::string prefix = "fastrtps_port";
    if (!StartsWith(n, prefix) || n.find('_', prefix.size()) != std::string::npos) continue;
    long port = 0;
    const char* b = n.data() + prefix.size();
    const auto [end, err] = std::from_chars(b, n.data() + n.size(), port);
    if (err != std::errc() || end != n.data() + n.size() || port < first || port > last) continue;
    ports.push_back(n);
  }
  for (const std::string& n : ports) {
    if (locked(shm_dir / (n + "_el")) || locked(shm_dir / (n + "_sl"))) continue;
    FileId id{};
    if (!Stat(shm_dir / n, &id)) continue;
    if (!mapped_read) {
      mapped = Mapped(/*with_self=*/false);
      mapped_read = true;
    }
    if (mapped.count(id) != 0) continue;  // a live writer of another process still uses it
    remove(n);
    remove(n + "_el");
    remove(n + "_sl");
    remove("sem." + n + "_mutex");
  }
  return removed;
}

std::vector<ShmFile> DeadShmFiles(const fs::path& shm_dir) {
  std::vector<ShmFile> dead;
  const std::map<FileId, std::set<pid_t>> locks = Locks();
  const std::set<FileId> mapped = Mapped(/*with_self=*/true);
  std::map<std::string, FileId> files;  // every fastrtps_* and sem.fastrtps_* by name
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(shm_dir, ec)) {
    const std::string n = e.path().filename();
    FileId id{};
    if ((StartsWith(n, "fastrtps_") || StartsWith(n, "sem.fastrtps_")) && Stat(e.path(), &id))
      files[n] = id;
  }
  const auto has = [&](const std::string& n) { return files.count(n) != 0; };
  const auto locked = [&](const std::string& n) { return has(n) && locks.count(files.at(n)) != 0; };
  const auto add = [&](const std::string& n) {
    if (has(n)) dead.push_back({n, files.at(n).first, files.at(n).second});
  };
  for (const auto& [n, id] : files) {
    if (StartsWith(n, "sem.")) {  // "sem.fastrtps_port<N>_mutex": goes with its port
      const std::string suffix = "_mutex";
      if (EndsWith(n, suffix) && !has(n.substr(4, n.size() - 4 - suffix.size()))) add(n);
      continue;
    }
    if (EndsWith(n, "_el") || EndsWith(n, "_sl")) {  // goes with its segment or port
      if (!has(n.substr(0, n.size() - 3)) && locks.count(id) == 0) add(n);
      continue;
    }
    if (locked(n + "_el") || locked(n + "_sl") || mapped.count(id) != 0) continue;
    add(n);
    add(n + "_el");
    add(n + "_sl");
    if (StartsWith(n, "fastrtps_port")) add("sem." + n + "_mutex");
  }
  return dead;
}

ShmOwnerWatch::ShmOwnerWatch(fs::path shm_dir, std::chrono::milliseconds period)
    : dir_(std::move(shm_dir)), period_(period), thread_([this] { Loop(); }) {}

ShmOwnerWatch::~ShmOwnerWatch() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
  for (const Watched& w : watched_) ::close(w.pidfd);
}

void ShmOwnerWatch::Add(pid_t pid) {
  const int fd = static_cast<int>(::syscall(SYS_pidfd_open, pid, 0));
  if (fd < 0) return;  // gone already: it owns nothing any more
  std::lock_guard<std::mutex> lock(mu_);
  watched_.push_back({pid, fd});
  Record(OwnedShmFiles(pid, dir_));
}

void ShmOwnerWatch::Record(const std::vector<ShmFile>& files) {
  for (const ShmFile& f : files) {
    bool known = false;
    for (const ShmFile& o : owned_) known = known || (o.name == f.name && o.ino == f.ino);
    if (!known) owned_.push_back(f);
  }
}

void ShmOwnerWatch::Poll() {
  std::lock_guard<std::mutex> lock(mu_);
  for (auto it = watched_.begin(); it != watched_.end();) {
    // First the files, then whether it still ran: a file read after its exit is not its own.
    std::vector<ShmFile> now = OwnedShmFiles(it->pid, dir_);
    pollfd p{it->pidfd, POLLIN, 0};
    if (::poll(&p, 1, 0) == 1) {  // exited: what it held a moment ago may be another's now
      ::close(it->pidfd);
      it = watched_.erase(it);
      continue;
    }
    Record(now);
    ++it;
  }
}

void ShmOwnerWatch::Loop() {
  while (!stop_) {
    Poll();
    std::this_thread::sleep_for(period_);
  }
}

std::vector<std::string> ShmOwnerWatch::RemoveDead() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
  std::lock_guard<std::mutex> lock(mu_);
  return RemoveDeadShmFiles(owned_, dir_);
}

}  // namespace vorloop::transport
