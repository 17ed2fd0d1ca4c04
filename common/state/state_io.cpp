#include "common/state/state_io.h"

namespace vorloop::state {

// Record layout: u16 name length, name bytes, u32 element size, u64 count, then the payload.
// Fixed-width little-endian (x86-64 and aarch64 are both little-endian; a big-endian host would
// need byte swaps here and nowhere else).
static_assert(std::endian::native == std::endian::little, "state files are little-endian");

void StateWriter::Raw(const void* p, std::size_t n) {
  const auto* b = static_cast<const uint8_t*>(p);
  buf_.insert(buf_.end(), b, b + n);
}

void StateWriter::Tag(std::string_view field, uint32_t elem_size, uint64_t count) {
  const auto len = static_cast<uint16_t>(field.size());
  Raw(&len, sizeof len);
  Raw(field.data(), field.size());
  Raw(&elem_size, sizeof elem_size);
  Raw(&count, sizeof count);
}

void StateWriter::Begin(std::string_view section, uint32_t version) {
  Put(std::string("§") + std::string(section), version);
}

void StateWriter::PutString(std::string_view field, std::string_view s) {
  PutSpan<char>(field, std::span<const char>(s.data(), s.size()));
}

StateReader::StateReader(std::span<const uint8_t> bytes, std::string what)
    : bytes_(bytes), what_(std::move(what)) {}

void StateReader::Fail(std::string_view field, const std::string& expected,
                       const std::string& found) const {
  throw StateError(what_ + ": byte " + std::to_string(pos_) + ", field '" + std::string(field) +
                   "': expected " + expected + ", found " + found);
}

void StateReader::Raw(void* p, std::size_t n) {
  if (bytes_.size() - pos_ < n)
    Fail("?", std::to_string(n) + " more bytes",
         "the end of the state after " + std::to_string(bytes_.size()) + " bytes (truncated)");
  std::memcpy(p, bytes_.data() + pos_, n);
  pos_ += n;
}

uint64_t StateReader::Tag(std::string_view field, uint32_t elem_size) {
  const std::size_t at = pos_;
  uint16_t len = 0;
  Raw(&len, sizeof len);
  if (bytes_.size() - pos_ < len) {
    pos_ = at;
    Fail(field, "a field name", "the end of the state (truncated)");
  }
  const std::string_view name(reinterpret_cast<const char*>(bytes_.data() + pos_), len);
  if (name != field) {
    const std::string found = "field '" + std::string(name) + "'";
    pos_ = at;
    Fail(field, "this field", found);
  }
  pos_ += len;
  uint32_t es = 0;
  uint64_t count = 0;
  Raw(&es, sizeof es);
  Raw(&count, sizeof count);
  if (es != elem_size)
    Fail(field, "elements of " + std::to_string(elem_size) + " bytes",
         "elements of " + std::to_string(es) + " bytes");
  if (es != 0 && count > (bytes_.size() - pos_) / es)
    Fail(field, std::to_string(count) + " elements",
         "only " + std::to_string(bytes_.size() - pos_) + " bytes left (truncated)");
  return count;
}

void StateReader::Begin(std::string_view section, uint32_t version) {
  const std::string tag = std::string("§") + std::string(section);
  uint32_t v = 0;
  Get(tag, &v);
  if (v != version)
    Fail(tag, "section version " + std::to_string(version), "version " + std::to_string(v));
}

std::string StateReader::GetString(std::string_view field) {
  const uint64_t n = Tag(field, sizeof(char));
  std::string s(n, '\0');
  if (n != 0) Raw(s.data(), n);
  return s;
}

void StateReader::ExpectEnd() const {
  if (!at_end())
    throw StateError(what_ + ": " + std::to_string(bytes_.size() - pos_) +
                     " bytes left after the last field at byte " + std::to_string(pos_) +
                     " (a state of another model or version)");
}

}  // namespace vorloop::state
