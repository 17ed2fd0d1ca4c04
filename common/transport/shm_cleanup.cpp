#include "common/transport/shm_cleanup.h"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <sys/sysmacros.h>
#include <unistd.h>

#include <charconv>
#include <fstream>
#include <set>
#include <sstream>
#include <utility>

namespace vorloop::transport {
namespace {

namespace fs = std::filesystem;

bool StartsWith(const std::string& s, const std::string& p) { return s.rfind(p, 0) == 0; }
bool EndsWith(const std::string& s, const std::string& p) {
  return s.size() >= p.size() && s.compare(s.size() - p.size(), p.size(), p) == 0;
}

// Whether some process holds the flock of `file` (Fast DDS keeps the "_el" file of each live
// segment and port locked for as long as it uses it). A file that cannot be opened counts as
// locked: it is kept.
bool Locked(const fs::path& file) {
  const int fd = ::open(file.c_str(), O_RDWR | O_CLOEXEC);
  if (fd < 0) return true;
  const bool locked = ::flock(fd, LOCK_EX | LOCK_NB) != 0;
  ::close(fd);  // releases our lock, if we got it
  return locked;
}

// Every (device, inode) that some other process maps. Processes whose maps cannot be read
// (another user's, or non-dumpable ones such as a container's init) are assumed not to use the
// domain's ports: the domain is the run's own. This process is left out: Fast DDS keeps the ports
// it opened mapped in a process-wide cache until exit, even after its participants are deleted;
// unlinking them leaves that mapping valid.
bool MappedFiles(std::set<std::pair<dev_t, ino_t>>* out) {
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
      std::string addr, perms, offset, dev;
      unsigned long inode = 0;
      if (!(f >> addr >> perms >> offset >> dev >> inode) || inode == 0) continue;
      const std::size_t colon = dev.find(':');
      if (colon == std::string::npos) continue;
      unsigned major = 0, minor = 0;
      std::from_chars(dev.data(), dev.data() + colon, major, 16);
      std::from_chars(dev.data() + colon + 1, dev.data() + dev.size(), minor, 16);
      out->insert({makedev(major, minor), static_cast<ino_t>(inode)});
    }
  }
  return true;
}

}  // namespace

std::vector<std::string> RemoveDeadShmFiles(int domain_id, const fs::path& shm_dir) {
  std::vector<std::string> removed;
  std::vector<std::string> names;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(shm_dir, ec)) names.push_back(e.path().filename());
  const std::set<std::string> present(names.begin(), names.end());
  const auto remove = [&](const std::string& name) {
    std::error_code rm;
    if (fs::remove(shm_dir / name, rm)) removed.push_back(name);
  };

  // 1. Zombie segments and ports: their "_el" lock is held by nobody.
  for (const std::string& n : names) {
    if (!StartsWith(n, "fastrtps_") || !EndsWith(n, "_el")) continue;
    if (Locked(shm_dir / n)) continue;
    const std::string base = n.substr(0, n.size() - 3);
    remove(base);
    remove(n);
    if (StartsWith(base, "fastrtps_port")) remove("sem." + base + "_mutex");
  }

  // 2. Port files of our domain without a lock file that no process maps any more.
  const int first = 7400 + 250 * domain_id;
  std::set<std::pair<dev_t, ino_t>> mapped;
  bool mapped_known = false, mapped_read = false;
  for (const std::string& n : names) {
    if (!StartsWith(n, "fastrtps_port") || EndsWith(n, "_el")) continue;
    int port = 0;
    const char* b = n.data() + 13;
    const char* end = n.data() + n.size();
    const auto [p, err] = std::from_chars(b, end, port);
    if (err != std::errc() || p != end || port < first || port >= first + 250) continue;
    if (present.count(n + "_el") != 0 && fs::exists(shm_dir / (n + "_el"))) continue;  // step 1
    if (!mapped_read) {
      mapped_known = MappedFiles(&mapped);
      mapped_read = true;
    }
    if (!mapped_known) break;
    struct stat st {};
    if (::stat((shm_dir / n).c_str(), &st) != 0) continue;
    if (mapped.count({st.st_dev, st.st_ino}) != 0) continue;
    remove(n);
    remove("sem." + n + "_mutex");
  }
  return removed;
}

}  // namespace vorloop::transport
