#include "brain_server/huge_pages.h"

#include <unistd.h>

#include <climits>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <string>

namespace vorloop::brain {

std::optional<std::string> HugePageTunables(const char* tunables, const std::string& thp_mode,
                                            const char* switch_off) {
  if (switch_off != nullptr && std::strcmp(switch_off, "0") == 0) return std::nullopt;
  const std::string t = tunables != nullptr ? tunables : "";
  if (t.find("glibc.malloc.hugetlb") != std::string::npos) return std::nullopt;
  if (thp_mode.find("[madvise]") == std::string::npos) return std::nullopt;
  return t + (t.empty() ? "" : ":") + "glibc.malloc.hugetlb=1";
}

void ReexecWithHugePageHeap(char** argv) {
  const char* tunables = std::getenv("GLIBC_TUNABLES");
  std::ifstream mode("/sys/kernel/mm/transparent_hugepage/enabled");
  std::string line;
  std::getline(mode, line);
  const std::optional<std::string> t =
      HugePageTunables(tunables, line, std::getenv("VL_HUGE_PAGES"));
  if (!t) return;
  // The real path, not /proc/self/exe: the kernel names the process after the file it executes,
  // and tools (and our tests) find the servers by that name.
  char exe[PATH_MAX];
  const ssize_t n = ::readlink("/proc/self/exe", exe, sizeof exe - 1);
  if (n <= 0) return;
  exe[n] = '\0';
  const std::string before = tunables != nullptr ? tunables : "";
  if (::setenv("GLIBC_TUNABLES", t->c_str(), 1) != 0) return;
  ::execv(exe, argv);
  // execv failed: run on as we are, without the tunable in the environment.
  if (tunables != nullptr)
    ::setenv("GLIBC_TUNABLES", before.c_str(), 1);
  else
    ::unsetenv("GLIBC_TUNABLES");
}

}  // namespace vorloop::brain
