// vorloop::mcap: a small writer and reader of MCAP files (the container of rosbag2 and Foxglove),
// written from the MCAP Format Specification, major version 0 (magic "\x89MCAP0\r\n").
//
// Files this Writer produces:
//
//   Magic, Header,
//   { Chunk(Schema*, Channel*, Message*), Message Index* } ...   (plus Metadata, Attachment
//   records) Data End (data_section_crc), summary: Schema*, Channel*, Statistics, Chunk Index*,
//   Attachment Index*, Metadata Index*, summary offsets: one Summary Offset per group above, Footer
//   (summary_crc), Magic
//
// Every message is inside a chunk ("Use of chunk records": an indexed file keeps all messages in
// chunks). Schema and Channel records go into the chunk that is open when they are added, so they
// precede every message that uses them, also in a file cut off by a crash. Every CRC field of the
// spec is filled (chunk uncompressed_crc, attachment crc, data_section_crc, summary_crc).
//
// Durability: a chunk reaches the file when it is full (WriterOptions::chunk_size), on Flush() or
// on Close(). A file whose writer died is readable up to its last complete chunk (Reader,
// truncated()) and Recover() rewrites it as a complete file.
//
// Errors: every failed system call throws Error (a std::runtime_error) naming the file, the
// operation and errno's text; a Writer that saw an I/O error refuses further calls.
#pragma once

#include <cstdint>
#include <filesystem>
#include <iterator>
#include <map>
#include <memory>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace vorloop::mcap {

/// Any I/O failure or malformed/corrupted file content. The message names the file and, for
/// content problems, the byte offset.
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

using KeyValueMap = std::map<std::string, std::string>;

struct Schema {
  uint16_t id{0};
  std::string name;
  std::string encoding;  // e.g. "ros2msg", "ros2idl", "omgidl"; "" = no schema
  std::vector<uint8_t> data;
};

struct Channel {
  uint16_t id{0};
  uint16_t schema_id{0};  // 0 = no schema
  std::string topic;
  std::string message_encoding;  // e.g. "cdr"
  KeyValueMap metadata;
};

struct Statistics {
  uint64_t message_count{0};
  uint16_t schema_count{0};
  uint32_t channel_count{0};
  uint32_t attachment_count{0};
  uint32_t metadata_count{0};
  uint32_t chunk_count{0};
  uint64_t message_start_time{0};  // earliest log_time, 0 without messages
  uint64_t message_end_time{0};    // latest log_time, 0 without messages
  std::map<uint16_t, uint64_t> channel_message_counts;
};

struct WriterOptions {
  std::string profile;                   // Header.profile: "ros2", "" ...
  std::string library = "vorloop-mcap";  // Header.library
  /// A chunk is closed once its uncompressed records reach this many bytes.
  uint64_t chunk_size = 1024 * 1024;
  std::string compression;    // "zstd", "lz4" (LZ4 frame format) or "" (none)
  int compression_level = 0;  // 0 = the library's default level
};

/// Writes one MCAP file. Not thread-safe: one thread, or the caller's lock.
class Writer {
 public:
  /// Creates (or truncates) `path` and writes the magic and the Header. Throws Error if the file
  /// cannot be created or written, std::invalid_argument for an unknown compression.
  explicit Writer(const std::filesystem::path& path, WriterOptions options = {});
  /// Closes the file like Close() if that was not called and no error happened; an error is then
  /// printed to stderr (a destructor cannot throw).
  ~Writer();
  Writer(Writer&&) noexcept;
  Writer& operator=(Writer&&) noexcept;
  Writer(const Writer&) = delete;
  Writer& operator=(const Writer&) = delete;

  /// Returns the new schema's id (1, 2, ...).
  uint16_t AddSchema(std::string_view name, std::string_view encoding,
                     std::span<const uint8_t> data);
  uint16_t AddSchema(std::string_view name, std::string_view encoding, std::string_view data);
  /// Returns the new channel's id (1, 2, ...). schema_id 0 = no schema; any other id must come
  /// from AddSchema (std::invalid_argument otherwise).
  uint16_t AddChannel(uint16_t schema_id, std::string_view topic, std::string_view message_encoding,
                      const KeyValueMap& metadata = {});

  /// Appends one message to the open chunk; writes the chunk when it is full. Does not allocate
  /// once the buffers have grown to the chunk size (steady state).
  void Write(uint16_t channel_id, uint32_t sequence, uint64_t log_time_ns, uint64_t publish_time_ns,
             std::span<const uint8_t> data);

  /// Metadata and Attachment records are written to the file at once, outside chunks (the spec
  /// forbids attachments inside chunks).
  void AddMetadata(std::string_view name, const KeyValueMap& metadata);
  void AddAttachment(uint64_t log_time_ns, uint64_t create_time_ns, std::string_view name,
                     std::string_view media_type, std::span<const uint8_t> data);

  /// Writes the open chunk (if any) and its Message Index records; with sync, also fsync()s.
  /// The data is then in the kernel (or on disk with sync): a crash keeps it.
  void Flush(bool sync = false);

  /// Writes the open chunk, Data End, the summary, the summary offsets, the Footer and the magic,
  /// fsync()s and closes. Further calls throw std::logic_error.
  void Close();

  const std::filesystem::path& path() const;
  uint64_t message_count() const;
  /// Bytes in the file so far (the open chunk is not counted).
  uint64_t bytes_written() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

struct Header {
  std::string profile;
  std::string library;
};

/// One problem found in a file: its byte offset and what is wrong.
struct Issue {
  uint64_t offset{0};
  std::string message;
};

struct ChunkInfo {
  uint64_t offset{0};  // of the Chunk record
  uint64_t length{0};  // of the Chunk record, opcode and length prefix included
  uint64_t message_start_time{0};
  uint64_t message_end_time{0};
  std::string compression;
  uint64_t compressed_size{0};
  uint64_t uncompressed_size{0};
};

struct AttachmentInfo {
  uint64_t offset{0};  // of the Attachment record
  uint64_t length{0};
  uint64_t log_time{0};
  uint64_t create_time{0};
  uint64_t data_size{0};
  std::string name;
  std::string media_type;
};

struct Attachment {
  uint64_t log_time{0};
  uint64_t create_time{0};
  std::string name;
  std::string media_type;
  std::vector<uint8_t> data;
};

struct MetadataInfo {
  uint64_t offset{0};  // of the Metadata record
  uint64_t length{0};
  std::string name;
};

struct Metadata {
  std::string name;
  KeyValueMap entries;
};

/// One message as Reader::Messages() yields it. `data` points into the reader's buffer and is
/// valid until the iterator advances.
struct Message {
  const Channel* channel{nullptr};
  const Schema* schema{
      nullptr};  // null if the channel has no schema (schema_id 0) or an unknown one
  uint32_t sequence{0};
  uint64_t log_time{0};
  uint64_t publish_time{0};
  std::span<const uint8_t> data;
  /// File offset of the Chunk record holding the message (of the Message record if not chunked).
  uint64_t chunk_offset{0};
};

struct ReaderOptions {
  /// false: ignore the summary and scan the data section record by record (what Recover does).
  bool use_summary = true;
};

class MessageCursor;

class MessageIterator {
 public:
  using value_type = Message;
  using difference_type = std::ptrdiff_t;
  using iterator_category = std::input_iterator_tag;

  MessageIterator() = default;
  const Message& operator*() const;
  const Message* operator->() const { return &**this; }
  MessageIterator& operator++();
  void operator++(int) { ++*this; }
  bool operator==(std::default_sentinel_t) const;

 private:
  friend class MessageRange;
  explicit MessageIterator(MessageCursor* c) : cursor_(c) {}
  MessageCursor* cursor_{nullptr};
};

/// A single pass over the messages; each Reader::Messages() call starts a new, independent one.
class MessageRange {
 public:
  explicit MessageRange(std::unique_ptr<MessageCursor> cursor);
  ~MessageRange();
  MessageRange(MessageRange&&) noexcept;
  MessageRange& operator=(MessageRange&&) noexcept;
  /// Reads up to the first message; throws Error like operator++.
  MessageIterator begin();
  std::default_sentinel_t end() const { return {}; }

 private:
  std::unique_ptr<MessageCursor> cursor_;
};

/// Reads an MCAP file.
///
/// Opening: the leading magic is checked (Error if absent). If the file ends with a valid Footer
/// and magic, its summary is used: its CRC is checked, and Schema, Channel, Statistics, Chunk
/// Index, Attachment Index and Metadata Index records are taken from it. Otherwise (no footer: the
/// file was cut off; no summary; a summary that does not locate everything - no Chunk Index
/// records while there are messages, or fewer index records than its Statistics counts -; a
/// summary that fails its CRC or does not parse - these two are listed in issues()), the data
/// section is scanned record
/// by record from the start. The scan keeps every complete record, stops at Data End, at the first
/// record that is incomplete or has opcode 0 - the end of a cut-off file -, and skips a chunk that
/// fails its CRC or does not decompress (listed in issues()).
///
/// Messages() yields the messages in FILE ORDER: chunks by their offset in the file, and in each
/// chunk in record order. That is the order of the Writer::Write() calls, and log-time order only
/// if they were made in log-time order; the reader does not sort.
class Reader {
 public:
  explicit Reader(const std::filesystem::path& path, ReaderOptions options = {});
  ~Reader();
  Reader(Reader&&) noexcept;
  Reader& operator=(Reader&&) noexcept;
  Reader(const Reader&) = delete;
  Reader& operator=(const Reader&) = delete;

  const std::filesystem::path& path() const;
  uint64_t file_size() const;
  const Header& header() const;

  /// True if the summary section was found, passed its CRC and located the chunks.
  bool used_summary() const;
  /// True if the file does not end with a Footer and the magic (cut off mid-run).
  bool truncated() const;
  /// Where the data-section scan stopped: the offset of the first byte not read as part of a
  /// complete record (for a truncated file: where its usable content ends). The file size when
  /// the summary was used.
  uint64_t stopped_at() const;
  /// Problems found while opening: truncation, skipped chunks, CRC mismatches.
  const std::vector<Issue>& issues() const;

  const std::map<uint16_t, Schema>& schemas() const;
  const std::map<uint16_t, Channel>& channels() const;
  /// From the summary, or counted by the scan; nullopt if the summary has no Statistics record.
  const std::optional<Statistics>& statistics() const;
  /// The chunks Messages() reads, in file order.
  const std::vector<ChunkInfo>& chunks() const;
  const std::vector<AttachmentInfo>& attachments() const;
  const std::vector<MetadataInfo>& metadata_index() const;

  /// Reads one attachment; checks its CRC (Error on mismatch, naming the offset).
  Attachment ReadAttachment(const AttachmentInfo& info) const;
  /// Reads all Metadata records, in file order.
  std::vector<Metadata> ReadMetadata() const;

  /// All messages, in file order (see the class comment). A chunk that fails its CRC or its
  /// decompression throws Error naming the chunk's offset.
  MessageRange Messages() const;

  /// Reads the whole file and checks everything that has a CRC (data section, every chunk, every
  /// attachment, the summary) and that the summary's chunk indexes match the chunks; returns the
  /// problems (empty: the file is intact). Throws only for I/O errors.
  std::vector<Issue> Verify() const;

 private:
  friend class MessageCursor;
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

struct RecoverResult {
  bool input_truncated{false};
  uint64_t input_stopped_at{0};  // Reader::stopped_at() of the input
  uint64_t chunks{0};            // chunks copied
  uint64_t messages{0};
  std::vector<Issue> issues;  // the input's problems (skipped chunks, truncation)
};

/// Rewrites `in` (typically cut off by a crash) as a complete file `out`: the Header, every
/// complete and intact chunk copied byte for byte with newly computed Message Index records, the
/// Metadata and Attachment records, then Data End, a new summary, summary offsets and Footer.
/// Message, Schema and Channel records found outside chunks are put into new uncompressed chunks.
/// `out` is written as "<out>.tmp", fsync()ed and renamed, so it never exists half-written.
/// Throws Error for I/O errors or if `in` is not an MCAP file, std::invalid_argument if `in` and
/// `out` are the same file.
RecoverResult Recover(const std::filesystem::path& in, const std::filesystem::path& out);

}  // namespace vorloop::mcap
