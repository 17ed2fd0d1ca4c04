// Allocation-free CDR (XCDR1, as Fast CDR 1.0 writes it for fastddsgen 2.3 types) reading and
// writing over caller-owned byte spans, for TF plugins (header-only; no dependency beyond C++20).
//
// Layout rules implemented: a 4-byte encapsulation header {0x00, 0x00|0x01 (BE|LE), 0x00, 0x00};
// primitives aligned to min(size, 8) counted from the end of that header; string = uint32 length
// including the terminating NUL, the characters, the NUL; sequence = uint32 count, then elements;
// enum = uint32; struct = its members in order, no header (every type of idl/ is @final, which is
// what XCDR1 encodes without a header; see idl/vorloop_msgs.idl).
//
// Errors are sticky: the first out-of-bounds read or write sets ok() to false, later calls return
// zeros and do nothing, and error() tells what failed. Nothing throws or allocates.
#pragma once

#include <bit>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <span>
#include <string_view>
#include <utility>

namespace vorloop::tf::sdk {

inline constexpr std::size_t kCdrHeaderSize = 4;

/// Reads CDR values from an encapsulated buffer (either endianness).
class CdrReader {
 public:
  explicit CdrReader(std::span<const uint8_t> bytes) : bytes_(bytes) {
    if (bytes_.size() < kCdrHeaderSize) {
      Fail("buffer shorter than the 4-byte CDR encapsulation header");
      return;
    }
    if (bytes_[0] != 0x00 || bytes_[1] > 0x01) {
      Fail("not a plain CDR encapsulation (expected 00 00 or 00 01)");
      return;
    }
    const bool little = bytes_[1] == 0x01;
    swap_ = little != (std::endian::native == std::endian::little);
    pos_ = kCdrHeaderSize;
  }

  bool ok() const { return error_ == nullptr; }
  const char* error() const { return error_ == nullptr ? "" : error_; }
  /// Bytes consumed so far (including the header).
  std::size_t position() const { return pos_; }

  uint16_t U16() { return Read<uint16_t>(); }
  uint32_t U32() { return Read<uint32_t>(); }
  uint64_t U64() { return Read<uint64_t>(); }
  int32_t I32() { return Read<int32_t>(); }
  int64_t I64() { return Read<int64_t>(); }
  double F64() { return Read<double>(); }

  /// A string, as a view into the buffer (valid as long as the buffer).
  std::string_view String() {
    const uint32_t length = U32();
    if (!ok() || length == 0) return {};
    if (length > bytes_.size() - pos_) {
      Fail("string runs past the end of the buffer");
      return {};
    }
    const char* chars = reinterpret_cast<const char*>(bytes_.data() + pos_);
    pos_ += length;
    // Fast CDR counts the NUL in the length; tolerate writers that do not.
    return std::string_view(chars, chars[length - 1] == '\0' ? length - 1 : length);
  }

  /// Skips a sequence of primitives of `element_size` bytes, returning its length.
  uint32_t SkipPrimitiveSequence(std::size_t element_size) {
    const uint32_t count = U32();
    if (!ok() || count == 0) return count;
    Align(element_size > 8 ? 8 : element_size);
    if (!ok()) return 0;
    if (count > (bytes_.size() - pos_) / element_size) {
      Fail("sequence runs past the end of the buffer");
      return 0;
    }
    pos_ += count * element_size;
    return count;
  }

  void Fail(const char* what) {
    if (error_ == nullptr) error_ = what;
  }

 private:
  void Align(std::size_t alignment) {
    const std::size_t offset = (pos_ - kCdrHeaderSize) % alignment;
    if (offset == 0) return;
    const std::size_t pad = alignment - offset;
    if (pad > bytes_.size() - pos_) {
      Fail("alignment padding runs past the end of the buffer");
      return;
    }
    pos_ += pad;
  }

  template <class T>
  T Read() {
    if (!ok()) return T{};
    Align(sizeof(T));
    if (!ok()) return T{};
    if (sizeof(T) > bytes_.size() - pos_) {
      Fail("value runs past the end of the buffer");
      return T{};
    }
    uint8_t raw[sizeof(T)];
    std::memcpy(raw, bytes_.data() + pos_, sizeof(T));
    if (swap_)
      for (std::size_t i = 0; i < sizeof(T) / 2; ++i) std::swap(raw[i], raw[sizeof(T) - 1 - i]);
    pos_ += sizeof(T);
    T value;
    std::memcpy(&value, raw, sizeof(T));
    return value;
  }

  std::span<const uint8_t> bytes_;
  std::size_t pos_{0};
  bool swap_{false};
  const char* error_{nullptr};
};

/// Writes native-endian CDR values into a caller buffer. With an empty span it only measures:
/// size() is then the number of bytes the same writes need (used to size output ports).
class CdrWriter {
 public:
  explicit CdrWriter(std::span<uint8_t> out) : out_(out), measure_only_(out.data() == nullptr) {
    const uint8_t header[kCdrHeaderSize] = {
        0x00, std::endian::native == std::endian::little ? uint8_t{0x01} : uint8_t{0x00}, 0x00,
        0x00};
    Put(header, kCdrHeaderSize);
  }

  bool ok() const { return error_ == nullptr; }
  const char* error() const { return error_ == nullptr ? "" : error_; }
  std::size_t size() const { return pos_; }

  void U16(uint16_t v) { Write(v); }
  void U32(uint32_t v) { Write(v); }
  void U64(uint64_t v) { Write(v); }
  void I32(int32_t v) { Write(v); }
  void I64(int64_t v) { Write(v); }
  void F64(double v) { Write(v); }

  /// A string as Fast CDR writes std::string: length + 1, the characters, a NUL.
  void String(std::string_view s) {
    U32(static_cast<uint32_t>(s.size() + 1));
    Put(reinterpret_cast<const uint8_t*>(s.data()), s.size());
    const uint8_t nul = 0;
    Put(&nul, 1);
  }

  void F64Sequence(std::span<const double> values) {
    U32(static_cast<uint32_t>(values.size()));
    for (double v : values) F64(v);
  }

 private:
  void Align(std::size_t alignment) {
    const std::size_t offset = (pos_ - kCdrHeaderSize) % alignment;
    if (offset == 0) return;
    const uint8_t zeros[8] = {};
    Put(zeros, alignment - offset);
  }

  template <class T>
  void Write(T value) {
    Align(sizeof(T));
    uint8_t raw[sizeof(T)];
    std::memcpy(raw, &value, sizeof(T));
    Put(raw, sizeof(T));
  }

  void Put(const uint8_t* data, std::size_t n) {
    if (!ok()) return;
    if (!measure_only_) {
      if (n > out_.size() - pos_) {
        error_ = "output buffer too small";
        return;
      }
      if (n > 0) std::memcpy(out_.data() + pos_, data, n);
    }
    pos_ += n;
  }

  std::span<uint8_t> out_;
  bool measure_only_;
  std::size_t pos_{0};
  const char* error_{nullptr};
};

}  // namespace vorloop::tf::sdk
