// vorloop::mcap::Reader: summary-based opening, the record-by-record scan of files without a usable
// summary, message iteration, verification.
#include <algorithm>
#include <cstdio>
#include <set>

#include "common/mcap/detail.h"

namespace vorloop::mcap {

using detail::Buffer;
using detail::FormatError;
using detail::kPrefix;

namespace detail {

void CheckMagic(const InFile& f) {
  uint8_t m[sizeof kMagic];
  if (f.size() < sizeof m)
    throw Error(f.name() + ": not an MCAP file: " + std::to_string(f.size()) +
                " bytes, shorter than the magic");
  f.ReadAt(0, sizeof m, m);
  if (std::memcmp(m, kMagic, 5) != 0) throw Error(f.name() + ": not an MCAP file (no magic)");
  if (m[5] != kMagic[5])
    throw Error(f.name() + ": MCAP major version '" + std::string(1, static_cast<char>(m[5])) +
                "', this reader knows '0'");
  if (std::memcmp(m, kMagic, sizeof m) != 0)
    throw Error(f.name() + ": not an MCAP file (bad magic)");
}

uint32_t ComputeSummaryCrc(const InFile& f, const FooterView& footer) {
  // "Footer": from the summary start through summary_offset_start in the footer record.
  const uint64_t end = footer.offset + kPrefix + 16;
  Buffer b;
  uint32_t crc = 0;
  for (uint64_t at = footer.summary_start; at < end;) {
    const auto n = static_cast<std::size_t>(std::min<uint64_t>(end - at, 1 << 20));
    f.ReadAt(at, n, b);
    crc = Crc32(crc, b.span());
    at += n;
  }
  return crc;
}

std::string TruncationMessage(const ScanEnd& e) {
  if (e.data_end)
    return "the file ends without a Footer: the data section is complete (Data End found), the "
           "summary is cut off";
  return "the file ends without a Footer (cut off mid-run?); the scan stopped here: " + e.reason;
}

std::string Hex(uint32_t v) {
  char s[16];
  std::snprintf(s, sizeof s, "0x%08x", v);
  return s;
}

}  // namespace detail

struct Reader::Impl {
  detail::InFile file;
  ReaderOptions options;
  Header header;
  bool used_summary{false};
  bool truncated{false};
  uint64_t stopped_at{0};
  std::vector<Issue> issues;
  std::map<uint16_t, Schema> schemas;
  std::map<uint16_t, Channel> channels;
  std::optional<Statistics> statistics;
  std::vector<ChunkInfo> chunks;
  std::vector<uint64_t> segments;  // offsets of the Chunk (and unchunked Message) records to read
  std::vector<AttachmentInfo> attachments;
  std::vector<MetadataInfo> metadata;
  std::optional<detail::FooterView> footer;

  Impl(const std::filesystem::path& p, ReaderOptions o) : file(p), options(o) {
    detail::CheckMagic(file);
    footer = detail::ReadFooter(file);
    truncated = !footer.has_value();
    if (footer && options.use_summary && footer->summary_start != 0 && OpenSummary()) return;
    Scan();
  }

  void ClearContent() {
    schemas.clear();
    channels.clear();
    statistics.reset();
    chunks.clear();
    segments.clear();
    attachments.clear();
    metadata.clear();
  }

  // Uses the summary; false (and nothing kept) if it does not locate the messages.
  bool OpenSummary() {
    const uint64_t start = footer->summary_start;
    if (footer->summary_crc != 0) {
      const uint32_t crc = detail::ComputeSummaryCrc(file, *footer);
      if (crc != footer->summary_crc) {
        issues.push_back({start, "summary CRC mismatch: the Footer stores " +
                                     detail::Hex(footer->summary_crc) + ", the summary computes " +
                                     detail::Hex(crc) + "; the data section was scanned instead"});
        return false;
      }
    }
    Buffer b;
    file.ReadAt(start, static_cast<std::size_t>(footer->offset - start), b);
    uint64_t at = start;
    try {
      detail::ForEachRecord(b.span(), [&](uint8_t op, std::size_t pos, std::span<const uint8_t> c) {
        at = start + pos;
        switch (op) {
          case detail::kOpSchema: {
            Schema s = detail::ParseSchema(c);
            if (s.id != 0) schemas.emplace(s.id, std::move(s));  // "Schema": id 0 is invalid
            break;
          }
          case detail::kOpChannel: {
            Channel ch = detail::ParseChannel(c);
            channels.emplace(ch.id, std::move(ch));
            break;
          }
          case detail::kOpStatistics:
            statistics = detail::ParseStatistics(c);
            break;
          case detail::kOpChunkIndex: {
            ChunkInfo info = detail::ParseChunkIndex(c).info;
            if (info.offset < sizeof detail::kMagic || info.length < kPrefix ||
                info.offset + info.length > start)
              throw FormatError("Chunk Index points outside the data section (offset " +
                                std::to_string(info.offset) + ", length " +
                                std::to_string(info.length) + ")");
            chunks.push_back(std::move(info));
            break;
          }
          case detail::kOpAttachmentIndex:
            attachments.push_back(detail::ParseAttachmentIndex(c));
            break;
          case detail::kOpMetadataIndex:
            metadata.push_back(detail::ParseMetadataIndex(c));
            break;
          default:  // Summary Offset records and records of later spec versions
            break;
        }
      });
    } catch (const FormatError& e) {
      issues.push_back({at, std::string("summary does not parse: ") + e.what() +
                                "; the data section was scanned instead"});
      ClearContent();
      return false;
    }
    // Without Chunk Index records, messages (if any) are found only by scanning. The index groups
    // are optional, so a file can hold attachments or metadata its summary does not index: when
    // the Statistics counts disagree with the indexes, scanning finds them.
    const bool locates_messages = !chunks.empty() || (statistics && statistics->message_count == 0);
    const bool indexes_complete =
        !statistics || (statistics->chunk_count == chunks.size() &&
                        statistics->attachment_count == attachments.size() &&
                        statistics->metadata_count == metadata.size());
    if (!locates_messages || !indexes_complete) {
      ClearContent();
      return false;
    }
    std::sort(chunks.begin(), chunks.end(),
              [](const ChunkInfo& a, const ChunkInfo& b) { return a.offset < b.offset; });
    for (const ChunkInfo& c : chunks) segments.push_back(c.offset);
    ReadHeader();
    used_summary = true;
    stopped_at = file.size();
    return true;
  }

  void ReadHeader() {
    uint8_t prefix[kPrefix];
    if (file.size() < sizeof detail::kMagic + kPrefix) return;
    file.ReadAt(sizeof detail::kMagic, kPrefix, prefix);
    const uint64_t len = detail::Load64(prefix + 1);
    if (prefix[0] != detail::kOpHeader || len > file.size() - sizeof detail::kMagic - kPrefix) {
      issues.push_back({sizeof detail::kMagic, "the first record is not a Header"});
      return;
    }
    Buffer b;
    file.ReadAt(sizeof detail::kMagic + kPrefix, static_cast<std::size_t>(len), b);
    try {
      header = detail::ParseHeader(b.span());
    } catch (const FormatError& e) {
      issues.push_back({sizeof detail::kMagic, e.what()});
    }
  }

  void AddSchema(Schema s) {
    if (s.id != 0) schemas.emplace(s.id, std::move(s));
  }
  void AddChannel(Channel c) { channels.emplace(c.id, std::move(c)); }

  void Scan() {
    detail::Codec codec;
    Buffer buf, scratch;
    Statistics st;
    uint64_t start_time = UINT64_MAX, end_time = 0;
    bool first = true;
    const auto count = [&](uint16_t channel, uint64_t t) {
      ++st.message_count;
      ++st.channel_message_counts[channel];
      start_time = std::min(start_time, t);
      end_time = std::max(end_time, t);
    };
    const detail::ScanEnd end = detail::ScanDataSection(
        file, buf, [&](uint8_t op, uint64_t off, std::span<const uint8_t> c) {
          if (first && op != detail::kOpHeader)
            issues.push_back({off, std::string("the first record is a ") + detail::OpName(op) +
                                       " record, not a Header"});
          try {
            switch (op) {
              case detail::kOpHeader:
                if (first) header = detail::ParseHeader(c);
                break;
              case detail::kOpSchema:
                AddSchema(detail::ParseSchema(c));
                break;
              case detail::kOpChannel:
                AddChannel(detail::ParseChannel(c));
                break;
              case detail::kOpMessage: {
                const detail::MessageView m = detail::ParseMessage(c);
                if (channels.count(m.channel_id) == 0)
                  throw FormatError("message on channel " + std::to_string(m.channel_id) +
                                    ", which no earlier Channel record defines");
                count(m.channel_id, m.log_time);
                segments.push_back(off);
                break;
              }
              case detail::kOpChunk:
                ScanChunk(off, c, codec, scratch, count);
                break;
              case detail::kOpAttachment: {
                const detail::AttachmentView a = detail::ParseAttachment(c);
                if (a.crc != 0 && a.crc != a.computed_crc)
                  issues.push_back({off, "Attachment \"" + std::string(a.name) +
                                             "\": CRC mismatch: stored " + detail::Hex(a.crc) +
                                             ", computed " + detail::Hex(a.computed_crc)});
                AttachmentInfo info;
                info.offset = off;
                info.length = kPrefix + c.size();
                info.log_time = a.log_time;
                info.create_time = a.create_time;
                info.data_size = a.data.size();
                info.name = a.name;
                info.media_type = a.media_type;
                attachments.push_back(std::move(info));
                break;
              }
              case detail::kOpMetadata:
                metadata.push_back({off, kPrefix + c.size(), detail::ParseMetadata(c).name});
                break;
              default:  // Message Index (whole chunks are read), private and future records
                break;
            }
          } catch (const FormatError& e) {
            issues.push_back(
                {off, std::string(detail::OpName(op)) + " record: " + e.what() + "; skipped"});
          }
          first = false;
        });
    stopped_at = end.stopped_at;
    if (end.data_end && end.stored_crc != 0 && end.stored_crc != end.computed_crc)
      issues.push_back({end.data_end_offset, "data section CRC mismatch: Data End stores " +
                                                 detail::Hex(end.stored_crc) +
                                                 ", the bytes before it compute " +
                                                 detail::Hex(end.computed_crc)});
    if (truncated) {
      issues.push_back({end.stopped_at, detail::TruncationMessage(end)});
    } else if (!end.data_end && !end.footer) {
      issues.push_back(
          {end.stopped_at, "the data section scan stopped before Data End: " + end.reason});
    }
    st.schema_count = static_cast<uint16_t>(schemas.size());
    st.channel_count = static_cast<uint32_t>(channels.size());
    st.attachment_count = static_cast<uint32_t>(attachments.size());
    st.metadata_count = static_cast<uint32_t>(metadata.size());
    st.chunk_count = static_cast<uint32_t>(chunks.size());
    st.message_start_time = st.message_count != 0 ? start_time : 0;
    st.message_end_time = st.message_count != 0 ? end_time : 0;
    statistics = std::move(st);
  }

  // Decodes a chunk and takes its schemas, channels and message counts; a chunk that fails is
  // taken with nothing (FormatError).
  template <class Count>
  void ScanChunk(uint64_t off, std::span<const uint8_t> c, detail::Codec& codec, Buffer& scratch,
                 Count& count) {
    const detail::ChunkView v = detail::ParseChunk(c);
    const std::span<const uint8_t> records = detail::DecodeChunk(v, codec, scratch);
    std::vector<Schema> new_schemas;
    std::vector<Channel> new_channels;
    std::vector<std::pair<uint16_t, uint64_t>> messages;
    std::set<uint16_t> known;
    detail::ForEachRecord(records, [&](uint8_t op, std::size_t, std::span<const uint8_t> r) {
      if (op == detail::kOpSchema) {
        new_schemas.push_back(detail::ParseSchema(r));
      } else if (op == detail::kOpChannel) {
        new_channels.push_back(detail::ParseChannel(r));
        known.insert(new_channels.back().id);
      } else if (op == detail::kOpMessage) {
        const detail::MessageView m = detail::ParseMessage(r);
        if (channels.count(m.channel_id) == 0 && known.count(m.channel_id) == 0)
          throw FormatError("message on channel " + std::to_string(m.channel_id) +
                            ", which no earlier Channel record defines");
        messages.emplace_back(m.channel_id, m.log_time);
      }
    });
    for (Schema& s : new_schemas) AddSchema(std::move(s));
    for (Channel& ch : new_channels) AddChannel(std::move(ch));
    for (const auto& [channel, t] : messages) count(channel, t);
    ChunkInfo info;
    info.offset = off;
    info.length = kPrefix + c.size();
    info.message_start_time = v.message_start_time;
    info.message_end_time = v.message_end_time;
    info.compression = v.compression;
    info.compressed_size = v.records.size();
    info.uncompressed_size = v.uncompressed_size;
    chunks.push_back(std::move(info));
    segments.push_back(off);
  }

  // Reads one whole record at `offset` (prefix included) into `out`; checks the opcode.
  void ReadRecord(uint64_t offset, uint8_t op, Buffer& out) const {
    uint8_t prefix[kPrefix];
    if (offset > file.size() || file.size() - offset < kPrefix)
      throw Error(detail::At(file.name(), detail::OpName(op), offset,
                             "the record lies beyond the end of the file"));
    file.ReadAt(offset, kPrefix, prefix);
    const uint64_t len = detail::Load64(prefix + 1);
    if (prefix[0] != op)
      throw Error(detail::At(
          file.name(), detail::OpName(op), offset,
          std::string("found a ") + detail::OpName(prefix[0]) + " record there instead"));
    if (len > file.size() - offset - kPrefix)
      throw Error(detail::At(file.name(), detail::OpName(op), offset,
                             "the record runs past the end of the file"));
    file.ReadAt(offset, static_cast<std::size_t>(kPrefix + len), out);
  }
};

// ---- Message iteration ----

class MessageCursor {
 public:
  explicit MessageCursor(const Reader::Impl& r) : r_(r) {}

  bool done() const { return done_; }
  const Message& current() const { return msg_; }

  void Start() {
    if (!started_) {
      started_ = true;
      Next();
    }
  }

  void Next() {
    while (true) {
      if (pos_ < records_.size()) {
        if (NextInRecords()) return;
        continue;
      }
      if (segment_ == r_.segments.size()) {
        done_ = true;
        return;
      }
      LoadSegment(r_.segments[segment_++]);
    }
  }

 private:
  void LoadSegment(uint64_t offset) {
    uint8_t prefix[kPrefix];
    r_.file.ReadAt(offset, kPrefix, prefix);
    const uint8_t op = prefix[0];
    r_.ReadRecord(offset, op == detail::kOpMessage ? detail::kOpMessage : detail::kOpChunk, raw_);
    chunk_offset_ = offset;
    pos_ = 0;
    if (op == detail::kOpMessage) {
      records_ = raw_.span();  // one unchunked Message record
      return;
    }
    try {
      const detail::ChunkView v = detail::ParseChunk(raw_.span().subspan(kPrefix));
      records_ = detail::DecodeChunk(v, codec_, scratch_);
    } catch (const FormatError& e) {
      records_ = {};
      throw Error(detail::At(r_.file.name(), "chunk", offset, e.what()));
    }
  }

  // Takes the next record of the current chunk; true if it was a message.
  bool NextInRecords() {
    const std::size_t at = pos_;
    if (records_.size() - at < kPrefix) Fail(at, "record cut off");
    const uint8_t op = records_[at];
    const uint64_t len = detail::Load64(records_.data() + at + 1);
    if (len > records_.size() - at - kPrefix) Fail(at, "record runs past the end of the chunk");
    pos_ = at + kPrefix + static_cast<std::size_t>(len);
    const std::span<const uint8_t> c = records_.subspan(at + kPrefix, len);
    try {
      if (op == detail::kOpMessage) {
        const detail::MessageView m = detail::ParseMessage(c);
        msg_.channel = FindChannel(m.channel_id);
        if (msg_.channel == nullptr)
          Fail(at, "message on channel " + std::to_string(m.channel_id) +
                       ", which no Channel record defines");
        msg_.schema = FindSchema(msg_.channel->schema_id);
        msg_.sequence = m.sequence;
        msg_.log_time = m.log_time;
        msg_.publish_time = m.publish_time;
        msg_.data = m.data;
        msg_.chunk_offset = chunk_offset_;
        return true;
      }
      // A file whose summary lacks some Schema/Channel record still reads.
      if (op == detail::kOpSchema) {
        Schema s = detail::ParseSchema(c);
        if (s.id != 0 && r_.schemas.count(s.id) == 0) extra_schemas_.emplace(s.id, std::move(s));
      } else if (op == detail::kOpChannel) {
        Channel ch = detail::ParseChannel(c);
        if (r_.channels.count(ch.id) == 0) extra_channels_.emplace(ch.id, std::move(ch));
      }
    } catch (const FormatError& e) {
      Fail(at, e.what());
    }
    return false;
  }

  const Channel* FindChannel(uint16_t id) const {
    if (auto it = r_.channels.find(id); it != r_.channels.end()) return &it->second;
    if (auto it = extra_channels_.find(id); it != extra_channels_.end()) return &it->second;
    return nullptr;
  }
  const Schema* FindSchema(uint16_t id) const {
    if (id == 0) return nullptr;
    if (auto it = r_.schemas.find(id); it != r_.schemas.end()) return &it->second;
    if (auto it = extra_schemas_.find(id); it != extra_schemas_.end()) return &it->second;
    return nullptr;
  }

  [[noreturn]] void Fail(std::size_t at, const std::string& what) const {
    throw Error(detail::At(r_.file.name(), "chunk", chunk_offset_,
                           "record at byte " + std::to_string(at) + ": " + what));
  }

  const Reader::Impl& r_;
  bool started_{false};
  bool done_{false};
  std::size_t segment_{0};
  Buffer raw_, scratch_;
  detail::Codec codec_;
  std::span<const uint8_t> records_;
  std::size_t pos_{0};
  uint64_t chunk_offset_{0};
  Message msg_;
  std::map<uint16_t, Schema> extra_schemas_;
  std::map<uint16_t, Channel> extra_channels_;
};

const Message& MessageIterator::operator*() const { return cursor_->current(); }
MessageIterator& MessageIterator::operator++() {
  cursor_->Next();
  return *this;
}
bool MessageIterator::operator==(std::default_sentinel_t) const {
  return cursor_ == nullptr || cursor_->done();
}

MessageRange::MessageRange(std::unique_ptr<MessageCursor> cursor) : cursor_(std::move(cursor)) {}
MessageRange::~MessageRange() = default;
MessageRange::MessageRange(MessageRange&&) noexcept = default;
MessageRange& MessageRange::operator=(MessageRange&&) noexcept = default;
MessageIterator MessageRange::begin() {
  cursor_->Start();
  return MessageIterator(cursor_.get());
}

// ---- Reader ----

Reader::Reader(const std::filesystem::path& path, ReaderOptions options)
    : impl_(std::make_unique<Impl>(path, options)) {}
Reader::~Reader() = default;
Reader::Reader(Reader&&) noexcept = default;
Reader& Reader::operator=(Reader&&) noexcept = default;

const std::filesystem::path& Reader::path() const { return impl_->file.path(); }
uint64_t Reader::file_size() const { return impl_->file.size(); }
const Header& Reader::header() const { return impl_->header; }
bool Reader::used_summary() const { return impl_->used_summary; }
bool Reader::truncated() const { return impl_->truncated; }
uint64_t Reader::stopped_at() const { return impl_->stopped_at; }
const std::vector<Issue>& Reader::issues() const { return impl_->issues; }
const std::map<uint16_t, Schema>& Reader::schemas() const { return impl_->schemas; }
const std::map<uint16_t, Channel>& Reader::channels() const { return impl_->channels; }
const std::optional<Statistics>& Reader::statistics() const { return impl_->statistics; }
const std::vector<ChunkInfo>& Reader::chunks() const { return impl_->chunks; }
const std::vector<AttachmentInfo>& Reader::attachments() const { return impl_->attachments; }
const std::vector<MetadataInfo>& Reader::metadata_index() const { return impl_->metadata; }

MessageRange Reader::Messages() const {
  return MessageRange(std::make_unique<MessageCursor>(*impl_));
}

Attachment Reader::ReadAttachment(const AttachmentInfo& info) const {
  Buffer b;
  impl_->ReadRecord(info.offset, detail::kOpAttachment, b);
  const std::string& name = impl_->file.name();
  try {
    const detail::AttachmentView a = detail::ParseAttachment(b.span().subspan(kPrefix));
    if (a.crc != 0 && a.crc != a.computed_crc)
      throw Error(detail::At(name, "attachment", info.offset,
                             "\"" + std::string(a.name) + "\": CRC mismatch: stored " +
                                 detail::Hex(a.crc) + ", computed " + detail::Hex(a.computed_crc)));
    Attachment out;
    out.log_time = a.log_time;
    out.create_time = a.create_time;
    out.name = a.name;
    out.media_type = a.media_type;
    out.data.assign(a.data.begin(), a.data.end());
    return out;
  } catch (const FormatError& e) {
    throw Error(detail::At(name, "attachment", info.offset, e.what()));
  }
}

std::vector<Metadata> Reader::ReadMetadata() const {
  std::vector<Metadata> out;
  Buffer b;
  for (const MetadataInfo& info : impl_->metadata) {
    impl_->ReadRecord(info.offset, detail::kOpMetadata, b);
    try {
      out.push_back(detail::ParseMetadata(b.span().subspan(kPrefix)));
    } catch (const FormatError& e) {
      throw Error(detail::At(impl_->file.name(), "metadata", info.offset, e.what()));
    }
  }
  return out;
}

std::vector<Issue> Reader::Verify() const {
  const Impl& r = *impl_;
  std::vector<Issue> issues;
  detail::Codec codec;
  Buffer buf, scratch;
  std::set<uint64_t> chunk_offsets;
  const detail::ScanEnd end = detail::ScanDataSection(
      r.file, buf, [&](uint8_t op, uint64_t off, std::span<const uint8_t> c) {
        try {
          if (op == detail::kOpChunk) {
            chunk_offsets.insert(off);  // a damaged chunk is reported once, not also as unindexed
            const detail::ChunkView v = detail::ParseChunk(c);
            detail::ForEachRecord(detail::DecodeChunk(v, codec, scratch),
                                  [](uint8_t, std::size_t, std::span<const uint8_t>) {});
          } else if (op == detail::kOpAttachment) {
            const detail::AttachmentView a = detail::ParseAttachment(c);
            if (a.crc != 0 && a.crc != a.computed_crc)
              issues.push_back({off, "Attachment \"" + std::string(a.name) +
                                         "\": CRC mismatch: stored " + detail::Hex(a.crc) +
                                         ", computed " + detail::Hex(a.computed_crc)});
          }
        } catch (const FormatError& e) {
          issues.push_back({off, std::string(detail::OpName(op)) + " record: " + e.what()});
        }
      });
  if (end.data_end && end.stored_crc != 0 && end.stored_crc != end.computed_crc)
    issues.push_back({end.data_end_offset,
                      "data section CRC mismatch: Data End stores " + detail::Hex(end.stored_crc) +
                          ", the bytes before it compute " + detail::Hex(end.computed_crc)});
  if (!r.footer) {
    issues.push_back({end.stopped_at, detail::TruncationMessage(end)});
  } else {
    if (!end.data_end && !end.footer)
      issues.push_back(
          {end.stopped_at, "the data section scan stopped before Data End: " + end.reason});
    if (end.data_end && r.footer->summary_start != 0 && r.footer->summary_start != end.stopped_at)
      issues.push_back(
          {r.footer->summary_start, "the summary does not start right after Data End"});
    if (r.footer->summary_start != 0 && r.footer->summary_crc != 0) {
      const uint32_t crc = detail::ComputeSummaryCrc(r.file, *r.footer);
      if (crc != r.footer->summary_crc)
        issues.push_back({r.footer->summary_start, "summary CRC mismatch: the Footer stores " +
                                                       detail::Hex(r.footer->summary_crc) +
                                                       ", the summary computes " +
                                                       detail::Hex(crc)});
    }
  }
  if (r.used_summary) {
    for (const ChunkInfo& c : r.chunks)
      if (chunk_offsets.count(c.offset) == 0)
        issues.push_back({c.offset, "a Chunk Index points here, but no Chunk record starts here"});
    if (chunk_offsets.size() != r.chunks.size())
      issues.push_back({0, "the data section has " + std::to_string(chunk_offsets.size()) +
                               " chunks, the summary indexes " + std::to_string(r.chunks.size())});
  }
  return issues;
}

}  // namespace vorloop::mcap
