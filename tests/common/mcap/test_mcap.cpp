// common/mcap: MCAP writer, reader and Recover(). Besides round trips through our own reader, the
// layout of written files is checked byte by byte against the MCAP specification's record
// definitions (SpecLayout), and a file written byte by byte from the spec is read (Unchunked), so
// the writer and the reader cannot agree on a mistake unnoticed.
#include <gtest/gtest.h>

#include <signal.h>
#include <sys/resource.h>
#include <unistd.h>
#include <zlib.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <set>
#include <string>
#include <vector>

#include "common/mcap/mcap.h"
#include "tests/common/alloc_counter.h"

namespace {

namespace fs = std::filesystem;
using vorloop::mcap::Error;
using vorloop::mcap::Reader;
using vorloop::mcap::ReaderOptions;
using vorloop::mcap::Writer;
using vorloop::mcap::WriterOptions;

#define EXPECT_HAS(text, part)                               \
  EXPECT_NE(std::string(text).find(part), std::string::npos) \
      << "missing '" << (part) << "' in: " << (text)

template <class E, class F>
std::string ErrorOf(F&& f) {
  try {
    f();
  } catch (const E& e) {
    return e.what();
  }
  return "";
}

std::vector<uint8_t> ReadBytes(const fs::path& p) {
  std::ifstream is(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(is), std::istreambuf_iterator<char>()};
}

void WriteBytes(const fs::path& p, const std::vector<uint8_t>& b, std::size_t n) {
  std::ofstream os(p, std::ios::binary | std::ios::trunc);
  os.write(reinterpret_cast<const char*>(b.data()), static_cast<std::streamsize>(n));
  ASSERT_TRUE(os.good()) << p;
}

uint64_t Le(const std::vector<uint8_t>& b, std::size_t at, int bytes) {
  uint64_t v = 0;
  for (int i = bytes - 1; i >= 0; --i) v = (v << 8) | b.at(at + i);
  return v;
}

uint32_t ZlibCrc(const std::vector<uint8_t>& b, std::size_t from, std::size_t to) {
  return static_cast<uint32_t>(crc32(0, b.data() + from, static_cast<uInt>(to - from)));
}

/// The deterministic payload of message `seq`: 1..300 bytes, varied content (compressible).
std::vector<uint8_t> Payload(uint32_t seq) {
  std::vector<uint8_t> d((seq * 7919u) % 300u + 1u);
  for (std::size_t i = 0; i < d.size(); ++i) d[i] = static_cast<uint8_t>(seq * 31u + i / 4);
  return d;
}

WriterOptions Options(std::string compression, uint64_t chunk_size = 1024 * 1024) {
  WriterOptions o;
  o.compression = std::move(compression);
  o.chunk_size = chunk_size;
  return o;
}

constexpr char kPoseSchema[] = "float64 x\nfloat64 y\nfloat64 z\n";

/// Writes `n` messages alternating between /pose (channel 1, schema 1) and /raw (channel 2, no
/// schema); message seq has log time 1000 + 10 * seq ns and publish time log time - 3.
void WriteSample(const fs::path& p, WriterOptions o, uint32_t n) {
  Writer w(p, std::move(o));
  const uint16_t schema = w.AddSchema("demo/Pose", "ros2msg", kPoseSchema);
  const uint16_t pose = w.AddChannel(schema, "/pose", "cdr", {{"offered_qos_profiles", ""}});
  const uint16_t raw = w.AddChannel(0, "/raw", "application/octet-stream");
  for (uint32_t seq = 0; seq < n; ++seq) {
    const uint64_t t = 1000 + 10ull * seq;
    w.Write(seq % 2 == 0 ? pose : raw, seq, t, t - 3, Payload(seq));
  }
  w.Close();
}

/// Checks that `r` yields exactly messages 0..n-1 of WriteSample, in order.
void ExpectSampleMessages(const Reader& r, uint32_t n) {
  uint32_t seq = 0;
  for (const vorloop::mcap::Message& m : r.Messages()) {
    ASSERT_LT(seq, n) << "more messages than written";
    ASSERT_EQ(m.sequence, seq);
    ASSERT_NE(m.channel, nullptr);
    const uint64_t t = 1000 + 10ull * seq;
    ASSERT_EQ(m.log_time, t);
    ASSERT_EQ(m.publish_time, t - 3);
    if (seq % 2 == 0) {
      ASSERT_EQ(m.channel->topic, "/pose");
      ASSERT_EQ(m.channel->message_encoding, "cdr");
      ASSERT_NE(m.schema, nullptr);
      ASSERT_EQ(m.schema->name, "demo/Pose");
    } else {
      ASSERT_EQ(m.channel->topic, "/raw");
      ASSERT_EQ(m.schema, nullptr);
    }
    const std::vector<uint8_t> want = Payload(seq);
    ASSERT_EQ(std::vector<uint8_t>(m.data.begin(), m.data.end()), want) << "message " << seq;
    ++seq;
  }
  EXPECT_EQ(seq, n);
}

std::string IssuesText(const std::vector<vorloop::mcap::Issue>& issues) {
  std::string s;
  for (const auto& i : issues) {
    s += '@';
    s += std::to_string(i.offset);
    s += ": ";
    s += i.message;
    s += '\n';
  }
  return s;
}

class McapTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    std::string name = std::string(info->test_suite_name()) + "_" + info->name();
    for (char& c : name)
      if (c == '/') c = '_';
    dir_ = fs::temp_directory_path() / ("vl_mcap_" + std::to_string(::getpid()) + "_" + name);
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
};

class McapCompression : public McapTest, public ::testing::WithParamInterface<std::string> {};

INSTANTIATE_TEST_SUITE_P(All, McapCompression, ::testing::Values("", "zstd", "lz4"),
                         [](const auto& p) { return p.param.empty() ? "none" : p.param; });

// ---- Round trip ----

TEST_P(McapCompression, RoundTripTwoChannelsTenThousandMessages) {
  const fs::path p = dir_ / "run.mcap";
  WriterOptions o;
  o.profile = "ros2";
  o.compression = GetParam();
  o.chunk_size = 64 * 1024;
  WriteSample(p, o, 10000);

  Reader r(p);
  EXPECT_TRUE(r.used_summary());
  EXPECT_FALSE(r.truncated());
  EXPECT_TRUE(r.issues().empty()) << IssuesText(r.issues());
  EXPECT_EQ(r.header().profile, "ros2");
  EXPECT_EQ(r.header().library, "vorloop-mcap");
  ASSERT_EQ(r.schemas().size(), 1u);
  EXPECT_EQ(r.schemas().at(1).encoding, "ros2msg");
  EXPECT_EQ(std::string(r.schemas().at(1).data.begin(), r.schemas().at(1).data.end()), kPoseSchema);
  ASSERT_EQ(r.channels().size(), 2u);
  EXPECT_EQ(r.channels().at(1).metadata.at("offered_qos_profiles"), "");
  EXPECT_EQ(r.channels().at(2).schema_id, 0);
  ASSERT_GT(r.chunks().size(), 5u);
  for (const auto& c : r.chunks()) {
    EXPECT_EQ(c.compression, GetParam());
    if (!GetParam().empty()) {
      EXPECT_LT(c.compressed_size, c.uncompressed_size);
    }
  }
  ExpectSampleMessages(r, 10000);
  EXPECT_TRUE(r.Verify().empty()) << IssuesText(r.Verify());

  // The same file read by scanning (what a cut-off file gets) gives the same answers.
  Reader scan(p, ReaderOptions{.use_summary = false});
  EXPECT_FALSE(scan.used_summary());
  EXPECT_TRUE(scan.issues().empty()) << IssuesText(scan.issues());
  EXPECT_EQ(scan.chunks().size(), r.chunks().size());
  ExpectSampleMessages(scan, 10000);
  ASSERT_TRUE(scan.statistics().has_value());
  EXPECT_EQ(scan.statistics()->message_count, 10000u);
}

// Random bytes do not compress: the compressed chunk is larger than its records, the worst case
// of the compressors' output bounds, in default-size (1 MiB) chunks.
TEST_P(McapCompression, IncompressibleDataInDefaultSizeChunks) {
  const fs::path p = dir_ / "random.mcap";
  std::vector<std::vector<uint8_t>> sent;
  uint64_t x = 88172645463325252ull;
  {
    Writer w(p, Options(GetParam()));
    const uint16_t ch = w.AddChannel(0, "/noise", "application/octet-stream");
    for (uint32_t i = 0; i < 3000; ++i) {
      std::vector<uint8_t> d(1000 + i % 200);
      for (uint8_t& v : d) {
        x ^= x << 13;  // xorshift64
        x ^= x >> 7;
        x ^= x << 17;
        v = static_cast<uint8_t>(x >> 56);
      }
      w.Write(ch, i, i, i, d);
      sent.push_back(std::move(d));
    }
    w.Close();
  }
  Reader r(p);
  EXPECT_EQ(r.chunks().size(), 4u);
  std::size_t i = 0;
  for (const auto& m : r.Messages()) {
    ASSERT_LT(i, sent.size());
    ASSERT_EQ(std::vector<uint8_t>(m.data.begin(), m.data.end()), sent[i]) << i;
    ++i;
  }
  EXPECT_EQ(i, sent.size());
  EXPECT_TRUE(r.Verify().empty()) << IssuesText(r.Verify());
}

TEST_P(McapCompression, SummaryStatisticsAndChunkIndexes) {
  const fs::path p = dir_ / "run.mcap";
  WriterOptions o;
  o.compression = GetParam();
  o.chunk_size = 16 * 1024;
  WriteSample(p, o, 3001);
  Reader r(p);
  ASSERT_TRUE(r.used_summary());
  ASSERT_TRUE(r.statistics().has_value());
  const auto& s = *r.statistics();
  EXPECT_EQ(s.message_count, 3001u);
  EXPECT_EQ(s.schema_count, 1u);
  EXPECT_EQ(s.channel_count, 2u);
  EXPECT_EQ(s.chunk_count, r.chunks().size());
  EXPECT_EQ(s.attachment_count, 0u);
  EXPECT_EQ(s.metadata_count, 0u);
  EXPECT_EQ(s.message_start_time, 1000u);
  EXPECT_EQ(s.message_end_time, 1000u + 10u * 3000u);
  EXPECT_EQ(s.channel_message_counts, (std::map<uint16_t, uint64_t>{{1, 1501}, {2, 1500}}));
  // Chunk indexes: contiguous time ranges in file order.
  uint64_t prev_end = 0;
  for (const auto& c : r.chunks()) {
    EXPECT_LE(c.message_start_time, c.message_end_time);
    EXPECT_GE(c.message_start_time, prev_end);
    prev_end = c.message_end_time;
  }
}

TEST_F(McapTest, EmptyFileIsValid) {
  const fs::path p = dir_ / "empty.mcap";
  Writer(p, WriterOptions{}).Close();
  Reader r(p);
  EXPECT_TRUE(r.used_summary());
  EXPECT_FALSE(r.truncated());
  EXPECT_EQ(r.statistics()->message_count, 0u);
  int n = 0;
  for (const auto& m : r.Messages()) n += static_cast<int>(m.data.size()) + 1;
  EXPECT_EQ(n, 0);
  EXPECT_TRUE(r.Verify().empty()) << IssuesText(r.Verify());
}

// ---- Layout against the spec, independently of the library's reader ----

TEST_F(McapTest, SpecLayout) {
  const fs::path p = dir_ / "run.mcap";
  WriterOptions o;
  o.profile = "ros2";
  o.library = "test-lib";
  o.chunk_size = 8 * 1024;
  WriteSample(p, o, 500);
  const std::vector<uint8_t> b = ReadBytes(p);
  const uint8_t magic[8] = {0x89, 'M', 'C', 'A', 'P', '0', '\r', '\n'};
  ASSERT_GT(b.size(), 100u);
  ASSERT_EQ(std::memcmp(b.data(), magic, 8), 0);
  ASSERT_EQ(std::memcmp(b.data() + b.size() - 8, magic, 8), 0);

  // Header (op 0x01): profile, library as uint32-prefixed strings.
  ASSERT_EQ(b[8], 0x01);
  EXPECT_EQ(Le(b, 9, 8), 4u + 4 + 4 + 8);
  EXPECT_EQ(Le(b, 17, 4), 4u);
  EXPECT_EQ(std::string(b.begin() + 21, b.begin() + 25), "ros2");
  EXPECT_EQ(Le(b, 25, 4), 8u);
  EXPECT_EQ(std::string(b.begin() + 29, b.begin() + 37), "test-lib");

  // Footer (op 0x02), 20 bytes of content, right before the trailing magic.
  const std::size_t footer = b.size() - 8 - 29;
  ASSERT_EQ(b[footer], 0x02);
  ASSERT_EQ(Le(b, footer + 1, 8), 20u);
  const std::size_t summary_start = Le(b, footer + 9, 8);
  const std::size_t summary_offset_start = Le(b, footer + 17, 8);
  EXPECT_EQ(Le(b, footer + 25, 4), ZlibCrc(b, summary_start, footer + 25));

  // Data End (op 0x0F) right before the summary; its CRC covers the file up to it.
  const std::size_t data_end = summary_start - 13;
  ASSERT_EQ(b[data_end], 0x0F);
  ASSERT_EQ(Le(b, data_end + 1, 8), 4u);
  EXPECT_EQ(Le(b, data_end + 9, 4), ZlibCrc(b, 0, data_end));

  // Summary Offset records (op 0x0E): groups in the order written, contiguous, covering the
  // summary, each holding records of its opcode only.
  std::vector<uint8_t> group_ops;
  std::size_t expect_start = summary_start;
  std::map<uint8_t, std::vector<std::size_t>> records;  // opcode -> record offsets
  for (std::size_t at = summary_offset_start; at < footer; at += 9 + 17) {
    ASSERT_EQ(b[at], 0x0E);
    ASSERT_EQ(Le(b, at + 1, 8), 17u);
    const uint8_t op = b[at + 9];
    const std::size_t start = Le(b, at + 10, 8), length = Le(b, at + 18, 8);
    EXPECT_EQ(start, expect_start);
    for (std::size_t r = start; r < start + length; r += 9 + Le(b, r + 1, 8)) {
      ASSERT_EQ(b[r], op) << "record of another opcode inside group " << int(op);
      records[op].push_back(r);
    }
    expect_start = start + length;
    group_ops.push_back(op);
  }
  EXPECT_EQ(expect_start, summary_offset_start);
  // Schema, Channel, Statistics (after the channels, as the spec requires), Chunk Index.
  EXPECT_EQ(group_ops, (std::vector<uint8_t>{0x03, 0x04, 0x0B, 0x08}));

  // Statistics (op 0x0B).
  const std::size_t st = records.at(0x0B).at(0) + 9;
  EXPECT_EQ(Le(b, st, 8), 500u);     // message_count
  EXPECT_EQ(Le(b, st + 8, 2), 1u);   // schema_count
  EXPECT_EQ(Le(b, st + 10, 4), 2u);  // channel_count
  EXPECT_EQ(Le(b, st + 14, 4), 0u);  // attachment_count
  EXPECT_EQ(Le(b, st + 18, 4), 0u);  // metadata_count
  const std::size_t chunk_count = Le(b, st + 22, 4);
  EXPECT_EQ(chunk_count, records.at(0x08).size());
  EXPECT_EQ(Le(b, st + 26, 8), 1000u);             // message_start_time
  EXPECT_EQ(Le(b, st + 34, 8), 1000u + 10 * 499);  // message_end_time
  EXPECT_EQ(Le(b, st + 42, 4), 2u * 10);           // channel_message_counts: 2 x (uint16, uint64)

  // Every Chunk Index (op 0x08) points at a Chunk (op 0x06) whose uncompressed records match
  // their CRC, and at Message Index records (op 0x07) right after it whose offsets point at
  // Message records (op 0x05) of the right channel and log time.
  uint64_t messages = 0;
  for (const std::size_t ci : records.at(0x08)) {
    std::size_t at = ci + 9;
    const uint64_t start_time = Le(b, at, 8), end_time = Le(b, at + 8, 8);
    const std::size_t chunk = Le(b, at + 16, 8), chunk_length = Le(b, at + 24, 8);
    at += 32;
    const std::size_t map_bytes = Le(b, at, 4);
    std::map<uint16_t, std::size_t> index_offsets;
    for (std::size_t e = at + 4; e < at + 4 + map_bytes; e += 10)
      index_offsets[static_cast<uint16_t>(Le(b, e, 2))] = Le(b, e + 2, 8);
    at += 4 + map_bytes;
    const std::size_t index_length = Le(b, at, 8);
    at += 8;
    ASSERT_EQ(Le(b, at, 4), 0u);  // compression ""
    at += 4;
    const std::size_t compressed = Le(b, at, 8), uncompressed = Le(b, at + 8, 8);

    ASSERT_EQ(b[chunk], 0x06);
    ASSERT_EQ(9 + Le(b, chunk + 1, 8), chunk_length);
    EXPECT_EQ(Le(b, chunk + 9, 8), start_time);
    EXPECT_EQ(Le(b, chunk + 17, 8), end_time);
    EXPECT_EQ(Le(b, chunk + 25, 8), uncompressed);
    const uint32_t crc = static_cast<uint32_t>(Le(b, chunk + 33, 4));
    EXPECT_EQ(Le(b, chunk + 37, 4), 0u);  // compression ""
    EXPECT_EQ(Le(b, chunk + 41, 8), compressed);
    const std::size_t recs = chunk + 49;
    EXPECT_EQ(crc, ZlibCrc(b, recs, recs + uncompressed));
    EXPECT_EQ(recs + compressed, chunk + chunk_length);

    std::size_t idx = chunk + chunk_length;
    std::size_t index_total = 0;
    for (const auto& [channel, off] : index_offsets) {
      EXPECT_EQ(off, idx);
      ASSERT_EQ(b[off], 0x07);
      const std::size_t len = Le(b, off + 1, 8);
      EXPECT_EQ(Le(b, off + 9, 2), channel);
      const std::size_t array_bytes = Le(b, off + 11, 4);
      EXPECT_EQ(len, 2 + 4 + array_bytes);
      for (std::size_t e = off + 15; e < off + 15 + array_bytes; e += 16) {
        const uint64_t t = Le(b, e, 8);
        const std::size_t m = recs + Le(b, e + 8, 8);
        ASSERT_EQ(b[m], 0x05);
        EXPECT_EQ(Le(b, m + 9, 2), channel);
        EXPECT_EQ(Le(b, m + 15, 8), t);
        ++messages;
      }
      idx += 9 + len;
      index_total += 9 + len;
    }
    EXPECT_EQ(index_total, index_length);
  }
  EXPECT_EQ(messages, 500u);
}

// A file built byte by byte after the spec's "Single Message" diagram (plus two more messages),
// messages outside chunks, no summary: read, then made indexed by Recover().
TEST_F(McapTest, UnchunkedFileFromTheSpec) {
  std::vector<uint8_t> f = {0x89, 'M', 'C', 'A', 'P', '0', '\r', '\n'};
  const auto u = [&](uint64_t v, int n) {
    for (int i = 0; i < n; ++i) f.push_back(static_cast<uint8_t>(v >> (8 * i)));
  };
  const auto str = [&](const std::string& s) {
    u(s.size(), 4);
    f.insert(f.end(), s.begin(), s.end());
  };
  const auto record = [&](uint8_t op, uint64_t len) {
    f.push_back(op);
    u(len, 8);
  };
  record(0x01, 4 + 0 + 4 + 3);  // Header
  str("");
  str("lib");
  record(0x03, 2 + 4 + 1 + 4 + 7 + 4 + 2);  // Schema 1 "S", "ros2msg", data "ab"
  u(1, 2);
  str("S");
  str("ros2msg");
  u(2, 4);
  f.push_back('a');
  f.push_back('b');
  record(0x04, 2 + 2 + 4 + 2 + 4 + 3 + 4);  // Channel 7 on schema 1, "/t", "cdr", no metadata
  u(7, 2);
  u(1, 2);
  str("/t");
  str("cdr");
  u(0, 4);
  for (uint32_t i = 0; i < 3; ++i) {
    record(0x05, 2 + 4 + 8 + 8 + 1);
    u(7, 2);
    u(i, 4);
    u(100 + i, 8);
    u(90 + i, 8);
    f.push_back(static_cast<uint8_t>('x' + i));
  }
  record(0x0F, 4);  // Data End without CRC
  u(0, 4);
  record(0x02, 20);  // Footer: no summary
  u(0, 8);
  u(0, 8);
  u(0, 4);
  f.insert(f.end(), {0x89, 'M', 'C', 'A', 'P', '0', '\r', '\n'});
  const fs::path p = dir_ / "spec.mcap";
  WriteBytes(p, f, f.size());

  const auto check = [](const Reader& r) {
    std::vector<std::string> got;
    for (const auto& m : r.Messages())
      got.push_back(m.channel->topic + ":" + m.schema->name + ":" + std::to_string(m.sequence) +
                    ":" + std::to_string(m.log_time) + ":" + std::to_string(m.publish_time) + ":" +
                    std::string(m.data.begin(), m.data.end()));
    EXPECT_EQ(got,
              (std::vector<std::string>{"/t:S:0:100:90:x", "/t:S:1:101:91:y", "/t:S:2:102:92:z"}));
  };
  Reader r(p);
  EXPECT_FALSE(r.truncated());
  EXPECT_FALSE(r.used_summary());
  EXPECT_TRUE(r.issues().empty()) << IssuesText(r.issues());
  EXPECT_EQ(r.header().library, "lib");
  check(r);

  const fs::path fixed = dir_ / "fixed.mcap";
  const auto res = vorloop::mcap::Recover(p, fixed);
  EXPECT_FALSE(res.input_truncated);
  EXPECT_EQ(res.messages, 3u);
  Reader rf(fixed);
  EXPECT_TRUE(rf.used_summary());
  EXPECT_EQ(rf.chunks().size(), 1u);
  EXPECT_EQ(rf.channels().at(7).topic, "/t");
  EXPECT_TRUE(rf.Verify().empty()) << IssuesText(rf.Verify());
  check(rf);
}

// ---- Corruption ----

TEST_P(McapCompression, FlippedByteInChunkIsDetectedWithItsOffset) {
  const fs::path p = dir_ / "run.mcap";
  WriterOptions o;
  o.compression = GetParam();
  o.chunk_size = 16 * 1024;
  WriteSample(p, o, 2000);
  uint64_t chunk = 0, records_at = 0;
  std::size_t chunks = 0;
  {
    Reader r(p);
    ASSERT_GE(r.chunks().size(), 3u);
    chunks = r.chunks().size();
    const auto& c = r.chunks()[1];
    chunk = c.offset;
    records_at = c.offset + c.length - c.compressed_size;
  }
  std::vector<uint8_t> b = ReadBytes(p);
  b[records_at + 300] ^= 0x20;
  const fs::path bad = dir_ / "bad.mcap";
  WriteBytes(bad, b, b.size());

  Reader r(bad);
  ASSERT_TRUE(r.used_summary());  // the summary does not cover chunk contents: opening succeeds
  const std::string err = ErrorOf<Error>([&] {
    for (const auto& m : r.Messages()) (void)m;
  });
  EXPECT_HAS(err, bad.string());
  EXPECT_HAS(err, "chunk at offset " + std::to_string(chunk));
  if (GetParam().empty()) {
    EXPECT_HAS(err, "CRC mismatch");
  }

  const auto issues = r.Verify();
  ASSERT_EQ(issues.size(), 2u) << IssuesText(issues);
  EXPECT_EQ(issues[0].offset, chunk);
  EXPECT_HAS(issues[1].message, "data section CRC mismatch");

  // Scanning skips the bad chunk, says so, and reads the others.
  Reader scan(bad, ReaderOptions{.use_summary = false});
  EXPECT_EQ(scan.chunks().size(), chunks - 1);
  ASSERT_FALSE(scan.issues().empty());
  EXPECT_EQ(scan.issues()[0].offset, chunk);
  EXPECT_HAS(scan.issues()[0].message, "skipped");
  std::size_t n = 0;
  for (const auto& m : scan.Messages()) n += m.data.empty() ? 0 : 1;
  EXPECT_GT(n, 1000u);
  EXPECT_LT(n, 2000u);
}

TEST_F(McapTest, FlippedByteInSummaryFallsBackToScanning) {
  const fs::path p = dir_ / "run.mcap";
  WriterOptions o;
  o.chunk_size = 16 * 1024;
  WriteSample(p, o, 1000);
  std::vector<uint8_t> b = ReadBytes(p);
  const std::size_t footer = b.size() - 8 - 29;
  const std::size_t summary_start = Le(b, footer + 9, 8);
  b[summary_start + 20] ^= 0x01;
  WriteBytes(p, b, b.size());
  Reader r(p);
  EXPECT_FALSE(r.used_summary());
  EXPECT_FALSE(r.truncated());
  ASSERT_EQ(r.issues().size(), 1u) << IssuesText(r.issues());
  EXPECT_EQ(r.issues()[0].offset, summary_start);
  EXPECT_HAS(r.issues()[0].message, "summary CRC mismatch");
  ExpectSampleMessages(r, 1000);
  const auto issues = r.Verify();
  ASSERT_EQ(issues.size(), 1u) << IssuesText(issues);
  EXPECT_HAS(issues[0].message, "summary CRC mismatch");
}

// ---- Truncation and Recover ----

TEST_P(McapCompression, TruncatedFileReadsUpToLastCompleteChunkAndRecovers) {
  const fs::path full = dir_ / "full.mcap";
  WriterOptions o;
  o.profile = "ros2";
  o.compression = GetParam();
  o.chunk_size = 4 * 1024;
  WriteSample(full, o, 3000);
  const std::vector<uint8_t> bytes = ReadBytes(full);

  struct Chunk {
    uint64_t offset, end, messages;
  };
  std::vector<Chunk> chunks;
  uint64_t summary_start = 0;
  {
    Reader r(full);
    std::map<uint64_t, uint64_t> per_chunk;
    for (const auto& m : r.Messages()) ++per_chunk[m.chunk_offset];
    for (const auto& c : r.chunks())
      chunks.push_back({c.offset, c.offset + c.length, per_chunk[c.offset]});
    summary_start = Le(bytes, bytes.size() - 8 - 29 + 9, 8);
  }
  ASSERT_GE(chunks.size(), 20u);
  const uint64_t data_end = summary_start - 13;

  std::vector<std::pair<std::string, uint64_t>> cuts = {
      {"magic only", 8},
      {"inside the header", 8 + 12},
      {"inside the first chunk's prefix", chunks[0].offset + 4},
      {"inside chunk 0", (chunks[0].offset + chunks[0].end) / 2},
      {"right after chunk 3, before its message indexes", chunks[3].end},
      {"inside chunk 3's message indexes", chunks[3].end + 12},
      {"between chunks 7 and 8", chunks[8].offset},
      {"inside chunk 11", chunks[11].offset + 100},
      {"inside the last chunk", chunks.back().end - 1},
      {"before Data End", data_end},
      {"after Data End", data_end + 13},
      {"inside the summary", summary_start + 40},
      {"inside the footer", bytes.size() - 20},
      {"one byte short", bytes.size() - 1},
  };
  for (const auto& [what, cut] : cuts) {
    SCOPED_TRACE(what + " (" + std::to_string(cut) + " of " + std::to_string(bytes.size()) +
                 " bytes)");
    uint64_t expect = 0, complete_end = 8;
    for (const Chunk& c : chunks)
      if (c.end <= cut) {
        expect += c.messages;
        complete_end = c.end;
      }
    const fs::path cut_path = dir_ / "cut.mcap";
    WriteBytes(cut_path, bytes, cut);

    {
      Reader r(cut_path);
      EXPECT_TRUE(r.truncated());
      EXPECT_FALSE(r.used_summary());
      EXPECT_LE(r.stopped_at(), cut);
      EXPECT_GE(r.stopped_at(), complete_end);
      ASSERT_FALSE(r.issues().empty());
      EXPECT_EQ(r.issues().back().offset, r.stopped_at());
      EXPECT_HAS(r.issues().back().message, "without a Footer");
      EXPECT_EQ(r.statistics()->message_count, expect);
      ExpectSampleMessages(r, static_cast<uint32_t>(expect));
      if (cut > 8 + 12) {
        EXPECT_EQ(r.header().profile, "ros2");
      }
    }

    const fs::path fixed = dir_ / "fixed.mcap";
    const auto res = vorloop::mcap::Recover(cut_path, fixed);
    EXPECT_TRUE(res.input_truncated);
    EXPECT_EQ(res.messages, expect);
    EXPECT_FALSE(fs::exists(fixed.string() + ".tmp"));
    Reader r(fixed);
    EXPECT_FALSE(r.truncated());
    EXPECT_TRUE(r.used_summary());
    EXPECT_TRUE(r.issues().empty()) << IssuesText(r.issues());
    EXPECT_TRUE(r.Verify().empty()) << IssuesText(r.Verify());
    EXPECT_EQ(r.statistics()->message_count, expect);
    ExpectSampleMessages(r, static_cast<uint32_t>(expect));
    if (expect > 0) {
      EXPECT_EQ(r.channels().size(), 2u);
      for (const auto& c : r.chunks()) EXPECT_EQ(c.compression, GetParam());
    }
  }
}

TEST_F(McapTest, RecoverOfACompleteFileKeepsEverything) {
  const fs::path p = dir_ / "run.mcap";
  {
    Writer w(p, Options("zstd", 4096));
    const uint16_t ch = w.AddChannel(0, "/a", "json");
    for (uint32_t i = 0; i < 500; ++i) w.Write(ch, i, i, i, Payload(i));
    w.AddMetadata("run", {{"k", "v"}});
    const std::vector<uint8_t> att(1000, 7);
    w.AddAttachment(5, 6, "a.bin", "application/octet-stream", att);
    w.Close();
  }
  const fs::path fixed = dir_ / "fixed.mcap";
  const auto res = vorloop::mcap::Recover(p, fixed);
  EXPECT_FALSE(res.input_truncated);
  EXPECT_TRUE(res.issues.empty()) << IssuesText(res.issues);
  EXPECT_EQ(res.messages, 500u);
  Reader a(p), b(fixed);
  EXPECT_TRUE(b.Verify().empty()) << IssuesText(b.Verify());
  EXPECT_EQ(b.chunks().size(), a.chunks().size());
  EXPECT_EQ(b.statistics()->channel_message_counts, a.statistics()->channel_message_counts);
  ASSERT_EQ(b.attachments().size(), 1u);
  EXPECT_EQ(b.ReadAttachment(b.attachments()[0]).data, std::vector<uint8_t>(1000, 7));
  ASSERT_EQ(b.ReadMetadata().size(), 1u);
  EXPECT_EQ(b.ReadMetadata()[0].entries.at("k"), "v");
  EXPECT_THROW(vorloop::mcap::Recover(p, p), std::invalid_argument);
}

// What a crash after Flush() leaves: the writer is still open, the file has no footer.
TEST_F(McapTest, FlushedChunksSurviveACrash) {
  const fs::path p = dir_ / "run.mcap";
  const fs::path copy = dir_ / "crash.mcap";
  Writer w(p, Options("lz4"));
  const uint16_t ch = w.AddChannel(0, "/a", "cdr");
  for (uint32_t i = 0; i < 100; ++i) w.Write(ch, i, i, i, Payload(i));
  w.Flush(/*sync=*/true);
  EXPECT_EQ(w.bytes_written(), fs::file_size(p));
  for (uint32_t i = 100; i < 150; ++i) w.Write(ch, i, i, i, Payload(i));  // still in memory
  fs::copy_file(p, copy);
  {
    Reader r(copy);
    EXPECT_TRUE(r.truncated());
    EXPECT_EQ(r.stopped_at(), fs::file_size(copy));  // ends on a record boundary
    EXPECT_EQ(r.statistics()->message_count, 100u);
  }
  w.Close();
  Reader r(p);
  EXPECT_EQ(r.statistics()->message_count, 150u);
  EXPECT_EQ(r.chunks().size(), 2u);
}

// ---- Metadata and attachments ----

TEST_F(McapTest, MetadataAndAttachmentsRoundTrip) {
  const fs::path p = dir_ / "run.mcap";
  std::vector<uint8_t> big(200000);
  for (std::size_t i = 0; i < big.size(); ++i) big[i] = static_cast<uint8_t>(i * 13);
  {
    Writer w(p, Options("zstd", 4096));
    const uint16_t ch = w.AddChannel(0, "/a", "cdr");
    w.AddMetadata("vorloop_run", {{"config_sha256", "abc"}, {"trial", "3"}});
    for (uint32_t i = 0; i < 100; ++i) w.Write(ch, i, i, i, Payload(i));
    w.AddAttachment(10, 5, "config.yaml", "text/yaml",
                    std::span<const uint8_t>(reinterpret_cast<const uint8_t*>("a: 1\n"), 5));
    w.AddMetadata("empty", {});
    w.AddAttachment(20, 0, "state.bin", "application/octet-stream", big);
    w.AddAttachment(30, 0, "nothing", "", {});
    for (uint32_t i = 100; i < 200; ++i) w.Write(ch, i, i, i, Payload(i));
    w.Close();
  }
  for (const bool use_summary : {true, false}) {
    SCOPED_TRACE(use_summary ? "summary" : "scan");
    Reader r(p, ReaderOptions{.use_summary = use_summary});
    EXPECT_EQ(r.used_summary(), use_summary);
    EXPECT_EQ(r.statistics()->attachment_count, 3u);
    EXPECT_EQ(r.statistics()->metadata_count, 2u);
    const auto md = r.ReadMetadata();
    ASSERT_EQ(md.size(), 2u);
    EXPECT_EQ(md[0].name, "vorloop_run");
    EXPECT_EQ(md[0].entries,
              (vorloop::mcap::KeyValueMap{{"config_sha256", "abc"}, {"trial", "3"}}));
    EXPECT_EQ(md[1].name, "empty");
    EXPECT_TRUE(md[1].entries.empty());
    ASSERT_EQ(r.attachments().size(), 3u);
    EXPECT_EQ(r.attachments()[0].name, "config.yaml");
    EXPECT_EQ(r.attachments()[1].data_size, big.size());
    const auto a0 = r.ReadAttachment(r.attachments()[0]);
    EXPECT_EQ(a0.media_type, "text/yaml");
    EXPECT_EQ(a0.log_time, 10u);
    EXPECT_EQ(a0.create_time, 5u);
    EXPECT_EQ(std::string(a0.data.begin(), a0.data.end()), "a: 1\n");
    EXPECT_EQ(r.ReadAttachment(r.attachments()[1]).data, big);
    EXPECT_TRUE(r.ReadAttachment(r.attachments()[2]).data.empty());
    EXPECT_TRUE(r.Verify().empty()) << IssuesText(r.Verify());
  }

  // A flipped byte in the big attachment fails its CRC, naming the attachment's offset.
  std::vector<uint8_t> b = ReadBytes(p);
  const uint64_t at = Reader(p).attachments()[1].offset;
  b[at + 1000] ^= 0x04;
  const fs::path bad = dir_ / "bad.mcap";
  WriteBytes(bad, b, b.size());
  Reader r(bad);
  const std::string err = ErrorOf<Error>([&] { r.ReadAttachment(r.attachments()[1]); });
  EXPECT_HAS(err, "attachment at offset " + std::to_string(at));
  EXPECT_HAS(err, "CRC mismatch");
}

// ---- Errors ----

TEST_F(McapTest, IoErrorThrowsNamingTheFile) {
  const std::string full = ErrorOf<std::runtime_error>([] { Writer w("/dev/full"); });
  EXPECT_HAS(full, "/dev/full");
  EXPECT_HAS(full, std::strerror(ENOSPC));

  const fs::path missing = dir_ / "no" / "such" / "dir.mcap";
  const std::string open = ErrorOf<std::runtime_error>([&] { Writer w(missing); });
  EXPECT_HAS(open, missing.string());
  EXPECT_HAS(open, std::strerror(ENOENT));

  EXPECT_HAS(ErrorOf<Error>([&] { Reader r(missing); }), missing.string());
}

// A write that fails in the middle of a run (file size limit: EFBIG) throws, names the file, and
// the writer refuses everything after it.
TEST_F(McapTest, WriteErrorMidRunThrowsAndWriterRefusesFurtherCalls) {
  const fs::path p = dir_ / "run.mcap";
  rlimit old{};
  ASSERT_EQ(::getrlimit(RLIMIT_FSIZE, &old), 0);
  const auto old_handler = ::signal(SIGXFSZ, SIG_IGN);
  std::string err;
  {
    Writer w(p, Options("", 4096));
    const uint16_t ch = w.AddChannel(0, "/a", "cdr");
    rlimit lim = old;
    lim.rlim_cur = 64 * 1024;
    ASSERT_EQ(::setrlimit(RLIMIT_FSIZE, &lim), 0);
    err = ErrorOf<std::runtime_error>([&] {
      for (uint32_t i = 0; i < 100000; ++i) w.Write(ch, i, i, i, Payload(i));
    });
    ::setrlimit(RLIMIT_FSIZE, &old);
    EXPECT_HAS(ErrorOf<Error>([&] { w.Flush(); }), "failed earlier");
    EXPECT_HAS(ErrorOf<Error>([&] { w.Close(); }), "failed earlier");
  }
  ::signal(SIGXFSZ, old_handler);
  EXPECT_HAS(err, p.string());
  EXPECT_HAS(err, std::strerror(EFBIG));
  // What reached the file is still readable up to the last complete chunk.
  Reader r(p);
  EXPECT_TRUE(r.truncated());
  EXPECT_GT(r.statistics()->message_count, 0u);
}

TEST_F(McapTest, MisuseIsRefused) {
  const fs::path p = dir_ / "run.mcap";
  EXPECT_THROW(Writer(p, Options("gzip")), std::invalid_argument);
  Writer w(p);
  const uint8_t d[1] = {1};
  EXPECT_THROW(w.Write(1, 0, 0, 0, d), std::invalid_argument);
  EXPECT_THROW(w.AddChannel(3, "/a", "cdr"), std::invalid_argument);
  const uint16_t ch = w.AddChannel(0, "/a", "cdr");
  w.Write(ch, 0, 0, 0, d);
  w.Close();
  EXPECT_THROW(w.Write(ch, 0, 0, 0, d), std::logic_error);
  EXPECT_THROW(w.Close(), std::logic_error);
}

TEST_F(McapTest, NotAnMcapFileIsRefused) {
  const fs::path p = dir_ / "x.mcap";
  WriteBytes(p, std::vector<uint8_t>(100, 'x'), 100);
  EXPECT_HAS(ErrorOf<Error>([&] { Reader r(p); }), "not an MCAP file");
  WriteBytes(p, {}, 0);
  EXPECT_HAS(ErrorOf<Error>([&] { Reader r(p); }), "not an MCAP file");
  EXPECT_THROW(vorloop::mcap::Recover(p, dir_ / "y.mcap"), Error);
}

// ---- Hot path ----

TEST_F(McapTest, WriteDoesNotAllocateInSteadyState) {
  const fs::path p = dir_ / "run.mcap";
  Writer w(p, Options("zstd", 16 * 1024));
  const uint16_t a = w.AddChannel(0, "/a", "cdr");
  const uint16_t b = w.AddChannel(0, "/b", "cdr");
  std::vector<std::vector<uint8_t>> payloads;
  for (uint32_t i = 0; i < 64; ++i) payloads.push_back(Payload(i));
  uint32_t seq = 0;
  uint64_t record_bytes = 0;  // uncompressed bytes of the Message records written
  const auto write = [&](uint32_t n) {
    for (uint32_t i = 0; i < n; ++i, ++seq) {
      const std::vector<uint8_t>& d = payloads[seq % 64];
      w.Write(seq % 3 != 0 ? a : b, seq, seq, seq, d);
      record_bytes += 9 + 22 + d.size();
    }
  };
  write(5000);  // warm-up: the buffers grow to their steady size
  w.Flush();
  {
    vorloop::test::ScopedAllocationCount count;
    write(50);  // inside one chunk
    EXPECT_EQ(count.count(), 0);
  }
  const uint64_t before = record_bytes;
  int64_t allocations = 0;
  {
    vorloop::test::ScopedAllocationCount count;
    write(50000);
    allocations = count.count();
  }
  // Closing a chunk appends to the summary's chunk lists (amortized doubling): far fewer
  // allocations than chunks, and none per message.
  const uint64_t chunks = (record_bytes - before) / (16 * 1024);
  ASSERT_GT(chunks, 400u);
  EXPECT_LT(allocations, static_cast<int64_t>(chunks / 20)) << chunks << " chunks";
  w.Close();
}

}  // namespace
