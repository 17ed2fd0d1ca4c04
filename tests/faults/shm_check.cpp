// The leftover check of the DDS tests (issue 11): Fast DDS files in /dev/shm that nobody uses any
// more (transport::DeadShmFiles: no lock holder, no mapping) and that were not there before.
//
//   vl_shm_check snapshot FILE [DIR]   writes the dead files of DIR (default /dev/shm) to FILE
//   vl_shm_check check FILE [DIR]      exit 1 listing every file that is dead now and 1 s later
//                                      (the same inode: not a participant caught between
//                                      creating its lock file and locking it) and is not in
//                                      FILE; exit 0 otherwise
//
// ctest runs `snapshot` as a setup and `check` as the cleanup of the fixture that every DDS test
// requires (tests/faults/CMakeLists.txt), so a test that leaves its files behind (a killed peer
// that nobody cleaned up after) fails the check, whatever other processes of the machine left
// before. It only looks: removing is each test's job (shm_cleanup.h's safe rules).
#include <sys/stat.h>

#include <chrono>
#include <fstream>
#include <iostream>
#include <set>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "common/transport/shm_cleanup.h"

namespace {

namespace vt = vorloop::transport;
using Key = std::pair<std::string, unsigned long>;  // name, inode

std::set<Key> Keys(const std::vector<vt::ShmFile>& files) {
  std::set<Key> out;
  for (const vt::ShmFile& f : files) out.insert({f.name, static_cast<unsigned long>(f.ino)});
  return out;
}

int Usage() {
  std::cerr << "usage: vl_shm_check snapshot|check FILE [SHM_DIR]\n";
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 3 || argc > 4) return Usage();
  const std::string mode = argv[1];
  const std::string file = argv[2];
  const std::string dir = argc == 4 ? argv[3] : "/dev/shm";
  if (mode == "snapshot") {
    std::ofstream out(file, std::ios::trunc);
    const std::set<Key> now = Keys(vt::DeadShmFiles(dir));
    for (const Key& k : now) out << k.first << ' ' << k.second << '\n';
    out.close();
    if (!out) {
      std::cerr << "vl_shm_check: cannot write " << file << "\n";
      return 2;
    }
    std::cout << "vl_shm_check: " << now.size() << " dead Fast DDS files in " << dir
              << " before the DDS tests (not theirs; ignored by the check)\n";
    return 0;
  }
  if (mode != "check") return Usage();
  std::set<Key> before;
  std::ifstream in(file);
  if (!in) {
    std::cerr << "vl_shm_check: no snapshot " << file << " (run the snapshot test first)\n";
    return 2;
  }
  std::string name;
  unsigned long ino = 0;
  while (in >> name >> ino) before.insert({name, ino});
  const std::set<Key> first = Keys(vt::DeadShmFiles(dir));
  std::this_thread::sleep_for(std::chrono::seconds(1));
  const std::set<Key> second = Keys(vt::DeadShmFiles(dir));
  std::vector<Key> left;
  for (const Key& k : second)
    if (first.count(k) != 0 && before.count(k) == 0) left.push_back(k);
  if (left.empty()) {
    std::cout << "vl_shm_check: no Fast DDS file left in " << dir << " by the DDS tests\n";
    return 0;
  }
  std::cout << "vl_shm_check: FAIL: " << left.size() << " Fast DDS files in " << dir
            << " that nobody uses any more appeared during the DDS tests (a test killed a process "
               "and did not clean up after it; shm_cleanup.h):\n";
  for (const Key& k : left) {
    struct stat st {};
    const std::string path = dir + "/" + k.first;
    const long size = ::stat(path.c_str(), &st) == 0 ? static_cast<long>(st.st_size) : -1;
    std::cout << "  " << k.first << " (inode " << k.second << ", " << size << " bytes)\n";
  }
  return 1;
}
