// Byte-level (de)serialization of a participant's mutable state (the State half of the Model/State
// split, as Drake's Context or Simbody's State): what a checkpoint saves between two windows.
//
// The encoding is little-endian, fixed-width and tagged: every value is written under a short
// field name, so that a reader that finds anything but the expected field reports which field it
// expected, which it found and at which byte offset, instead of loading garbage. Containers carry
// their element count, which the reader checks against the size the model expects (a state saved
// from another config is refused, never silently truncated).
//
//   StateWriter w;  w.Begin("brain.network", 1);  w.Put("step", step_);  w.PutVec("v_mV", v_);
//   StateReader r(bytes);  r.Begin("brain.network", 1);  r.Get("step", &step_);
//   r.GetVec("v_mV", &v_);  // throws StateError unless the count equals v_.size()
//
// Threads: none shared; a writer or reader belongs to one thread. Not on the hot path (allocates).
#pragma once

#include <bit>
#include <cstdint>
#include <cstring>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

namespace vorloop::state {

/// A state that cannot be read: what() names the field, the byte offset and what was expected.
class StateError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

class StateWriter {
 public:
  /// Opens a section: a named, versioned block (e.g. one per component).
  void Begin(std::string_view section, uint32_t version);

  template <class T>
  requires std::is_trivially_copyable_v<T>
  void Put(std::string_view field, const T& v) {
    Tag(field, sizeof(T), 1);
    Raw(&v, sizeof(T));
  }
  void PutString(std::string_view field, std::string_view s);
  /// A contiguous array of trivially copyable values (count, then the bytes).
  template <class T>
  requires std::is_trivially_copyable_v<T>
  void PutSpan(std::string_view field, std::span<const T> v) {
    Tag(field, sizeof(T), v.size());
    if (!v.empty()) Raw(v.data(), v.size() * sizeof(T));
  }
  template <class T>
  void PutVec(std::string_view field, const std::vector<T>& v) {
    PutSpan<T>(field, std::span<const T>(v.data(), v.size()));
  }
  /// Bytes of a nested state (e.g. a plugin's own blob), opaque to this format.
  void PutBytes(std::string_view field, std::span<const uint8_t> b) { PutSpan<uint8_t>(field, b); }

  const std::vector<uint8_t>& bytes() const { return buf_; }
  std::vector<uint8_t> Take() { return std::move(buf_); }

 private:
  void Tag(std::string_view field, uint32_t elem_size, uint64_t count);
  void Raw(const void* p, std::size_t n);
  std::vector<uint8_t> buf_;
};

class StateReader {
 public:
  /// `what` names the source in messages (e.g. "checkpoints/trial-30/brain.state").
  explicit StateReader(std::span<const uint8_t> bytes, std::string what = "state");

  /// Expects section `section` with exactly `version`.
  void Begin(std::string_view section, uint32_t version);

  template <class T>
  requires std::is_trivially_copyable_v<T>
  void Get(std::string_view field, T* v) {
    const uint64_t n = Tag(field, sizeof(T));
    if (n != 1) Fail(field, "1 value", std::to_string(n) + " values");
    Raw(v, sizeof(T));
  }
  template <class T>
  requires std::is_trivially_copyable_v<T> T Get(std::string_view field) {
    T v{};
    Get(field, &v);
    return v;
  }
  std::string GetString(std::string_view field);
  /// Reads an array into `out`, whose size must already equal the saved count (the model fixes
  /// sizes; a different count means another config).
  template <class T>
  requires std::is_trivially_copyable_v<T>
  void GetSpan(std::string_view field, std::span<T> out) {
    const uint64_t n = Tag(field, sizeof(T));
    if (n != out.size())
      Fail(field, std::to_string(out.size()) + " elements", std::to_string(n) + " elements");
    if (n != 0) Raw(out.data(), n * sizeof(T));
  }
  template <class T>
  void GetVec(std::string_view field, std::vector<T>* out) {
    GetSpan<T>(field, std::span<T>(out->data(), out->size()));
  }
  /// Reads an array of any length, resizing `out` (for state whose size varies: queues, buffers).
  /// `max_count` bounds the size so that a corrupt count cannot exhaust memory.
  template <class T>
  requires std::is_trivially_copyable_v<T>
  void GetVecResize(std::string_view field, std::vector<T>* out, uint64_t max_count) {
    const uint64_t n = Tag(field, sizeof(T));
    if (n > max_count)
      Fail(field, "at most " + std::to_string(max_count) + " elements", std::to_string(n));
    out->resize(n);
    if (n != 0) Raw(out->data(), n * sizeof(T));
  }
  std::vector<uint8_t> GetBytes(std::string_view field, uint64_t max_count = 1ull << 32) {
    std::vector<uint8_t> b;
    GetVecResize(field, &b, max_count);
    return b;
  }

  bool at_end() const { return pos_ == bytes_.size(); }
  /// Throws unless every byte was consumed (a longer state is from another model).
  void ExpectEnd() const;
  std::size_t offset() const { return pos_; }
  const std::string& what() const { return what_; }

  [[noreturn]] void Fail(std::string_view field, const std::string& expected,
                         const std::string& found) const;

 private:
  uint64_t Tag(std::string_view field, uint32_t elem_size);
  void Raw(void* p, std::size_t n);
  std::span<const uint8_t> bytes_;
  std::string what_;
  std::size_t pos_{0};
};

}  // namespace vorloop::state
