#include "common/sha256.h"

// The low-level SHA256_CTX API (deprecated in OpenSSL 3 in favour of EVP) is used because its
// context is a plain struct: a checkpoint can save and restore a hash in progress (the spike
// raster's), which an opaque EVP context cannot do.
#define OPENSSL_SUPPRESS_DEPRECATED
#include <openssl/sha.h>

#include <cstring>
#include <fstream>
#include <stdexcept>
#include <vector>

namespace vorloop {

struct Sha256::Ctx {
  SHA256_CTX sha;
};

Sha256::Sha256() : ctx_(std::make_unique<Ctx>()) {
  if (SHA256_Init(&ctx_->sha) != 1)
    throw std::runtime_error("SHA-256: OpenSSL digest initialisation failed");
}

Sha256::~Sha256() = default;

void Sha256::Update(const void* data, std::size_t size) {
  if (size > 0) SHA256_Update(&ctx_->sha, data, size);
}

std::vector<uint8_t> Sha256::SaveState() const {
  std::vector<uint8_t> b(sizeof(SHA256_CTX));
  std::memcpy(b.data(), &ctx_->sha, sizeof(SHA256_CTX));
  return b;
}

bool Sha256::LoadState(std::span<const uint8_t> bytes) {
  if (bytes.size() != sizeof(SHA256_CTX)) return false;
  std::memcpy(&ctx_->sha, bytes.data(), sizeof(SHA256_CTX));
  return true;
}

std::string Sha256::HexDigest() {
  unsigned char digest[SHA256_DIGEST_LENGTH];
  const unsigned int n = SHA256_DIGEST_LENGTH;
  SHA256_Final(digest, &ctx_->sha);
  static constexpr char kHex[] = "0123456789abcdef";
  std::string out;
  out.reserve(2 * n);
  for (unsigned int i = 0; i < n; ++i) {
    out.push_back(kHex[digest[i] >> 4]);
    out.push_back(kHex[digest[i] & 15]);
  }
  return out;
}

std::string Sha256OfFile(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary);
  if (!in) throw std::runtime_error(file.string() + ": cannot open for hashing");
  Sha256 h;
  std::vector<char> buf(1 << 16);
  while (in) {
    in.read(buf.data(), static_cast<std::streamsize>(buf.size()));
    h.Update(buf.data(), static_cast<std::size_t>(in.gcount()));
  }
  return h.HexDigest();
}

std::string Sha256OfString(std::string_view s) {
  Sha256 h;
  h.Update(s);
  return h.HexDigest();
}

}  // namespace vorloop
