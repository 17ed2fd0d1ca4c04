// Saving and loading a TF instance's state (the VL_TF_EXT_STATE extension) from C++: the byte
// writer and reader a plugin's SaveState / LoadState get from sdk/plugin.h, and the envelope the
// SDK puts around them (header-only, [setup] only: these allocate and throw).
//
// A plugin writes its state as a sequence of scalars (arithmetic or enum types, written as their
// native bytes), fixed-length arrays of them and strings, and reads them back in the same order.
// Every read checks the bounds and throws StateError on truncated or malformed bytes, so LoadState
// never reads outside the blob. The SDK wraps the plugin's bytes in an envelope (below) and checks
// it before LoadState is called, so a blob of another plugin, of another state version, truncated
// or corrupt is refused with a message that says which.
//
// Envelope (native byte order; the bytes are meant for the same plugin on the same kind of
// machine, as a checkpoint is):
//   char[4] "VLTS" | u32 0x01020304 (byte-order mark) | u32 envelope format (1)
//   | u32 the plugin's kStateVersion | u32 n | n chars: the plugin id
//   | u64 payload size | u32 CRC-32 of the payload | the payload (what SaveState wrote)
#pragma once

#include <algorithm>
#include <array>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

namespace vorloop::tf::sdk {

/// Thrown by StateWriter and StateReader (and by a plugin's LoadState for a state it refuses);
/// the SDK logs what() and returns VL_TF_ERROR.
class StateError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// A value that is saved as its native bytes. No structs: their padding bytes are indeterminate,
/// which would make two saves of the same state differ.
template <class V>
concept StateScalar = std::is_arithmetic_v<V> || std::is_enum_v<V>;

/// Collects the bytes of SaveState.
class StateWriter {
 public:
  template <StateScalar V>
  void Put(V value) {
    Raw(&value, sizeof value);
  }
  /// A fixed-length array, preceded by its length so that LoadState can check it.
  template <StateScalar V>
  void Put(std::span<const V> values) {
    Put<uint64_t>(values.size());
    if (!values.empty()) Raw(values.data(), values.size_bytes());
  }
  template <StateScalar V, std::size_t N>
  void Put(const std::array<V, N>& values) {
    Put(std::span<const V>(values));
  }
  void String(std::string_view s) {
    Put<uint64_t>(s.size());
    Raw(s.data(), s.size());
  }

  std::span<const uint8_t> bytes() const { return bytes_; }

 private:
  void Raw(const void* data, std::size_t size) {
    if (size == 0) return;
    const std::size_t at = bytes_.size();
    bytes_.resize(at + size);
    std::memcpy(bytes_.data() + at, data, size);
  }

  std::vector<uint8_t> bytes_;
};

/// Reads the bytes of LoadState in the order StateWriter wrote them; throws StateError on
/// truncated or malformed bytes.
class StateReader {
 public:
  explicit StateReader(std::span<const uint8_t> bytes) : bytes_(bytes) {}

  template <StateScalar V>
  V Get() {
    V value;
    if constexpr (std::is_same_v<V, bool>) {
      // Not every byte is a valid bool object: read it as a byte.
      const auto byte = Get<uint8_t>();
      if (byte > 1) throw StateError("state holds the invalid bool byte " + std::to_string(byte));
      value = byte == 1;
    } else {
      Raw(&value, sizeof value, "a value");
    }
    return value;
  }
  /// Fills `out` with an array that Put(span) wrote; its length must be out.size().
  template <StateScalar V>
  void Get(std::span<V> out) {
    const auto n = Get<uint64_t>();
    if (n != out.size())
      throw StateError("state holds an array of " + std::to_string(n) + " values where " +
                       std::to_string(out.size()) + " are expected");
    if (!out.empty()) Raw(out.data(), out.size_bytes(), "an array");
  }
  template <StateScalar V, std::size_t N>
  void Get(std::array<V, N>& out) {
    Get(std::span<V>(out));
  }
  /// A view into the blob, valid during LoadState.
  std::string_view String() {
    const auto n = Get<uint64_t>();
    if (n > remaining())
      throw StateError("state is truncated: a string of " + std::to_string(n) +
                       " bytes at offset " + std::to_string(pos_) + ", but only " +
                       std::to_string(remaining()) + " bytes are left");
    const std::string_view s(reinterpret_cast<const char*>(bytes_.data() + pos_),
                             static_cast<std::size_t>(n));
    pos_ += s.size();
    return s;
  }

  std::size_t remaining() const { return bytes_.size() - pos_; }
  std::size_t position() const { return pos_; }

 private:
  void Raw(void* out, std::size_t size, const char* what) {
    if (size > remaining())
      throw StateError(std::string("state is truncated: ") + what + " of " + std::to_string(size) +
                       " bytes at offset " + std::to_string(pos_) + ", but only " +
                       std::to_string(remaining()) + " bytes are left");
    std::memcpy(out, bytes_.data() + pos_, size);
    pos_ += size;
  }

  std::span<const uint8_t> bytes_;
  std::size_t pos_{0};
};

namespace detail {

inline constexpr char kStateMagic[4] = {'V', 'L', 'T', 'S'};
inline constexpr uint32_t kStateByteOrderMark = 0x01020304u;
inline constexpr uint32_t kStateEnvelopeFormat = 1;

/// CRC-32 (IEEE 802.3, the one of zlib), bit by bit: states are small and saved rarely.
inline uint32_t Crc32(std::span<const uint8_t> bytes) {
  uint32_t crc = 0xFFFFFFFFu;
  for (const uint8_t b : bytes) {
    crc ^= b;
    for (int k = 0; k < 8; ++k) crc = (crc >> 1) ^ (0xEDB88320u & (0u - (crc & 1u)));
  }
  return ~crc;
}

/// The envelope header for `payload`.
inline std::vector<uint8_t> StateHeader(std::string_view plugin_id, uint32_t state_version,
                                        std::span<const uint8_t> payload) {
  StateWriter w;
  for (const char c : kStateMagic) w.Put(c);
  w.Put(kStateByteOrderMark);
  w.Put(kStateEnvelopeFormat);
  w.Put(state_version);
  w.Put(static_cast<uint32_t>(plugin_id.size()));
  for (const char c : plugin_id) w.Put(c);
  w.Put(static_cast<uint64_t>(payload.size()));
  w.Put(Crc32(payload));
  return {w.bytes().begin(), w.bytes().end()};
}

/// Checks the envelope of `blob` and returns its payload; throws StateError naming what is wrong.
inline std::span<const uint8_t> StatePayload(std::span<const uint8_t> blob,
                                             std::string_view plugin_id, uint32_t state_version) {
  if (blob.size() < sizeof kStateMagic || std::memcmp(blob.data(), kStateMagic, 4) != 0)
    throw StateError("not a vorloop TF state: " + std::to_string(blob.size()) +
                     " bytes that do not start with 'VLTS'");
  StateReader r(blob.subspan(sizeof kStateMagic));
  if (r.Get<uint32_t>() != kStateByteOrderMark)
    throw StateError("the state was saved on a machine of another byte order");
  if (const auto format = r.Get<uint32_t>(); format != kStateEnvelopeFormat)
    throw StateError("state envelope format " + std::to_string(format) + ", this SDK reads " +
                     std::to_string(kStateEnvelopeFormat));
  const auto version = r.Get<uint32_t>();
  const auto id_size = r.Get<uint32_t>();
  // Reads no more of a foreign id than a message needs.
  const std::size_t shown = std::min<std::size_t>(id_size, plugin_id.size() + 64);
  std::string id;
  for (std::size_t i = 0; i < shown; ++i) id += r.Get<char>();
  if (id_size != plugin_id.size() || id != plugin_id)
    throw StateError("the state was saved by plugin '" + id + (id_size > shown ? "...'" : "'") +
                     ", this is plugin '" + std::string(plugin_id) + "'");
  if (version != state_version)
    throw StateError("the state has format version " + std::to_string(version) +
                     ", this plugin reads version " + std::to_string(state_version));
  const auto size = r.Get<uint64_t>();
  const auto crc = r.Get<uint32_t>();
  const std::size_t begin = sizeof kStateMagic + r.position();
  const std::size_t present = blob.size() - begin;
  if (size != present)
    throw StateError("the state " +
                     std::string(size > present ? "is truncated" : "has trailing bytes") +
                     ": its header announces " + std::to_string(size) + " payload bytes, " +
                     std::to_string(present) + " are present");
  const std::span<const uint8_t> payload = blob.subspan(begin);
  if (Crc32(payload) != crc) throw StateError("the state is corrupt: its CRC-32 does not match");
  return payload;
}

}  // namespace detail
}  // namespace vorloop::tf::sdk
