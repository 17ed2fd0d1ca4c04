// vorloop::mcap::Recover: rewrites a cut-off (or otherwise summary-less) file as a complete one.
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <system_error>

#include "common/mcap/detail.h"

namespace vorloop::mcap {

using detail::Buffer;
using detail::FormatError;
using detail::kPrefix;

namespace {

// Message, Schema and Channel records found outside chunks go into new chunks of this size.
constexpr std::size_t kLooseChunkSize = 1 << 20;

class Recoverer {
 public:
  Recoverer(const detail::InFile& in, detail::OutFile& out) : in_(in), out_(out) {}

  RecoverResult Run() {
    out_.Write(detail::kMagic, sizeof detail::kMagic);
    const detail::ScanEnd end = detail::ScanDataSection(
        in_, buf_, [&](uint8_t op, uint64_t off, std::span<const uint8_t> c) {
          try {
            Take(op, off, c);
          } catch (const FormatError& e) {
            result_.issues.push_back(
                {off, std::string(detail::OpName(op)) + " record: " + e.what() + "; skipped"});
          }
        });
    if (!header_written_) WriteHeader({});
    loose_.Emit(out_, summary_);
    summary_.Finish(out_);
    result_.input_stopped_at = end.stopped_at;
    result_.messages = summary_.message_count();
    if (end.data_end && end.stored_crc != 0 && end.stored_crc != end.computed_crc)
      result_.issues.push_back({end.data_end_offset, "data section CRC mismatch in the input"});
    result_.input_truncated = !detail::ReadFooter(in_).has_value();
    if (result_.input_truncated) {
      result_.issues.push_back({end.stopped_at, detail::TruncationMessage(end)});
    } else if (!end.data_end && !end.footer) {
      result_.issues.push_back(
          {end.stopped_at, "the data section scan stopped before Data End: " + end.reason});
    }
    return result_;
  }

 private:
  void WriteHeader(const Header& h) {
    Buffer b;
    const std::size_t r = b.BeginRecord(detail::kOpHeader);
    b.PutString(h.profile);
    b.PutString(h.library);
    b.EndRecord(r);
    out_.Write(b.span());
    header_written_ = true;
  }

  void CopyRecord(uint8_t op, std::span<const uint8_t> c) {
    uint8_t prefix[kPrefix];
    prefix[0] = op;
    detail::Store64(prefix + 1, c.size());
    out_.Write(prefix, kPrefix);
    out_.Write(c);
  }

  void AppendLoose(uint8_t op, std::span<const uint8_t> c) {
    Buffer& b = loose_.records();
    b.Put8(op);
    b.Put64(c.size());
    b.PutRaw(c);
  }

  void Take(uint8_t op, uint64_t off, std::span<const uint8_t> c) {
    if (op == detail::kOpHeader) {
      // A header that does not parse is replaced by an empty one rather than losing the data.
      if (!header_written_) {
        Header h;
        try {
          h = detail::ParseHeader(c);
        } catch (const FormatError& e) {
          result_.issues.push_back({sizeof detail::kMagic, e.what()});
        }
        WriteHeader(h);
      }
      return;
    }
    if (!header_written_) WriteHeader({});
    switch (op) {
      case detail::kOpSchema: {
        Schema s = detail::ParseSchema(c);
        AppendLoose(op, c);
        if (s.id != 0) summary_.AddSchema(std::move(s));
        break;
      }
      case detail::kOpChannel: {
        Channel ch = detail::ParseChannel(c);
        AppendLoose(op, c);
        summary_.AddChannel(std::move(ch));
        break;
      }
      case detail::kOpMessage: {
        const detail::MessageView m = detail::ParseMessage(c);
        if (!summary_.HasChannel(m.channel_id))
          throw FormatError("message on channel " + std::to_string(m.channel_id) +
                            ", which no earlier Channel record defines");
        const std::size_t at = loose_.size();
        AppendLoose(op, c);
        loose_.NoteMessage(m.channel_id, m.log_time, at);
        summary_.CountMessage(m.channel_id, m.log_time);
        if (loose_.size() >= kLooseChunkSize) loose_.Emit(out_, summary_);
        break;
      }
      case detail::kOpChunk:
        CopyChunk(c);
        break;
      case detail::kOpAttachment: {
        const detail::AttachmentView a = detail::ParseAttachment(c);
        if (a.crc != 0 && a.crc != a.computed_crc)
          result_.issues.push_back(
              {off, "Attachment \"" + std::string(a.name) + "\" fails its CRC; copied as it is"});
        AttachmentInfo info;
        info.offset = out_.offset();
        info.length = kPrefix + c.size();
        info.log_time = a.log_time;
        info.create_time = a.create_time;
        info.data_size = a.data.size();
        info.name = a.name;
        info.media_type = a.media_type;
        CopyRecord(op, c);
        summary_.AddAttachment(std::move(info));
        break;
      }
      case detail::kOpMetadata: {
        MetadataInfo info{out_.offset(), kPrefix + c.size(), detail::ParseMetadata(c).name};
        CopyRecord(op, c);
        summary_.AddMetadata(std::move(info));
        break;
      }
      case detail::kOpMessageIndex:  // recomputed for every copied chunk
      case detail::kOpChunkIndex:    // summary records do not belong in the data section
      case detail::kOpAttachmentIndex:
      case detail::kOpMetadataIndex:
      case detail::kOpStatistics:
      case detail::kOpSummaryOffset:
        break;
      default:  // private records and records of later spec versions: kept
        CopyRecord(op, c);
        break;
    }
  }

  // Copies an intact chunk byte for byte and writes new Message Index records after it.
  void CopyChunk(std::span<const uint8_t> c) {
    const detail::ChunkView v = detail::ParseChunk(c);
    const std::span<const uint8_t> records = detail::DecodeChunk(v, codec_, scratch_);
    // Everything is checked before anything is written, so a bad chunk leaves no trace.
    std::vector<Schema> schemas;
    std::vector<Channel> channels;
    struct Msg {
      uint16_t channel;
      uint64_t log_time, offset;
    };
    std::vector<Msg> messages;
    detail::ForEachRecord(records, [&](uint8_t op, std::size_t pos, std::span<const uint8_t> r) {
      if (op == detail::kOpSchema) {
        schemas.push_back(detail::ParseSchema(r));
      } else if (op == detail::kOpChannel) {
        channels.push_back(detail::ParseChannel(r));
      } else if (op == detail::kOpMessage) {
        const detail::MessageView m = detail::ParseMessage(r);
        bool known = summary_.HasChannel(m.channel_id);
        for (const Channel& ch : channels) known = known || ch.id == m.channel_id;
        if (!known)
          throw FormatError("message on channel " + std::to_string(m.channel_id) +
                            ", which no earlier Channel record defines");
        messages.push_back({m.channel_id, m.log_time, pos});
      }
    });
    // Unchunked records read before this chunk precede it in the output too.
    loose_.Emit(out_, summary_);
    ChunkInfo info;
    info.offset = out_.offset();
    info.length = kPrefix + c.size();
    info.message_start_time = v.message_start_time;
    info.message_end_time = v.message_end_time;
    info.compression = v.compression;
    info.compressed_size = v.records.size();
    info.uncompressed_size = v.uncompressed_size;
    CopyRecord(detail::kOpChunk, c);
    for (Schema& s : schemas)
      if (s.id != 0) summary_.AddSchema(std::move(s));
    for (Channel& ch : channels) summary_.AddChannel(std::move(ch));
    for (const Msg& m : messages) {
      indexer_.Note(m.channel, m.log_time, m.offset);
      summary_.CountMessage(m.channel, m.log_time);
    }
    index_buf_.clear();
    indexer_.Emit(index_buf_, out_.offset(), index_offsets_);
    out_.Write(index_buf_.span());
    summary_.AddChunk(info, index_buf_.size(), index_offsets_);
    ++result_.chunks;
  }

  const detail::InFile& in_;
  detail::OutFile& out_;
  Buffer buf_, scratch_, index_buf_;
  detail::Codec codec_;
  detail::SummaryBuilder summary_;
  detail::ChunkBuilder loose_{detail::Compression::kNone, 0};
  detail::MessageIndexer indexer_;
  std::vector<std::pair<uint16_t, uint64_t>> index_offsets_;
  bool header_written_{false};
  RecoverResult result_;
};

}  // namespace

RecoverResult Recover(const std::filesystem::path& in, const std::filesystem::path& out) {
  std::error_code ec;
  if (std::filesystem::equivalent(in, out, ec))
    throw std::invalid_argument("mcap::Recover: input and output are the same file: " +
                                in.string());
  const detail::InFile input(in);
  detail::CheckMagic(input);
  const std::filesystem::path tmp = out.string() + ".tmp";
  RecoverResult result;
  try {
    detail::OutFile output(tmp);
    result = Recoverer(input, output).Run();
    output.Sync();
    output.Close();
    if (std::rename(tmp.c_str(), out.c_str()) != 0)
      throw Error(out.string() + ": rename from " + tmp.string() +
                  " failed: " + std::strerror(errno));
  } catch (...) {
    std::filesystem::remove(tmp, ec);
    throw;
  }
  return result;
}

}  // namespace vorloop::mcap
