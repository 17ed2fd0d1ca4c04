// The recorder over fake links (no DDS, no engines): the tap sees every stepped window, channels
// and messages land in the MCAP file, run_id normalisation, a flushed file survives a cut, and
// an encode failure is an error naming the participant and the window.
#include <gtest/gtest.h>

#include <fstream>

#include "common/mcap/mcap.h"
#include "fake_link.h"
#include "orchestrator/participants.h"
#include "orchestrator/recording/recorder.h"
#include "temp_dir.h"

namespace vorloop::orchestrator {
namespace {

using testing::FakeLink;

TEST(ZeroRunId, ClearsTheLeadingUint64ForXcdr1AndXcdr2) {
  std::vector<uint8_t> x1 = {0x00, 0x01, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9};
  EXPECT_TRUE(recording::ZeroRunId(&x1));
  EXPECT_EQ(x1, (std::vector<uint8_t>{0x00, 0x01, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 9}));
  // D_CDR2_LE (appendable, XCDR2): a 4-byte DHEADER precedes run_id.
  std::vector<uint8_t> x2 = {0x00, 0x15, 0, 0, 0xAA, 0xAA, 0xAA, 0xAA, 1, 2, 3, 4, 5, 6, 7, 8};
  EXPECT_TRUE(recording::ZeroRunId(&x2));
  EXPECT_EQ(
      x2, (std::vector<uint8_t>{0x00, 0x15, 0, 0, 0xAA, 0xAA, 0xAA, 0xAA, 0, 0, 0, 0, 0, 0, 0, 0}));
  std::vector<uint8_t> other = {0x00, 0x03, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8};  // PL_CDR_LE
  EXPECT_FALSE(recording::ZeroRunId(&other));
  EXPECT_EQ(other[4], 1);
  std::vector<uint8_t> short_one = {0x00, 0x01, 0, 0, 1};
  EXPECT_FALSE(recording::ZeroRunId(&short_one));
}

TEST(Recorder, RecordsEveryWindowOfEveryLinkAsTheTapOfTheLinkSet) {
  const testing::TempDir dir;
  auto log = std::make_shared<testing::CallLog>();
  std::vector<std::unique_ptr<Link>> v;
  v.push_back(std::make_unique<FakeLink>("a", "brain", log));
  v.push_back(std::make_unique<FakeLink>("b", "body", log));
  LinkSet links(std::move(v));
  const auto file = dir / "rec.mcap";
  {
    recording::Recorder rec(file, links.links(), 10'000'000);
    links.AddTap(&rec);
    for (uint64_t k = 0; k < 5; ++k) ASSERT_TRUE(links.Step(k).ok);
    rec.Event(5, R"({"event":"run_end"})");
    rec.Close();
    EXPECT_EQ(rec.message_count(), 5u * 4 + 1);
  }
  const mcap::Reader r(file);
  EXPECT_TRUE(r.Verify().empty());
  std::map<std::string, int> per_topic;
  for (const mcap::Message& m : r.Messages()) {
    ++per_topic[m.channel->topic];
    if (m.channel->topic == recording::kEventsTopic) continue;
    EXPECT_EQ(m.log_time, uint64_t{m.sequence} * 10'000'000);
    EXPECT_EQ(m.channel->schema_id, 0) << "fake types have no IDL: no schema";
  }
  EXPECT_EQ(per_topic["/a/input"], 5);
  EXPECT_EQ(per_topic["/a/output"], 5);
  EXPECT_EQ(per_topic["/b/output"], 5);
  EXPECT_EQ(per_topic[recording::kEventsTopic], 1);

  // An encode failure ends the step with an error naming the participant and the window. A
  // window's output is encoded while the next window is stepped (Recorder::Meanwhile): the encoder
  // broken after window 0 fails on window 0's output, in the step of window 1.
  const auto file2 = dir / "rec2.mcap";
  auto log2 = std::make_shared<testing::CallLog>();
  std::vector<std::unique_ptr<Link>> v2;
  v2.push_back(std::make_unique<FakeLink>("c", "body", log2));
  auto* c = static_cast<FakeLink*>(v2[0].get());
  LinkSet links2(std::move(v2));
  recording::Recorder rec2(file2, links2.links(), 10'000'000);
  links2.AddTap(&rec2);
  ASSERT_TRUE(links2.Step(0).ok);
  c->FailEncode(true);
  try {
    links2.Step(1);
    FAIL() << "expected an error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("output of 'c' in window 0"), std::string::npos)
        << e.what();
  }
}

// The recorder writes a window while the next one is stepped (Recorder::Meanwhile), after the
// transfer functions have replaced the inputs: each window's recorded input is still the one that
// went into that window, and its output the one that came out of it.
TEST(Recorder, EachWindowIsRecordedWithItsOwnInputAndOutput) {
  const testing::TempDir dir;
  auto log = std::make_shared<testing::CallLog>();
  std::vector<std::unique_ptr<Link>> v;
  v.push_back(std::make_unique<FakeLink>("a", "brain", log));
  auto* a = static_cast<FakeLink*>(v[0].get());
  LinkSet links(std::move(v));
  const auto file = dir / "rec.mcap";
  std::map<uint64_t, std::vector<uint8_t>> sent_input;
  {
    recording::Recorder rec(file, links.links(), 10'000'000);
    links.AddTap(&rec);
    for (uint64_t k = 0; k < 4; ++k) {
      // What the TFs do after window k-1: the input of window k.
      a->ClearInput();
      std::string why;
      ASSERT_TRUE(a->MergeInput(testing::kBytesType, testing::U64Bytes(100 + k), &why)) << why;
      a->FinishInput();
      std::vector<uint8_t> cdr;
      ASSERT_TRUE(a->EncodeInput(&cdr, &why));
      sent_input[k] = cdr;
      ASSERT_TRUE(links.Step(k).ok);
      // Window k is written only in the next step (or at Close): until then only the windows
      // before it are in the writer.
      EXPECT_EQ(rec.message_count(), 2 * k) << "window " << k;
    }
    rec.Close();
    EXPECT_EQ(rec.message_count(), 8u);
  }
  const mcap::Reader r(file);
  EXPECT_TRUE(r.Verify().empty());
  int inputs = 0, outputs = 0;
  for (const mcap::Message& m : r.Messages()) {
    if (m.channel->topic == "/a/input") {
      EXPECT_EQ(std::vector<uint8_t>(m.data.begin(), m.data.end()), sent_input[m.sequence])
          << "input of window " << m.sequence;
      ++inputs;
    } else if (m.channel->topic == "/a/output") {
      EXPECT_EQ(std::vector<uint8_t>(m.data.begin(), m.data.end()),
                testing::U64Bytes(100 + m.sequence + 1))
          << "output of window " << m.sequence;
      ++outputs;
    }
  }
  EXPECT_EQ(inputs, 4);
  EXPECT_EQ(outputs, 4);
}

TEST(Recorder, AFlushedRecordingCutOffLaterKeepsTheFlushedWindows) {
  const testing::TempDir dir;
  auto log = std::make_shared<testing::CallLog>();
  std::vector<std::unique_ptr<Link>> v;
  v.push_back(std::make_unique<FakeLink>("a", "brain", log));
  LinkSet links(std::move(v));
  const auto file = dir / "rec.mcap";
  std::string flushed;
  {
    recording::Recorder rec(file, links.links(), 10'000'000);
    links.AddTap(&rec);
    for (uint64_t k = 0; k < 3; ++k) ASSERT_TRUE(links.Step(k).ok);
    rec.Flush();                        // a trial end
    flushed = testing::ReadFile(file);  // what a crash now would leave
    for (uint64_t k = 3; k < 6; ++k) ASSERT_TRUE(links.Step(k).ok);
  }
  const auto cut = dir / "cut.mcap";
  std::ofstream(cut, std::ios::binary) << flushed;
  const mcap::Reader r(cut);
  EXPECT_TRUE(r.truncated());
  int n = 0;
  for (const mcap::Message& m : r.Messages()) n += m.sequence < 3 ? 1 : 100;
  EXPECT_EQ(n, 3 * 2);
}

}  // namespace
}  // namespace vorloop::orchestrator
