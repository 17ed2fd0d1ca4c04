// Encoding, parsing, compression and file I/O of vorloop::mcap (see detail.h).
#include <fcntl.h>
#include <lz4frame.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>
#include <zstd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>

#include "common/mcap/detail.h"

namespace vorloop::mcap::detail {

const char* OpName(uint8_t op) {
  switch (op) {
    case kOpHeader:
      return "Header";
    case kOpFooter:
      return "Footer";
    case kOpSchema:
      return "Schema";
    case kOpChannel:
      return "Channel";
    case kOpMessage:
      return "Message";
    case kOpChunk:
      return "Chunk";
    case kOpMessageIndex:
      return "Message Index";
    case kOpChunkIndex:
      return "Chunk Index";
    case kOpAttachment:
      return "Attachment";
    case kOpAttachmentIndex:
      return "Attachment Index";
    case kOpStatistics:
      return "Statistics";
    case kOpMetadata:
      return "Metadata";
    case kOpMetadataIndex:
      return "Metadata Index";
    case kOpSummaryOffset:
      return "Summary Offset";
    case kOpDataEnd:
      return "Data End";
    default:
      return op >= 0x80 ? "private" : "unknown";
  }
}

uint32_t Crc32(uint32_t crc, std::span<const uint8_t> bytes) {
  uLong c = crc;
  std::size_t off = 0;
  while (off < bytes.size()) {  // zlib takes uInt lengths
    const auto n = static_cast<uInt>(std::min<std::size_t>(bytes.size() - off, 1u << 30));
    c = crc32(c, bytes.data() + off, n);
    off += n;
  }
  return static_cast<uint32_t>(c);
}

std::string At(const std::string& file, const char* what, uint64_t offset, const std::string& msg) {
  return file + ": " + what + " at offset " + std::to_string(offset) + ": " + msg;
}

// ---- Buffer ----

void Buffer::Regrow(std::size_t need) {
  const std::size_t cap = std::max<std::size_t>({need, cap_ * 2, 256});
  std::unique_ptr<uint8_t[]> p(new uint8_t[cap]);
  if (size_ != 0) std::memcpy(p.get(), p_.get(), size_);
  p_ = std::move(p);
  cap_ = cap;
}

void Buffer::EndLength32(std::size_t at) {
  const std::size_t n = size_ - at - 4;
  if (n > UINT32_MAX) throw std::length_error("mcap: a field exceeds the 4 GiB of a uint32 length");
  Store32(p_.get() + at, static_cast<uint32_t>(n));
}

void Buffer::PutString(std::string_view s) {
  if (s.size() > UINT32_MAX) throw std::length_error("mcap: a string exceeds 4 GiB");
  Put32(static_cast<uint32_t>(s.size()));
  PutRaw(s.data(), s.size());
}

void Buffer::PutBytes32(std::span<const uint8_t> b) {
  if (b.size() > UINT32_MAX) throw std::length_error("mcap: schema data exceeds 4 GiB");
  Put32(static_cast<uint32_t>(b.size()));
  PutRaw(b);
}

void Buffer::PutBytes64(std::span<const uint8_t> b) {
  Put64(b.size());
  PutRaw(b);
}

void Buffer::PutStringMap(const KeyValueMap& m) {
  const std::size_t at = BeginLength32();
  for (const auto& [k, v] : m) {
    PutString(k);
    PutString(v);
  }
  EndLength32(at);
}

// ---- Parser ----

const uint8_t* Parser::Take(std::size_t n, const char* field) {
  if (b_.size() - pos_ < n)
    throw FormatError(std::string(record_) + " record too short: field " + field + " needs " +
                      std::to_string(n) + " bytes at byte " + std::to_string(pos_) + " of " +
                      std::to_string(b_.size()));
  const uint8_t* p = b_.data() + pos_;
  pos_ += n;
  return p;
}

std::string_view Parser::StringView(const char* field) {
  const uint32_t n = U32(field);
  const uint8_t* p = Take(n, field);
  return {reinterpret_cast<const char*>(p), n};
}

std::span<const uint8_t> Parser::Bytes32(const char* field) {
  const uint32_t n = U32(field);
  return {Take(n, field), n};
}

std::span<const uint8_t> Parser::Bytes64(const char* field) {
  const uint64_t n = U64(field);
  if (n > b_.size() - pos_)
    throw FormatError(std::string(record_) + " record: field " + field + " claims " +
                      std::to_string(n) + " bytes, the record has " +
                      std::to_string(b_.size() - pos_) + " left");
  return {Take(static_cast<std::size_t>(n), field), static_cast<std::size_t>(n)};
}

KeyValueMap Parser::StringMap(const char* field) {
  Parser entries(Bytes32(field), record_);
  KeyValueMap m;
  while (!entries.Rest().empty()) {
    std::string k = entries.String(field);
    m[std::move(k)] = entries.String(field);
  }
  return m;
}

// ---- Records ----

Header ParseHeader(std::span<const uint8_t> c) {
  Parser p(c, "Header");
  Header h;
  h.profile = p.String("profile");
  h.library = p.String("library");
  return h;
}

Schema ParseSchema(std::span<const uint8_t> c) {
  Parser p(c, "Schema");
  Schema s;
  s.id = p.U16("id");
  s.name = p.String("name");
  s.encoding = p.String("encoding");
  const auto d = p.Bytes32("data");
  s.data.assign(d.begin(), d.end());
  return s;
}

Channel ParseChannel(std::span<const uint8_t> c) {
  Parser p(c, "Channel");
  Channel ch;
  ch.id = p.U16("id");
  ch.schema_id = p.U16("schema_id");
  ch.topic = p.String("topic");
  ch.message_encoding = p.String("message_encoding");
  ch.metadata = p.StringMap("metadata");
  return ch;
}

MessageView ParseMessage(std::span<const uint8_t> c) {
  Parser p(c, "Message");
  MessageView m;
  m.channel_id = p.U16("channel_id");
  m.sequence = p.U32("sequence");
  m.log_time = p.U64("log_time");
  m.publish_time = p.U64("publish_time");
  m.data = p.Rest();  // "Message": data runs to the end of the record
  return m;
}

ChunkView ParseChunk(std::span<const uint8_t> c) {
  Parser p(c, "Chunk");
  ChunkView v;
  v.message_start_time = p.U64("message_start_time");
  v.message_end_time = p.U64("message_end_time");
  v.uncompressed_size = p.U64("uncompressed_size");
  v.uncompressed_crc = p.U32("uncompressed_crc");
  v.compression = p.StringView("compression");
  v.records = p.Bytes64("records");
  return v;
}

AttachmentView ParseAttachment(std::span<const uint8_t> c) {
  Parser p(c, "Attachment");
  AttachmentView a;
  a.log_time = p.U64("log_time");
  a.create_time = p.U64("create_time");
  a.name = p.StringView("name");
  a.media_type = p.StringView("media_type");
  a.data = p.Bytes64("data");
  // "Attachment": crc covers the preceding fields of the record (its content, not the prefix).
  a.computed_crc = Crc32(0, c.first(p.pos()));
  a.crc = p.U32("crc");
  return a;
}

Metadata ParseMetadata(std::span<const uint8_t> c) {
  Parser p(c, "Metadata");
  Metadata m;
  m.name = p.String("name");
  m.entries = p.StringMap("metadata");
  return m;
}

Statistics ParseStatistics(std::span<const uint8_t> c) {
  Parser p(c, "Statistics");
  Statistics s;
  s.message_count = p.U64("message_count");
  s.schema_count = p.U16("schema_count");
  s.channel_count = p.U32("channel_count");
  s.attachment_count = p.U32("attachment_count");
  s.metadata_count = p.U32("metadata_count");
  s.chunk_count = p.U32("chunk_count");
  s.message_start_time = p.U64("message_start_time");
  s.message_end_time = p.U64("message_end_time");
  Parser counts(p.Bytes32("channel_message_counts"), "Statistics");
  while (!counts.Rest().empty()) {
    const uint16_t id = counts.U16("channel_message_counts");
    s.channel_message_counts[id] = counts.U64("channel_message_counts");
  }
  return s;
}

ChunkIndexView ParseChunkIndex(std::span<const uint8_t> c) {
  Parser p(c, "Chunk Index");
  ChunkIndexView v;
  v.info.message_start_time = p.U64("message_start_time");
  v.info.message_end_time = p.U64("message_end_time");
  v.info.offset = p.U64("chunk_start_offset");
  v.info.length = p.U64("chunk_length");
  p.Bytes32("message_index_offsets");  // the reader scans whole chunks, not message indexes
  v.message_index_length = p.U64("message_index_length");
  v.info.compression = p.String("compression");
  v.info.compressed_size = p.U64("compressed_size");
  v.info.uncompressed_size = p.U64("uncompressed_size");
  return v;
}

AttachmentInfo ParseAttachmentIndex(std::span<const uint8_t> c) {
  Parser p(c, "Attachment Index");
  AttachmentInfo a;
  a.offset = p.U64("offset");
  a.length = p.U64("length");
  a.log_time = p.U64("log_time");
  a.create_time = p.U64("create_time");
  a.data_size = p.U64("data_size");
  a.name = p.String("name");
  a.media_type = p.String("media_type");
  return a;
}

MetadataInfo ParseMetadataIndex(std::span<const uint8_t> c) {
  Parser p(c, "Metadata Index");
  MetadataInfo m;
  m.offset = p.U64("offset");
  m.length = p.U64("length");
  m.name = p.String("name");
  return m;
}

// ---- Compression ----

Compression ParseCompression(std::string_view name) {
  if (name.empty()) return Compression::kNone;
  if (name == "zstd") return Compression::kZstd;
  if (name == "lz4") return Compression::kLz4;
  throw std::invalid_argument("mcap: unknown compression \"" + std::string(name) +
                              "\" (expected \"zstd\", \"lz4\" or \"\")");
}

std::string_view CompressionName(Compression c) {
  switch (c) {
    case Compression::kZstd:
      return "zstd";
    case Compression::kLz4:
      return "lz4";
    case Compression::kNone:
      break;
  }
  return "";
}

struct Codec::Contexts {
  ZSTD_CCtx* zstd_c{nullptr};
  ZSTD_DCtx* zstd_d{nullptr};
  LZ4F_cctx* lz4_c{nullptr};
  LZ4F_dctx* lz4_d{nullptr};
  ~Contexts() {
    ZSTD_freeCCtx(zstd_c);
    ZSTD_freeDCtx(zstd_d);
    if (lz4_c != nullptr) LZ4F_freeCompressionContext(lz4_c);
    if (lz4_d != nullptr) LZ4F_freeDecompressionContext(lz4_d);
  }
};

Codec::Codec() : ctx_(std::make_unique<Contexts>()) {}
Codec::~Codec() = default;

void Codec::Compress(Compression c, int level, std::span<const uint8_t> src, Buffer& dst) {
  if (c == Compression::kZstd) {
    if (ctx_->zstd_c == nullptr && (ctx_->zstd_c = ZSTD_createCCtx()) == nullptr)
      throw std::bad_alloc();
    dst.resize(ZSTD_compressBound(src.size()));
    const std::size_t r =
        ZSTD_compressCCtx(ctx_->zstd_c, dst.data(), dst.size(), src.data(), src.size(), level);
    if (ZSTD_isError(r) != 0)
      throw Error(std::string("mcap: zstd compression failed: ") + ZSTD_getErrorName(r));
    dst.resize(r);
    return;
  }
  if (c == Compression::kLz4) {
    if (ctx_->lz4_c == nullptr &&
        LZ4F_isError(LZ4F_createCompressionContext(&ctx_->lz4_c, LZ4F_VERSION)) != 0)
      throw std::bad_alloc();
    LZ4F_preferences_t prefs;
    std::memset(&prefs, 0, sizeof prefs);
    prefs.frameInfo.contentSize = src.size();  // lets a reader size its buffer from the frame
    prefs.compressionLevel = level;
    prefs.autoFlush = 1;  // everything leaves in compressUpdate; compressEnd adds the end mark
    const std::size_t cap = LZ4F_compressFrameBound(src.size(), &prefs);
    dst.resize(cap);
    std::size_t at = 0;
    const auto check = [](std::size_t r) {
      if (LZ4F_isError(r) != 0)
        throw Error(std::string("mcap: lz4 compression failed: ") + LZ4F_getErrorName(r));
      return r;
    };
    at += check(LZ4F_compressBegin(ctx_->lz4_c, dst.data(), cap, &prefs));
    at += check(LZ4F_compressUpdate(ctx_->lz4_c, dst.data() + at, cap - at, src.data(), src.size(),
                                    nullptr));
    at += check(LZ4F_compressEnd(ctx_->lz4_c, dst.data() + at, cap - at, nullptr));
    dst.resize(at);
    return;
  }
  throw std::logic_error("mcap: Codec::Compress without compression");
}

void Codec::Decompress(std::string_view compression, std::span<const uint8_t> src, uint64_t size,
                       Buffer& dst) {
  // A corrupted uncompressed_size must not make us allocate without bound.
  constexpr uint64_t kMaxChunk = uint64_t{1} << 34;
  if (size > kMaxChunk)
    throw FormatError("uncompressed_size " + std::to_string(size) + " is implausible");
  if (compression == "zstd") {
    const unsigned long long frame = ZSTD_getFrameContentSize(src.data(), src.size());
    if (frame == ZSTD_CONTENTSIZE_ERROR) throw FormatError("not zstd data");
    if (frame != ZSTD_CONTENTSIZE_UNKNOWN && frame != size)
      throw FormatError("zstd frame holds " + std::to_string(frame) +
                        " bytes, uncompressed_size says " + std::to_string(size));
    if (ctx_->zstd_d == nullptr && (ctx_->zstd_d = ZSTD_createDCtx()) == nullptr)
      throw std::bad_alloc();
    dst.resize(static_cast<std::size_t>(size));
    const std::size_t r =
        ZSTD_decompressDCtx(ctx_->zstd_d, dst.data(), dst.size(), src.data(), src.size());
    if (ZSTD_isError(r) != 0)
      throw FormatError(std::string("zstd decompression failed: ") + ZSTD_getErrorName(r));
    if (r != size)
      throw FormatError("zstd data decompresses to " + std::to_string(r) +
                        " bytes, uncompressed_size says " + std::to_string(size));
    return;
  }
  if (compression == "lz4") {
    if (ctx_->lz4_d == nullptr &&
        LZ4F_isError(LZ4F_createDecompressionContext(&ctx_->lz4_d, LZ4F_VERSION)) != 0)
      throw std::bad_alloc();
    LZ4F_resetDecompressionContext(ctx_->lz4_d);
    dst.resize(static_cast<std::size_t>(size));
    std::size_t in = 0, out = 0;
    while (true) {
      std::size_t in_n = src.size() - in, out_n = dst.size() - out;
      const std::size_t r =
          LZ4F_decompress(ctx_->lz4_d, dst.data() + out, &out_n, src.data() + in, &in_n, nullptr);
      if (LZ4F_isError(r) != 0) {
        LZ4F_resetDecompressionContext(ctx_->lz4_d);
        throw FormatError(std::string("lz4 decompression failed: ") + LZ4F_getErrorName(r));
      }
      in += in_n;
      out += out_n;
      if (r == 0 && in == src.size()) break;  // frame complete, input used up
      if (in_n == 0 && out_n == 0) {
        LZ4F_resetDecompressionContext(ctx_->lz4_d);
        throw FormatError(in == src.size()
                              ? "lz4 frame is cut off"
                              : "lz4 data decompresses to more than uncompressed_size " +
                                    std::to_string(size));
      }
    }
    if (out != size)
      throw FormatError("lz4 data decompresses to " + std::to_string(out) +
                        " bytes, uncompressed_size says " + std::to_string(size));
    return;
  }
  throw FormatError("unknown compression \"" + std::string(compression) + "\"");
}

std::span<const uint8_t> DecodeChunk(const ChunkView& chunk, Codec& codec, Buffer& scratch) {
  std::span<const uint8_t> records;
  if (chunk.compression.empty()) {
    if (chunk.records.size() != chunk.uncompressed_size)
      throw FormatError("uncompressed chunk holds " + std::to_string(chunk.records.size()) +
                        " bytes, uncompressed_size says " +
                        std::to_string(chunk.uncompressed_size));
    records = chunk.records;
  } else {
    codec.Decompress(chunk.compression, chunk.records, chunk.uncompressed_size, scratch);
    records = scratch.span();
  }
  // "Chunk": uncompressed_crc 0 means no CRC.
  if (chunk.uncompressed_crc != 0) {
    const uint32_t crc = Crc32(0, records);
    if (crc != chunk.uncompressed_crc)
      throw FormatError("CRC mismatch: uncompressed_crc is " +
                        std::to_string(chunk.uncompressed_crc) + ", the records compute " +
                        std::to_string(crc));
  }
  return records;
}

// ---- Files ----

InFile::InFile(const std::filesystem::path& path) : path_(path), name_(path.string()) {
  fd_ = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd_ < 0) throw Error(name_ + ": cannot open: " + std::strerror(errno));
  struct stat st {};
  if (::fstat(fd_, &st) != 0) {
    const int e = errno;
    ::close(fd_);
    throw Error(name_ + ": fstat failed: " + std::strerror(e));
  }
  size_ = static_cast<uint64_t>(st.st_size);
}

InFile::~InFile() {
  if (fd_ >= 0) ::close(fd_);
}

void InFile::ReadAt(uint64_t offset, std::size_t n, uint8_t* dst) const {
  std::size_t done = 0;
  while (done < n) {
    const ssize_t r = ::pread(fd_, dst + done, n - done, static_cast<off_t>(offset + done));
    if (r < 0 && errno == EINTR) continue;
    if (r < 0)
      throw Error(name_ + ": read of " + std::to_string(n) + " bytes at offset " +
                  std::to_string(offset) + " failed: " + std::strerror(errno));
    if (r == 0)
      throw Error(name_ + ": read of " + std::to_string(n) + " bytes at offset " +
                  std::to_string(offset) +
                  " hit the end of the file (was it truncated while open?)");
    done += static_cast<std::size_t>(r);
  }
}

OutFile::OutFile(const std::filesystem::path& path) : name_(path.string()) {
  fd_ = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd_ < 0) Fail("open");
}

OutFile::~OutFile() {
  if (fd_ >= 0) ::close(fd_);
}

void OutFile::Fail(const char* what) const {
  throw Error(name_ + ": " + what + " failed at offset " + std::to_string(offset_) + ": " +
              std::strerror(errno));
}

void OutFile::Write(const void* p, std::size_t n) {
  const auto* b = static_cast<const uint8_t*>(p);
  std::size_t done = 0;
  while (done < n) {
    const ssize_t r = ::write(fd_, b + done, n - done);
    if (r < 0 && errno == EINTR) continue;
    if (r < 0) Fail("write");
    if (r == 0) {
      errno = EIO;  // write(2) of a nonzero count never returns 0 without an error
      Fail("write");
    }
    done += static_cast<std::size_t>(r);
  }
  crc_ = Crc32(crc_, {b, n});
  offset_ += n;
}

void OutFile::Sync() {
  if (::fsync(fd_) != 0) Fail("fsync");
}

void OutFile::Close() {
  const int fd = fd_;
  fd_ = -1;
  if (::close(fd) != 0) Fail("close");
}

std::optional<FooterView> ReadFooter(const InFile& f) {
  const uint64_t size = f.size();
  if (size < sizeof kMagic + kFooterRecord + sizeof kMagic) return std::nullopt;
  uint8_t tail[kFooterRecord + sizeof kMagic];
  f.ReadAt(size - sizeof tail, sizeof tail, tail);
  if (std::memcmp(tail + kFooterRecord, kMagic, sizeof kMagic) != 0) return std::nullopt;
  if (tail[0] != kOpFooter || Load64(tail + 1) != kFooterContent) return std::nullopt;
  FooterView v;
  v.offset = size - sizeof tail;
  v.summary_start = Load64(tail + kPrefix);
  v.summary_offset_start = Load64(tail + kPrefix + 8);
  v.summary_crc = Load32(tail + kPrefix + 16);
  const bool start_ok =
      v.summary_start == 0 || (v.summary_start >= sizeof kMagic && v.summary_start <= v.offset);
  const bool offsets_ok =
      v.summary_offset_start == 0 ||
      (v.summary_offset_start >= v.summary_start && v.summary_offset_start <= v.offset);
  if (!start_ok || !offsets_ok) return std::nullopt;
  return v;
}

}  // namespace vorloop::mcap::detail
