// vorloop::mcap::Writer and the chunk and summary building it shares with Recover().
#include <algorithm>
#include <cstdio>

#include "common/mcap/detail.h"

namespace vorloop::mcap {
namespace detail {

// ---- SummaryBuilder ----

namespace {

template <class T>
auto FindById(std::vector<T>& v, uint16_t id) {
  return std::lower_bound(v.begin(), v.end(), id, [](const T& x, uint16_t i) { return x.id < i; });
}
template <class T>
bool ContainsId(const std::vector<T>& v, uint16_t id) {
  const auto it =
      std::lower_bound(v.begin(), v.end(), id, [](const T& x, uint16_t i) { return x.id < i; });
  return it != v.end() && it->id == id;
}

void PutSchemaContent(Buffer& b, const Schema& s) {
  b.Put16(s.id);
  b.PutString(s.name);
  b.PutString(s.encoding);
  b.PutBytes32(s.data);
}

void PutChannelContent(Buffer& b, const Channel& c) {
  b.Put16(c.id);
  b.Put16(c.schema_id);
  b.PutString(c.topic);
  b.PutString(c.message_encoding);
  b.PutStringMap(c.metadata);
}

}  // namespace

bool SummaryBuilder::HasSchema(uint16_t id) const { return ContainsId(schemas_, id); }
bool SummaryBuilder::HasChannel(uint16_t id) const { return ContainsId(channels_, id); }

void SummaryBuilder::AddSchema(Schema s) {
  const auto it = FindById(schemas_, s.id);
  if (it != schemas_.end() && it->id == s.id)
    return;  // "Schema": records sharing an id are identical
  schemas_.insert(it, std::move(s));
}

void SummaryBuilder::AddChannel(Channel c) {
  const auto it = FindById(channels_, c.id);
  if (it != channels_.end() && it->id == c.id) return;
  channels_.insert(it, std::move(c));
}

void SummaryBuilder::AddChunk(const ChunkInfo& info, uint64_t message_index_length,
                              std::span<const std::pair<uint16_t, uint64_t>> index_offsets) {
  chunks_.push_back({info, message_index_length, static_cast<uint32_t>(index_offsets_.size()),
                     static_cast<uint32_t>(index_offsets.size())});
  index_offsets_.insert(index_offsets_.end(), index_offsets.begin(), index_offsets.end());
}

void SummaryBuilder::Finish(OutFile& out) const {
  Buffer b;
  // "Data End": data_section_crc covers every byte from the start of the file up to this record.
  std::size_t r = b.BeginRecord(kOpDataEnd);
  b.Put32(out.crc());
  b.EndRecord(r);
  out.Write(b.span());
  b.clear();

  // "Summary Section": records grouped by opcode; "Statistics": the Channel records come before
  // the Statistics record because channel_message_counts is not empty.
  const uint64_t summary_start = out.offset();
  out.ResetCrc();
  struct Group {
    uint8_t op;
    uint64_t start, length;
  };
  std::vector<Group> groups;
  const auto group = [&](uint8_t op, auto&& put_records) {
    const std::size_t before = b.size();
    put_records();
    if (b.size() > before) groups.push_back({op, summary_start + before, b.size() - before});
  };
  group(kOpSchema, [&] {
    for (const Schema& s : schemas_) {
      r = b.BeginRecord(kOpSchema);
      PutSchemaContent(b, s);
      b.EndRecord(r);
    }
  });
  group(kOpChannel, [&] {
    for (const Channel& c : channels_) {
      r = b.BeginRecord(kOpChannel);
      PutChannelContent(b, c);
      b.EndRecord(r);
    }
  });
  group(kOpStatistics, [&] {
    std::map<uint16_t, uint64_t> counts;
    for (const Channel& c : channels_) counts[c.id] = 0;
    for (std::size_t id = 0; id < counts_.size(); ++id)
      if (counts_[id] != 0) counts[static_cast<uint16_t>(id)] = counts_[id];
    r = b.BeginRecord(kOpStatistics);
    b.Put64(message_count_);
    b.Put16(static_cast<uint16_t>(schemas_.size()));
    b.Put32(static_cast<uint32_t>(channels_.size()));
    b.Put32(static_cast<uint32_t>(attachments_.size()));
    b.Put32(static_cast<uint32_t>(metadata_.size()));
    b.Put32(static_cast<uint32_t>(chunks_.size()));
    b.Put64(message_count_ != 0 ? start_time_ : 0);
    b.Put64(message_count_ != 0 ? end_time_ : 0);
    const std::size_t m = b.BeginLength32();
    for (const auto& [id, n] : counts) {
      b.Put16(id);
      b.Put64(n);
    }
    b.EndLength32(m);
    b.EndRecord(r);
  });
  group(kOpChunkIndex, [&] {
    for (const ChunkEntry& c : chunks_) {
      r = b.BeginRecord(kOpChunkIndex);
      b.Put64(c.info.message_start_time);
      b.Put64(c.info.message_end_time);
      b.Put64(c.info.offset);
      b.Put64(c.info.length);
      const std::size_t m = b.BeginLength32();
      for (uint32_t i = 0; i < c.offset_count; ++i) {
        b.Put16(index_offsets_[c.first_offset + i].first);
        b.Put64(index_offsets_[c.first_offset + i].second);
      }
      b.EndLength32(m);
      b.Put64(c.message_index_length);
      b.PutString(c.info.compression);
      b.Put64(c.info.compressed_size);
      b.Put64(c.info.uncompressed_size);
      b.EndRecord(r);
    }
  });
  group(kOpAttachmentIndex, [&] {
    for (const AttachmentInfo& a : attachments_) {
      r = b.BeginRecord(kOpAttachmentIndex);
      b.Put64(a.offset);
      b.Put64(a.length);
      b.Put64(a.log_time);
      b.Put64(a.create_time);
      b.Put64(a.data_size);
      b.PutString(a.name);
      b.PutString(a.media_type);
      b.EndRecord(r);
    }
  });
  group(kOpMetadataIndex, [&] {
    for (const MetadataInfo& m : metadata_) {
      r = b.BeginRecord(kOpMetadataIndex);
      b.Put64(m.offset);
      b.Put64(m.length);
      b.PutString(m.name);
      b.EndRecord(r);
    }
  });
  out.Write(b.span());
  b.clear();

  // "Summary Offset Section": one record per group.
  const uint64_t summary_offset_start = out.offset();
  for (const Group& g : groups) {
    r = b.BeginRecord(kOpSummaryOffset);
    b.Put8(g.op);
    b.Put64(g.start);
    b.Put64(g.length);
    b.EndRecord(r);
  }
  // "Footer": summary_crc covers the summary, the summary offsets and the footer up to and
  // including summary_offset_start.
  b.Put8(kOpFooter);
  b.Put64(kFooterContent);
  b.Put64(groups.empty() ? 0 : summary_start);
  b.Put64(groups.empty() ? 0 : summary_offset_start);
  out.Write(b.span());
  b.clear();
  b.Put32(out.crc());
  b.PutRaw(kMagic, sizeof kMagic);
  out.Write(b.span());
}

// ---- MessageIndexer ----

void MessageIndexer::Emit(Buffer& out, uint64_t file_offset,
                          std::vector<std::pair<uint16_t, uint64_t>>& offsets) {
  std::sort(touched_.begin(), touched_.end());
  offsets.clear();
  for (const uint16_t id : touched_) {
    auto& e = entries_[id];
    const uint64_t array_bytes = 16 * static_cast<uint64_t>(e.size());
    if (array_bytes > UINT32_MAX)
      throw std::length_error("mcap: too many messages of one channel in one chunk");
    offsets.emplace_back(id, file_offset + out.size());
    // "Message Index": channel_id, then Array<Tuple<Timestamp, uint64>> of (log_time, offset).
    out.Put8(kOpMessageIndex);
    out.Put64(2 + 4 + array_bytes);
    out.Put16(id);
    out.Put32(static_cast<uint32_t>(array_bytes));
    uint8_t* p = out.Extend(static_cast<std::size_t>(array_bytes));
    for (const auto& [t, o] : e) {
      Store64(p, t);
      Store64(p + 8, o);
      p += 16;
    }
    e.clear();
  }
  touched_.clear();
}

// ---- ChunkBuilder ----

void ChunkBuilder::Emit(OutFile& out, SummaryBuilder& summary) {
  if (records_.empty()) return;
  const std::span<const uint8_t> records = records_.span();
  const uint32_t crc = Crc32(0, records);
  std::span<const uint8_t> payload = records;
  if (compression_ != Compression::kNone) {
    codec_.Compress(compression_, level_, records, compressed_);
    payload = compressed_.span();
  }
  const std::string_view compression = CompressionName(compression_);
  // "Chunk": message times are 0 when the chunk has no messages.
  const bool has_messages = !index_.empty();
  ChunkInfo info;
  info.offset = out.offset();
  info.message_start_time = has_messages ? start_time_ : 0;
  info.message_end_time = has_messages ? end_time_ : 0;
  info.compression = compression;
  info.compressed_size = payload.size();
  info.uncompressed_size = records.size();
  const uint64_t content = 8 + 8 + 8 + 4 + 4 + compression.size() + 8 + payload.size();
  info.length = kPrefix + content;
  head_.clear();
  head_.Put8(kOpChunk);
  head_.Put64(content);
  head_.Put64(info.message_start_time);
  head_.Put64(info.message_end_time);
  head_.Put64(info.uncompressed_size);
  head_.Put32(crc);
  head_.PutString(compression);
  head_.Put64(payload.size());
  out.Write(head_.span());
  out.Write(payload);
  // "Message Index": the records follow the chunk, one per channel with messages in it.
  index_buf_.clear();
  index_.Emit(index_buf_, out.offset(), index_offsets_);
  out.Write(index_buf_.span());
  summary.AddChunk(info, index_buf_.size(), index_offsets_);
  records_.clear();
  start_time_ = UINT64_MAX;
  end_time_ = 0;
}

}  // namespace detail

// ---- Writer ----

using detail::Buffer;
using detail::kPrefix;

struct Writer::Impl {
  std::filesystem::path path;
  WriterOptions options;
  detail::Compression compression;
  detail::OutFile out;
  detail::ChunkBuilder chunk;
  detail::SummaryBuilder summary;
  uint32_t next_schema{1};
  uint32_t next_channel{1};
  bool closed{false};
  std::string failure;  // what went wrong, once an operation failed mid-write

  Impl(const std::filesystem::path& p, WriterOptions o)
      : path(p),
        options(std::move(o)),
        compression(detail::ParseCompression(options.compression)),
        out(p),
        chunk(compression, options.compression_level) {
    if (options.chunk_size == 0) options.chunk_size = 1;
    chunk.records().reserve(static_cast<std::size_t>(
        std::min<uint64_t>(options.chunk_size + options.chunk_size / 4, uint64_t{64} << 20)));
    Buffer b;
    b.PutRaw(detail::kMagic, sizeof detail::kMagic);
    // "Header": the first record after the leading magic.
    const std::size_t r = b.BeginRecord(detail::kOpHeader);
    b.PutString(options.profile);
    b.PutString(options.library);
    b.EndRecord(r);
    out.Write(b.span());
  }

  void Check() const {
    if (closed) throw std::logic_error(path.string() + ": the MCAP writer is closed");
    if (!failure.empty())
      throw Error(path.string() + ": the MCAP writer failed earlier: " + failure);
  }

  // Runs a step that writes to the file; after a failure the file's state is unknown, so the
  // writer refuses everything that follows.
  template <class F>
  void Guarded(F&& f) {
    try {
      f();
    } catch (const std::exception& e) {
      failure = e.what();
      throw;
    }
  }

  void CloseChunkIfFull() {
    if (chunk.size() >= options.chunk_size) Guarded([&] { chunk.Emit(out, summary); });
  }
};

Writer::Writer(const std::filesystem::path& path, WriterOptions options)
    : impl_(std::make_unique<Impl>(path, std::move(options))) {}

Writer::~Writer() {
  if (!impl_ || impl_->closed || !impl_->failure.empty()) return;
  try {
    Close();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "vorloop::mcap::Writer: closing %s in the destructor failed: %s\n",
                 impl_->path.c_str(), e.what());
  }
}

Writer::Writer(Writer&&) noexcept = default;

Writer& Writer::operator=(Writer&& o) noexcept {
  if (this != &o) {
    Writer old(std::move(*this));  // closes the file this writer had, like the destructor
    impl_ = std::move(o.impl_);
  }
  return *this;
}

uint16_t Writer::AddSchema(std::string_view name, std::string_view encoding,
                           std::span<const uint8_t> data) {
  Impl& w = *impl_;
  w.Check();
  if (w.next_schema > UINT16_MAX) throw std::length_error("mcap: more than 65535 schemas");
  Schema s;
  s.id = static_cast<uint16_t>(w.next_schema++);
  s.name = name;
  s.encoding = encoding;
  s.data.assign(data.begin(), data.end());
  // Into the open chunk: it precedes every message of a channel using this schema ("Schema").
  Buffer& b = w.chunk.records();
  const std::size_t r = b.BeginRecord(detail::kOpSchema);
  detail::PutSchemaContent(b, s);
  b.EndRecord(r);
  const uint16_t id = s.id;
  w.summary.AddSchema(std::move(s));
  w.CloseChunkIfFull();
  return id;
}

uint16_t Writer::AddSchema(std::string_view name, std::string_view encoding,
                           std::string_view data) {
  return AddSchema(
      name, encoding,
      std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(data.data()), data.size()));
}

uint16_t Writer::AddChannel(uint16_t schema_id, std::string_view topic,
                            std::string_view message_encoding, const KeyValueMap& metadata) {
  Impl& w = *impl_;
  w.Check();
  if (schema_id != 0 && schema_id >= w.next_schema)
    throw std::invalid_argument(w.path.string() + ": AddChannel(\"" + std::string(topic) +
                                "\"): no schema with id " + std::to_string(schema_id));
  if (w.next_channel > UINT16_MAX) throw std::length_error("mcap: more than 65535 channels");
  Channel c;
  c.id = static_cast<uint16_t>(w.next_channel++);
  c.schema_id = schema_id;
  c.topic = topic;
  c.message_encoding = message_encoding;
  c.metadata = metadata;
  Buffer& b = w.chunk.records();
  const std::size_t r = b.BeginRecord(detail::kOpChannel);
  detail::PutChannelContent(b, c);
  b.EndRecord(r);
  const uint16_t id = c.id;
  w.summary.AddChannel(std::move(c));
  w.CloseChunkIfFull();
  return id;
}

void Writer::Write(uint16_t channel_id, uint32_t sequence, uint64_t log_time_ns,
                   uint64_t publish_time_ns, std::span<const uint8_t> data) {
  Impl& w = *impl_;
  w.Check();
  if (channel_id == 0 || channel_id >= w.next_channel)
    throw std::invalid_argument(w.path.string() + ": Write: no channel with id " +
                                std::to_string(channel_id));
  Buffer& b = w.chunk.records();
  const uint64_t offset = b.size();
  const uint64_t length = detail::kMessageHead + data.size();
  uint8_t* p = b.Extend(static_cast<std::size_t>(kPrefix + length));
  // "Message": channel_id, sequence, log_time, publish_time, data.
  p[0] = detail::kOpMessage;
  detail::Store64(p + 1, length);
  detail::Store16(p + 9, channel_id);
  detail::Store32(p + 11, sequence);
  detail::Store64(p + 15, log_time_ns);
  detail::Store64(p + 23, publish_time_ns);
  if (!data.empty()) std::memcpy(p + 31, data.data(), data.size());
  w.chunk.NoteMessage(channel_id, log_time_ns, offset);
  w.summary.CountMessage(channel_id, log_time_ns);
  w.CloseChunkIfFull();
}

void Writer::AddMetadata(std::string_view name, const KeyValueMap& metadata) {
  Impl& w = *impl_;
  w.Check();
  Buffer b;
  const std::size_t r = b.BeginRecord(detail::kOpMetadata);
  b.PutString(name);
  b.PutStringMap(metadata);
  b.EndRecord(r);
  w.Guarded([&] {
    MetadataInfo info{w.out.offset(), b.size(), std::string(name)};
    w.out.Write(b.span());
    w.summary.AddMetadata(std::move(info));
  });
}

void Writer::AddAttachment(uint64_t log_time_ns, uint64_t create_time_ns, std::string_view name,
                           std::string_view media_type, std::span<const uint8_t> data) {
  Impl& w = *impl_;
  w.Check();
  Buffer head;
  head.Put8(detail::kOpAttachment);
  head.Put64(0);
  head.Put64(log_time_ns);
  head.Put64(create_time_ns);
  head.PutString(name);
  head.PutString(media_type);
  head.Put64(data.size());
  const uint64_t content = head.size() - kPrefix + data.size() + 4;
  detail::Store64(head.data() + 1, content);
  // "Attachment": crc covers the fields before it (the content from log_time through data).
  uint8_t crc[4];
  detail::Store32(crc, detail::Crc32(detail::Crc32(0, head.span().subspan(kPrefix)), data));
  w.Guarded([&] {
    AttachmentInfo info;
    info.offset = w.out.offset();
    info.length = kPrefix + content;
    info.log_time = log_time_ns;
    info.create_time = create_time_ns;
    info.data_size = data.size();
    info.name = name;
    info.media_type = media_type;
    w.out.Write(head.span());
    w.out.Write(data);
    w.out.Write(crc, sizeof crc);
    w.summary.AddAttachment(std::move(info));
  });
}

void Writer::Flush(bool sync) {
  Impl& w = *impl_;
  w.Check();
  w.Guarded([&] {
    w.chunk.Emit(w.out, w.summary);
    if (sync) w.out.Sync();
  });
}

void Writer::Close() {
  Impl& w = *impl_;
  w.Check();
  w.Guarded([&] {
    w.chunk.Emit(w.out, w.summary);
    w.summary.Finish(w.out);
    w.out.Sync();
    w.out.Close();
  });
  w.closed = true;
}

const std::filesystem::path& Writer::path() const { return impl_->path; }
uint64_t Writer::message_count() const { return impl_->summary.message_count(); }
uint64_t Writer::bytes_written() const { return impl_->out.offset(); }

}  // namespace vorloop::mcap
