#include "common/transport/cpu_placement.h"

#include <sched.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cstring>

namespace vorloop::transport {

namespace {
bool ParseCpu(std::string_view s, int* cpu) {
  if (s.empty()) return false;
  const auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), *cpu);
  return ec == std::errc() && p == s.data() + s.size() && *cpu >= 0 && *cpu < CPU_SETSIZE;
}
}  // namespace

std::string ParseCpuList(std::string_view text, std::vector<int>* cpus) {
  std::string expected = "'";
  expected += text;
  expected += "' is not a CPU list (expected e.g. 1, 0,2, 0-3; CPUs 0..";
  expected += std::to_string(CPU_SETSIZE - 1);
  expected += ")";
  std::vector<int> out;
  size_t begin = 0;
  while (begin <= text.size()) {
    const size_t comma = std::min(text.find(',', begin), text.size());
    const std::string_view item = text.substr(begin, comma - begin);
    const size_t dash = item.find('-');
    int lo = 0, hi = 0;
    if (dash == std::string_view::npos) {
      if (!ParseCpu(item, &lo)) return expected;
      hi = lo;
    } else if (!ParseCpu(item.substr(0, dash), &lo) || !ParseCpu(item.substr(dash + 1), &hi) ||
               hi < lo) {
      return expected;
    }
    for (int c = lo; c <= hi; ++c) out.push_back(c);
    begin = comma + 1;
  }
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  *cpus = std::move(out);
  return "";
}

std::string FormatCpuList(const std::vector<int>& cpus) {
  std::string s;
  for (size_t i = 0; i < cpus.size();) {
    size_t j = i;
    while (j + 1 < cpus.size() && cpus[j + 1] == cpus[j] + 1) ++j;
    if (!s.empty()) s += ',';
    s += std::to_string(cpus[i]);
    if (j > i) {
      s += '-';
      s += std::to_string(cpus[j]);
    }
    i = j + 1;
  }
  return s;
}

std::vector<int> AllowedCpus() {
  cpu_set_t set;
  CPU_ZERO(&set);
  std::vector<int> cpus;
  if (::sched_getaffinity(0, sizeof set, &set) != 0) return cpus;
  for (int c = 0; c < CPU_SETSIZE; ++c)
    if (CPU_ISSET(c, &set)) cpus.push_back(c);
  return cpus;
}

std::string CheckCpusAllowed(const std::vector<int>& cpus, const std::vector<int>& allowed) {
  for (int c : cpus) {
    if (!std::binary_search(allowed.begin(), allowed.end(), c))
      return "CPU " + std::to_string(c) +
             " is not available to this process (allowed: " + FormatCpuList(allowed) + ")";
  }
  return "";
}

std::string PinCallingThread(const std::vector<int>& cpus) {
  cpu_set_t set;
  CPU_ZERO(&set);
  for (int c : cpus) CPU_SET(c, &set);
  if (::sched_setaffinity(0, sizeof set, &set) != 0)
    return std::string("sched_setaffinity(") + FormatCpuList(cpus) +
           ") failed: " + std::strerror(errno);
  return "";
}

}  // namespace vorloop::transport
