// Internals of vorloop::mcap shared by the writer, the reader and Recover(): byte encoding of the
// spec's "Serialization" section, bounds-checked parsing, file I/O with checked system calls,
// chunk compression, chunk and summary building, and the record-by-record data-section scan.
#pragma once

#include <cstdint>
#include <cstring>
#include <filesystem>
#include <memory>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "common/mcap/mcap.h"

namespace vorloop::mcap::detail {

// Opcodes ("Records" section).
enum Op : uint8_t {
  kOpHeader = 0x01,
  kOpFooter = 0x02,
  kOpSchema = 0x03,
  kOpChannel = 0x04,
  kOpMessage = 0x05,
  kOpChunk = 0x06,
  kOpMessageIndex = 0x07,
  kOpChunkIndex = 0x08,
  kOpAttachment = 0x09,
  kOpAttachmentIndex = 0x0A,
  kOpStatistics = 0x0B,
  kOpMetadata = 0x0C,
  kOpMetadataIndex = 0x0D,
  kOpSummaryOffset = 0x0E,
  kOpDataEnd = 0x0F,
};

const char* OpName(uint8_t op);

// "Magic": 0x89 M C A P, major version '0', \r \n.
inline constexpr uint8_t kMagic[8] = {0x89, 'M', 'C', 'A', 'P', '0', '\r', '\n'};
// Every record: opcode (uint8) then content length (uint64).
inline constexpr uint64_t kPrefix = 9;
// Footer content: summary_start, summary_offset_start (uint64), summary_crc (uint32).
inline constexpr uint64_t kFooterContent = 20;
inline constexpr uint64_t kFooterRecord = kPrefix + kFooterContent;
// Message content before its data: channel_id, sequence, log_time, publish_time.
inline constexpr uint64_t kMessageHead = 2 + 4 + 8 + 8;
// Data End content: data_section_crc.
inline constexpr uint64_t kDataEndRecord = kPrefix + 4;

/// Format problem without file context; callers rethrow it as Error with the file and offset.
class FormatError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// CRC-32 as zlib computes it (the spec's CRC32: polynomial 0x04C11DB7, reflected, initial and
/// final value 0xFFFFFFFF). `crc` continues an earlier value; 0 starts.
uint32_t Crc32(uint32_t crc, std::span<const uint8_t> bytes);

// ---- Little-endian stores ("Fixed-width types") ----

inline void Store16(uint8_t* p, uint16_t v) {
  p[0] = static_cast<uint8_t>(v);
  p[1] = static_cast<uint8_t>(v >> 8);
}
inline void Store32(uint8_t* p, uint32_t v) {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<uint8_t>(v >> (8 * i));
}
inline void Store64(uint8_t* p, uint64_t v) {
  for (int i = 0; i < 8; ++i) p[i] = static_cast<uint8_t>(v >> (8 * i));
}
inline uint16_t Load16(const uint8_t* p) { return static_cast<uint16_t>(p[0] | (p[1] << 8)); }
inline uint32_t Load32(const uint8_t* p) {
  uint32_t v = 0;
  for (int i = 3; i >= 0; --i) v = (v << 8) | p[i];
  return v;
}
inline uint64_t Load64(const uint8_t* p) {
  uint64_t v = 0;
  for (int i = 7; i >= 0; --i) v = (v << 8) | p[i];
  return v;
}

/// A growable byte buffer that keeps its capacity across clear() and does not zero new bytes
/// (the writer's hot path appends into it without allocating once it has grown).
class Buffer {
 public:
  uint8_t* data() { return p_.get(); }
  const uint8_t* data() const { return p_.get(); }
  std::size_t size() const { return size_; }
  bool empty() const { return size_ == 0; }
  void clear() { size_ = 0; }
  std::span<const uint8_t> span() const { return {p_.get(), size_}; }
  void reserve(std::size_t n) {
    if (n > cap_) Regrow(n);
  }
  /// Sets the size; new bytes are uninitialized.
  void resize(std::size_t n) {
    reserve(n);
    size_ = n;
  }
  /// Appends n uninitialized bytes and returns where they start.
  uint8_t* Extend(std::size_t n) {
    if (size_ + n > cap_) Regrow(size_ + n);
    uint8_t* p = p_.get() + size_;
    size_ += n;
    return p;
  }

  void PutRaw(const void* p, std::size_t n) {
    if (n != 0) std::memcpy(Extend(n), p, n);
  }
  void PutRaw(std::span<const uint8_t> b) { PutRaw(b.data(), b.size()); }
  void Put8(uint8_t v) { *Extend(1) = v; }
  void Put16(uint16_t v) { Store16(Extend(2), v); }
  void Put32(uint32_t v) { Store32(Extend(4), v); }
  void Put64(uint64_t v) { Store64(Extend(8), v); }
  /// "String": uint32 byte length, UTF-8 bytes.
  void PutString(std::string_view s);
  /// uint32 length-prefixed Bytes.
  void PutBytes32(std::span<const uint8_t> b);
  /// uint64 length-prefixed Bytes.
  void PutBytes64(std::span<const uint8_t> b);
  /// "Map<string, string>": uint32 byte length of the entries, then key/value strings.
  void PutStringMap(const KeyValueMap& m);

  /// Starts a record: the opcode and a zero length, which EndRecord(start) overwrites with the
  /// record's real length once its fields are written.
  std::size_t BeginRecord(uint8_t op) {
    const std::size_t at = size_;
    Put8(op);
    Put64(0);
    return at;
  }
  void EndRecord(std::size_t at) { Store64(p_.get() + at + 1, size_ - at - kPrefix); }
  /// Reserves a uint32 length and returns where it is, for EndLength32().
  std::size_t BeginLength32() {
    const std::size_t at = size_;
    Put32(0);
    return at;
  }
  void EndLength32(std::size_t at);

 private:
  void Regrow(std::size_t need);
  std::unique_ptr<uint8_t[]> p_;
  std::size_t size_{0};
  std::size_t cap_{0};
};

/// Bounds-checked reading of one record's content; throws FormatError naming the field.
class Parser {
 public:
  Parser(std::span<const uint8_t> b, const char* record) : b_(b), record_(record) {}
  uint8_t U8(const char* field) { return *Take(1, field); }
  uint16_t U16(const char* field) { return Load16(Take(2, field)); }
  uint32_t U32(const char* field) { return Load32(Take(4, field)); }
  uint64_t U64(const char* field) { return Load64(Take(8, field)); }
  std::string_view StringView(const char* field);
  std::string String(const char* field) { return std::string(StringView(field)); }
  std::span<const uint8_t> Bytes32(const char* field);
  std::span<const uint8_t> Bytes64(const char* field);
  std::span<const uint8_t> Rest() { return b_.subspan(pos_); }
  KeyValueMap StringMap(const char* field);
  std::size_t pos() const { return pos_; }

 private:
  const uint8_t* Take(std::size_t n, const char* field);
  std::span<const uint8_t> b_;
  const char* record_;
  std::size_t pos_{0};
};

// ---- Record content parsing; trailing unknown fields are ignored ("Records": records may be
// extended by new fields at the end) ----

Header ParseHeader(std::span<const uint8_t> c);
Schema ParseSchema(std::span<const uint8_t> c);
Channel ParseChannel(std::span<const uint8_t> c);

struct MessageView {
  uint16_t channel_id;
  uint32_t sequence;
  uint64_t log_time;
  uint64_t publish_time;
  std::span<const uint8_t> data;
};
MessageView ParseMessage(std::span<const uint8_t> c);

struct ChunkView {
  uint64_t message_start_time;
  uint64_t message_end_time;
  uint64_t uncompressed_size;
  uint32_t uncompressed_crc;
  std::string_view compression;
  std::span<const uint8_t> records;  // compressed
};
ChunkView ParseChunk(std::span<const uint8_t> c);

struct AttachmentView {
  uint64_t log_time;
  uint64_t create_time;
  std::string_view name;
  std::string_view media_type;
  std::span<const uint8_t> data;
  uint32_t crc;
  uint32_t computed_crc;  // of the fields before crc
};
AttachmentView ParseAttachment(std::span<const uint8_t> c);

Metadata ParseMetadata(std::span<const uint8_t> c);
Statistics ParseStatistics(std::span<const uint8_t> c);

struct ChunkIndexView {
  ChunkInfo info;
  uint64_t message_index_length;
};
ChunkIndexView ParseChunkIndex(std::span<const uint8_t> c);
AttachmentInfo ParseAttachmentIndex(std::span<const uint8_t> c);
MetadataInfo ParseMetadataIndex(std::span<const uint8_t> c);

/// Calls f(opcode, offset in `records`, content) for each record of a chunk's uncompressed
/// records; throws FormatError if a record overruns the end.
template <class F>
void ForEachRecord(std::span<const uint8_t> records, F&& f) {
  std::size_t pos = 0;
  while (pos < records.size()) {
    if (records.size() - pos < kPrefix)
      throw FormatError("record at byte " + std::to_string(pos) + " of the chunk is cut off");
    const uint8_t op = records[pos];
    const uint64_t len = Load64(records.data() + pos + 1);
    if (len > records.size() - pos - kPrefix)
      throw FormatError(std::string(OpName(op)) + " record at byte " + std::to_string(pos) +
                        " of the chunk claims " + std::to_string(len) +
                        " bytes, more than the chunk holds");
    f(op, pos, records.subspan(pos + kPrefix, len));
    pos += kPrefix + len;
  }
}

// ---- Compression ("Chunk" compression field; registry "Compression formats") ----

enum class Compression { kNone, kZstd, kLz4 };

/// "" / "zstd" / "lz4"; std::invalid_argument otherwise.
Compression ParseCompression(std::string_view name);
std::string_view CompressionName(Compression c);

/// Reusable compression and decompression contexts (zstd, LZ4 frame).
class Codec {
 public:
  Codec();
  ~Codec();
  Codec(const Codec&) = delete;
  Codec& operator=(const Codec&) = delete;
  /// Compresses `src` into `dst` (replacing its content). Not for Compression::kNone.
  void Compress(Compression c, int level, std::span<const uint8_t> src, Buffer& dst);
  /// Decompresses one chunk's records into `dst`; throws FormatError if the data does not
  /// decompress to exactly `size` bytes or the compression is unknown.
  void Decompress(std::string_view compression, std::span<const uint8_t> src, uint64_t size,
                  Buffer& dst);

 private:
  struct Contexts;
  std::unique_ptr<Contexts> ctx_;
};

/// A chunk's uncompressed records, CRC-checked (uncompressed_crc 0 = not checked). `scratch` holds
/// them unless the chunk is uncompressed (then the result points into the chunk). Throws
/// FormatError.
std::span<const uint8_t> DecodeChunk(const ChunkView& chunk, Codec& codec, Buffer& scratch);

// ---- Files ----

/// A file opened for reading with pread(); every short read or error throws Error.
class InFile {
 public:
  explicit InFile(const std::filesystem::path& path);
  ~InFile();
  InFile(const InFile&) = delete;
  InFile& operator=(const InFile&) = delete;
  const std::filesystem::path& path() const { return path_; }
  const std::string& name() const { return name_; }
  uint64_t size() const { return size_; }
  void ReadAt(uint64_t offset, std::size_t n, uint8_t* dst) const;
  /// Replaces out's content with bytes [offset, offset + n).
  void ReadAt(uint64_t offset, std::size_t n, Buffer& out) const {
    out.resize(n);
    ReadAt(offset, n, out.data());
  }

 private:
  std::filesystem::path path_;
  std::string name_;
  int fd_{-1};
  uint64_t size_{0};
};

/// A file opened for writing; tracks the offset and a running CRC-32 of the bytes written since
/// the last ResetCrc(). Every failed call throws Error naming the file and errno's text.
class OutFile {
 public:
  explicit OutFile(const std::filesystem::path& path);
  ~OutFile();
  OutFile(const OutFile&) = delete;
  OutFile& operator=(const OutFile&) = delete;
  void Write(const void* p, std::size_t n);
  void Write(std::span<const uint8_t> b) { Write(b.data(), b.size()); }
  void Sync();
  void Close();
  uint64_t offset() const { return offset_; }
  uint32_t crc() const { return crc_; }
  void ResetCrc() { crc_ = 0; }
  const std::string& name() const { return name_; }

 private:
  [[noreturn]] void Fail(const char* what) const;
  std::string name_;
  int fd_{-1};
  uint64_t offset_{0};
  uint32_t crc_{0};
};

// ---- Building the data section and the summary ----

/// What the summary will hold; filled while writing, written by Finish().
class SummaryBuilder {
 public:
  bool HasSchema(uint16_t id) const;
  bool HasChannel(uint16_t id) const;
  void AddSchema(Schema s);
  void AddChannel(Channel c);
  void CountMessage(uint16_t channel_id, uint64_t log_time) {
    if (channel_id >= counts_.size()) counts_.resize(channel_id + 1u, 0);
    ++counts_[channel_id];
    ++message_count_;
    if (log_time < start_time_) start_time_ = log_time;
    if (log_time > end_time_) end_time_ = log_time;
  }
  /// One chunk and its message index records (channel id, file offset of the index record).
  void AddChunk(const ChunkInfo& info, uint64_t message_index_length,
                std::span<const std::pair<uint16_t, uint64_t>> index_offsets);
  void AddAttachment(AttachmentInfo a) { attachments_.push_back(std::move(a)); }
  void AddMetadata(MetadataInfo m) { metadata_.push_back(std::move(m)); }
  uint64_t message_count() const { return message_count_; }
  uint64_t chunk_count() const { return chunks_.size(); }

  /// Data End (CRC of everything written so far), the summary grouped by opcode, one Summary
  /// Offset per group, the Footer with the summary CRC, the magic.
  void Finish(OutFile& out) const;

 private:
  struct ChunkEntry {
    ChunkInfo info;  // compression kept as a short string (SSO: no allocation for "zstd"/"lz4")
    uint64_t message_index_length;
    uint32_t first_offset;  // into index_offsets_
    uint32_t offset_count;
  };
  std::vector<Schema> schemas_;    // sorted by id
  std::vector<Channel> channels_;  // sorted by id
  std::vector<uint64_t> counts_;   // messages per channel id
  uint64_t message_count_{0};
  uint64_t start_time_{UINT64_MAX};
  uint64_t end_time_{0};
  std::vector<ChunkEntry> chunks_;
  std::vector<std::pair<uint16_t, uint64_t>> index_offsets_;
  std::vector<AttachmentInfo> attachments_;
  std::vector<MetadataInfo> metadata_;
};

/// Collects (log_time, offset) per channel for one chunk and writes the Message Index records.
class MessageIndexer {
 public:
  void Note(uint16_t channel_id, uint64_t log_time, uint64_t offset_in_chunk) {
    if (channel_id >= entries_.size()) entries_.resize(channel_id + 1u);
    auto& e = entries_[channel_id];
    if (e.empty()) touched_.push_back(channel_id);
    e.emplace_back(log_time, offset_in_chunk);
  }
  bool empty() const { return touched_.empty(); }
  /// Appends one Message Index record per channel that has messages (by channel id) to `out`,
  /// whose first byte will be at file offset `file_offset`; fills `offsets` (channel, offset of
  /// its record). Then forgets the entries (keeping the capacity).
  void Emit(Buffer& out, uint64_t file_offset, std::vector<std::pair<uint16_t, uint64_t>>& offsets);

 private:
  std::vector<std::vector<std::pair<uint64_t, uint64_t>>> entries_;  // by channel id
  std::vector<uint16_t> touched_;
};

/// The open chunk: its uncompressed records, its message index and time range.
class ChunkBuilder {
 public:
  ChunkBuilder(Compression c, int level) : compression_(c), level_(level) {}
  Buffer& records() { return records_; }
  bool empty() const { return records_.empty(); }
  std::size_t size() const { return records_.size(); }
  void NoteMessage(uint16_t channel_id, uint64_t log_time, uint64_t offset_in_chunk) {
    index_.Note(channel_id, log_time, offset_in_chunk);
    if (log_time < start_time_) start_time_ = log_time;
    if (log_time > end_time_) end_time_ = log_time;
  }
  /// Writes the Chunk record and its Message Index records at the file's current offset, adds the
  /// chunk to `summary`, and empties the builder. No-op if empty.
  void Emit(OutFile& out, SummaryBuilder& summary);

 private:
  Compression compression_;
  int level_;
  Codec codec_;
  Buffer records_, compressed_, head_, index_buf_;
  MessageIndexer index_;
  std::vector<std::pair<uint16_t, uint64_t>> index_offsets_;
  uint64_t start_time_{UINT64_MAX};
  uint64_t end_time_{0};
};

// ---- Scanning the data section ----

struct ScanEnd {
  uint64_t stopped_at{0};  // first byte not consumed as part of a complete record
  bool data_end{false};    // stopped at a Data End record (the data section is complete)
  uint64_t data_end_offset{0};
  uint32_t stored_crc{0};    // Data End's data_section_crc
  uint32_t computed_crc{0};  // CRC of bytes [0, data_end_offset)
  bool footer{false};        // stopped at a Footer record (a file without Data End)
  std::string reason;        // why it stopped, if neither data_end nor footer
};

/// Reads the records after the leading magic one by one and calls
/// on_record(opcode, file offset, content) for each complete one until Data End or Footer
/// (neither is passed), or until the first record that is incomplete or has opcode 0x00.
/// The whole data section passes through memory one record at a time.
template <class F>
ScanEnd ScanDataSection(const InFile& f, Buffer& buf, F&& on_record) {
  ScanEnd end;
  uint8_t prefix[kPrefix];
  uint64_t pos = sizeof kMagic;
  uint32_t crc = Crc32(0, {kMagic, sizeof kMagic});
  const uint64_t size = f.size();
  while (true) {
    if (size - pos < kPrefix) {
      end.reason = pos == size ? "the file ends after the record before"
                               : "the file ends inside a record's opcode and length";
      break;
    }
    f.ReadAt(pos, kPrefix, prefix);
    const uint8_t op = prefix[0];
    const uint64_t len = Load64(prefix + 1);
    if (op == 0) {
      end.reason = "opcode 0x00 (not a record: zero-filled or garbage bytes)";
      break;
    }
    if (len > size - pos - kPrefix) {
      end.reason = std::string("incomplete ") + OpName(op) + " record: it claims " +
                   std::to_string(len) + " bytes, the file has " +
                   std::to_string(size - pos - kPrefix) + " more";
      break;
    }
    if (op == kOpDataEnd || op == kOpFooter) {
      f.ReadAt(pos + kPrefix, static_cast<std::size_t>(len), buf);
      if (op == kOpDataEnd) {
        end.data_end = true;
        end.data_end_offset = pos;
        end.computed_crc = crc;
        end.stored_crc = len >= 4 ? Load32(buf.data()) : 0;
        pos += kPrefix + len;
      } else {
        end.footer = true;
      }
      break;
    }
    f.ReadAt(pos + kPrefix, static_cast<std::size_t>(len), buf);
    crc = Crc32(crc, {prefix, kPrefix});
    crc = Crc32(crc, buf.span());
    on_record(op, pos, buf.span());
    pos += kPrefix + len;
  }
  end.stopped_at = pos;
  return end;
}

/// The footer at the end of the file, if the file ends with a Footer record and the magic.
struct FooterView {
  uint64_t offset;  // of the Footer record
  uint64_t summary_start;
  uint64_t summary_offset_start;
  uint32_t summary_crc;
};
std::optional<FooterView> ReadFooter(const InFile& f);

/// Throws Error unless the file starts with the magic of major version 0.
void CheckMagic(const InFile& f);
/// The summary CRC as the Footer defines it.
uint32_t ComputeSummaryCrc(const InFile& f, const FooterView& footer);
/// The Issue text for a file without a Footer.
std::string TruncationMessage(const ScanEnd& e);
std::string Hex(uint32_t v);

/// Error text "<file>: <what> at offset N: <message>".
std::string At(const std::string& file, const char* what, uint64_t offset, const std::string& msg);

}  // namespace vorloop::mcap::detail
