#include "common/state/state_file.h"

#include <fcntl.h>
#include <unistd.h>
#include <zlib.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <iterator>

#include <nlohmann/json.hpp>

namespace vorloop::state {
namespace {

constexpr char kMagic[8] = {'V', 'L', 'S', 'T', 'A', 'T', 'E', '\0'};

[[noreturn]] void SysFail(const std::filesystem::path& p, const char* what) {
  throw std::runtime_error(p.string() + ": " + what + " failed: " + std::strerror(errno));
}

// Copies `n` bytes at offset `*at` of a buffer sized in advance (no vector growth: g++ 12 reports
// false stringop-overflow warnings for inserts of small arrays).
void Put(std::vector<uint8_t>* b, std::size_t* at, const void* p, std::size_t n) {
  if (n != 0) std::memcpy(b->data() + *at, p, n);
  *at += n;
}

}  // namespace

uint32_t Crc32(std::span<const uint8_t> bytes) {
  uLong crc = crc32(0L, Z_NULL, 0);
  std::size_t off = 0;
  while (off < bytes.size()) {  // zlib takes uInt lengths
    const auto n = static_cast<uInt>(std::min<std::size_t>(bytes.size() - off, 1u << 30));
    crc = crc32(crc, bytes.data() + off, n);
    off += n;
  }
  return static_cast<uint32_t>(crc);
}

void WriteFileAtomically(const std::filesystem::path& path,
                         std::initializer_list<std::span<const uint8_t>> pieces) {
  const std::filesystem::path tmp = path.string() + ".tmp";
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) SysFail(tmp, "open");
  const auto fail = [&](const char* what) {
    const int e = errno;
    ::close(fd);
    errno = e;
    SysFail(tmp, what);
  };
  for (const std::span<const uint8_t> bytes : pieces) {
    std::size_t off = 0;
    while (off < bytes.size()) {
      const ssize_t n = ::write(fd, bytes.data() + off, bytes.size() - off);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) fail("write");
      off += static_cast<std::size_t>(n);
    }
  }
  if (::fsync(fd) != 0) fail("fsync");
  if (::close(fd) != 0) SysFail(tmp, "close");
  if (::rename(tmp.c_str(), path.c_str()) != 0) SysFail(path, "rename");
}

void WriteFileAtomically(const std::filesystem::path& path, std::span<const uint8_t> bytes) {
  WriteFileAtomically(path, {bytes});
}

void WriteStateFile(const std::filesystem::path& path, const StateHeader& h,
                    std::span<const uint8_t> payload) {
  const std::string header =
      nlohmann::json{{"participant", h.participant},           {"role", h.role},
                     {"config_sha256", h.config_sha256},       {"window", h.window},
                     {"software_version", h.software_version}, {"payload_bytes", payload.size()}}
          .dump();
  // The fixed fields and the JSON header are assembled; the payload is written from the caller's
  // buffer (a brain state is several MB: no copy).
  std::vector<uint8_t> out(28 + header.size());
  std::size_t at = 0;
  const uint32_t version = kStateFormatVersion;
  const auto hlen = static_cast<uint32_t>(header.size());
  const auto n = static_cast<uint64_t>(payload.size());
  const uint32_t crc = Crc32(payload);
  Put(&out, &at, kMagic, sizeof kMagic);
  Put(&out, &at, &version, sizeof version);
  Put(&out, &at, &hlen, sizeof hlen);
  Put(&out, &at, header.data(), header.size());
  Put(&out, &at, &n, sizeof n);
  Put(&out, &at, &crc, sizeof crc);
  WriteFileAtomically(path, {std::span<const uint8_t>(out), payload});
}

StateFile ReadStateFile(const std::filesystem::path& path) {
  const std::string name = path.string();
  std::ifstream is(path, std::ios::binary);
  if (!is) throw StateError(name + ": cannot open the state file (missing or unreadable)");
  std::vector<uint8_t> b((std::istreambuf_iterator<char>(is)), std::istreambuf_iterator<char>());
  const auto need = [&](std::size_t end, const char* what) {
    if (b.size() < end)
      throw StateError(name + ": truncated: " + std::to_string(b.size()) + " bytes, " + what +
                       " needs " + std::to_string(end));
  };
  need(16, "the fixed header");
  if (std::memcmp(b.data(), kMagic, sizeof kMagic) != 0)
    throw StateError(name + ": not a vorloop state file (bad magic)");
  uint32_t version = 0, hlen = 0;
  std::memcpy(&version, b.data() + 8, 4);
  std::memcpy(&hlen, b.data() + 12, 4);
  if (version != kStateFormatVersion)
    throw StateError(name + ": state format version " + std::to_string(version) +
                     ", this software reads version " + std::to_string(kStateFormatVersion));
  need(16 + static_cast<std::size_t>(hlen) + 12, "the header");
  StateFile f;
  try {
    const auto j = nlohmann::json::parse(b.begin() + 16, b.begin() + 16 + hlen);
    f.header.participant = j.at("participant").get<std::string>();
    f.header.role = j.at("role").get<std::string>();
    f.header.config_sha256 = j.at("config_sha256").get<std::string>();
    f.header.window = j.at("window").get<uint64_t>();
    f.header.software_version = j.at("software_version").get<std::string>();
  } catch (const nlohmann::json::exception& e) {
    throw StateError(name + ": corrupt header: " + e.what());
  }
  uint64_t n = 0;
  uint32_t crc = 0;
  std::memcpy(&n, b.data() + 16 + hlen, 8);
  std::memcpy(&crc, b.data() + 24 + hlen, 4);
  const std::size_t start = 28 + static_cast<std::size_t>(hlen);
  if (b.size() - start != n)
    throw StateError(name + ": " + (b.size() - start < n ? "truncated" : "trailing bytes") +
                     ": the header announces a payload of " + std::to_string(n) + " bytes, the " +
                     "file has " + std::to_string(b.size() - start));
  f.payload.assign(b.begin() + static_cast<std::ptrdiff_t>(start), b.end());
  const uint32_t actual = Crc32(f.payload);
  if (actual != crc) {
    char msg[96];
    std::snprintf(msg, sizeof msg, ": CRC mismatch (header %08x, payload %08x): corrupted", crc,
                  actual);
    throw StateError(name + msg);
  }
  return f;
}

}  // namespace vorloop::state
