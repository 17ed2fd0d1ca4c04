// SHA-256 digests (OpenSSL), for config hashes and the spike-raster hash of a run.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace vorloop {

/// Incremental SHA-256. Update() does not allocate; used once per window on the spike records.
class Sha256 {
 public:
  Sha256();
  ~Sha256();
  Sha256(const Sha256&) = delete;
  Sha256& operator=(const Sha256&) = delete;
  void Update(const void* data, std::size_t size);
  void Update(std::string_view s) { Update(s.data(), s.size()); }
  /// The hash in progress as bytes (for checkpoints; same OpenSSL build only) and back. LoadState
  /// returns false for bytes of the wrong size.
  std::vector<uint8_t> SaveState() const;
  bool LoadState(std::span<const uint8_t> bytes);
  /// Lower-case hex digest; the object must not be updated afterwards.
  std::string HexDigest();

 private:
  struct Ctx;
  std::unique_ptr<Ctx> ctx_;
};

/// Hex SHA-256 of a file's bytes. Throws std::runtime_error naming the file if it cannot be read.
std::string Sha256OfFile(const std::filesystem::path& file);
std::string Sha256OfString(std::string_view s);

}  // namespace vorloop
