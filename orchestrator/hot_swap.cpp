#include "orchestrator/hot_swap.h"

#include <elf.h>
#include <setjmp.h>
#include <signal.h>

#include <array>
#include <cstring>
#include <fstream>
#include <system_error>
#include <vector>

namespace vorloop::orchestrator {

namespace fs = std::filesystem;

std::string CheckSharedObjectFile(const fs::path& file) {
  std::error_code ec;
  const fs::file_status st = fs::status(file, ec);
  if (ec || !fs::exists(st)) return "no such file";
  if (!fs::is_regular_file(st)) return "not a regular file";
  const uintmax_t size = fs::file_size(file, ec);
  if (ec) return "cannot read its size: " + ec.message();
  std::ifstream in(file, std::ios::binary);
  if (!in) return "cannot be opened for reading";
  Elf64_Ehdr h{};
  in.read(reinterpret_cast<char*>(&h), sizeof h);
  if (static_cast<std::size_t>(in.gcount()) < EI_NIDENT || std::memcmp(h.e_ident, ELFMAG, SELFMAG))
    return "not a shared library (no ELF magic at offset 0)";
  if (static_cast<uintmax_t>(in.gcount()) < sizeof h)
    return "truncated ELF file: " + std::to_string(size) + " bytes, the header alone needs " +
           std::to_string(sizeof h) + " (still being written?)";
  if (h.e_ident[EI_CLASS] != ELFCLASS64) return "not a 64-bit ELF file (EI_CLASS)";
  if (h.e_ident[EI_DATA] != ELFDATA2LSB) return "not a little-endian ELF file (EI_DATA)";
  if (h.e_type != ET_DYN)
    return "an ELF file of type " + std::to_string(h.e_type) + ", expected a shared object (" +
           std::to_string(ET_DYN) + ")";
  const uintmax_t sh_end =
      static_cast<uintmax_t>(h.e_shoff) +
      static_cast<uintmax_t>(h.e_shnum) * static_cast<uintmax_t>(h.e_shentsize);
  if (h.e_shoff == 0 || sh_end > size)
    return "truncated ELF file: its section header table ends at byte " + std::to_string(sh_end) +
           ", the file has " + std::to_string(size) + " (still being written?)";
  return "";
}

std::optional<FileStamp> StampOf(const fs::path& file) {
  std::error_code ec;
  FileStamp s;
  s.size = fs::file_size(file, ec);
  if (ec) return std::nullopt;
  s.mtime = fs::last_write_time(file, ec);
  if (ec) return std::nullopt;
  return s;
}

namespace {

constexpr std::array<int, 4> kGuarded{SIGSEGV, SIGBUS, SIGFPE, SIGILL};
thread_local sigjmp_buf* t_jump = nullptr;
struct sigaction g_previous[kGuarded.size()];

void OnCrash(int sig) {
  if (t_jump != nullptr) siglongjmp(*t_jump, sig);
  // Another thread crashed while a guard was installed: give the signal back to the previous
  // handler by returning with it reinstated (the faulting instruction runs again).
  for (std::size_t i = 0; i < kGuarded.size(); ++i)
    if (kGuarded[i] == sig) sigaction(sig, &g_previous[i], nullptr);
}

}  // namespace

int RunGuarded(void (*fn)(void*), void* ctx) {
  // An alternate stack, so that a plugin that overflows its stack can still be caught.
  std::vector<char> alt(static_cast<std::size_t>(SIGSTKSZ) * 4);
  stack_t ss{}, old_ss{};
  ss.ss_sp = alt.data();
  ss.ss_size = alt.size();
  sigaltstack(&ss, &old_ss);
  struct sigaction sa {};
  sa.sa_handler = OnCrash;
  sa.sa_flags = SA_ONSTACK | SA_NODEFER;
  sigemptyset(&sa.sa_mask);
  for (std::size_t i = 0; i < kGuarded.size(); ++i) sigaction(kGuarded[i], &sa, &g_previous[i]);

  sigjmp_buf jump;
  volatile int caught = 0;
  t_jump = &jump;
  const int sig = sigsetjmp(jump, 1);  // 1: restores the signal mask on the jump back
  if (sig == 0)
    fn(ctx);
  else
    caught = sig;
  t_jump = nullptr;
  for (std::size_t i = 0; i < kGuarded.size(); ++i) sigaction(kGuarded[i], &g_previous[i], nullptr);
  sigaltstack(&old_ss, nullptr);
  return caught;
}

std::string SignalName(int sig) {
  switch (sig) {
    case SIGSEGV:
      return "SIGSEGV";
    case SIGBUS:
      return "SIGBUS";
    case SIGFPE:
      return "SIGFPE";
    case SIGILL:
      return "SIGILL";
    case SIGINT:
      return "SIGINT";
    case SIGTERM:
      return "SIGTERM";
    case SIGHUP:
      return "SIGHUP";
    default:
      return "signal " + std::to_string(sig);
  }
}

}  // namespace vorloop::orchestrator
