// common/state: the tagged state encoding (StateWriter/StateReader) and state files. Every refusal
// is a StateError naming the source, the byte offset, the field and what was expected.
#include <gtest/gtest.h>

#include <unistd.h>

#include <array>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "common/state/state_file.h"
#include "common/state/state_io.h"

namespace {

using vorloop::state::StateError;
using vorloop::state::StateReader;
using vorloop::state::StateWriter;

#define EXPECT_HAS(text, part)                               \
  EXPECT_NE(std::string(text).find(part), std::string::npos) \
      << "missing '" << (part) << "' in: " << (text)

/// The message of the StateError `f` throws ("" if none).
template <class F>
std::string StateErrorOf(F&& f) {
  try {
    f();
  } catch (const StateError& e) {
    return e.what();
  }
  return "";
}

struct Pod {
  int32_t a;
  double b;
};

std::vector<uint8_t> SampleState() {
  StateWriter w;
  w.Begin("component", 3);
  w.Put("step", int64_t{-42});
  w.Put("flag", uint8_t{1});
  w.Put("pod", Pod{7, 2.5});
  w.Put("arr", std::array<int, 3>{1, 2, 3});
  w.PutString("name", "brain \xc2\xa7 1");
  w.PutString("empty", "");
  w.PutVec("v", std::vector<double>{0.5, -1.25, 1e300});
  w.PutVec("none", std::vector<float>{});
  const std::vector<uint16_t> s{9, 8};
  w.PutSpan<uint16_t>("span", s);
  w.PutBytes("blob", std::vector<uint8_t>{1, 2, 3, 4, 5});
  w.Begin("second", 1);
  w.PutVec("queue", std::vector<int32_t>{5, 6, 7, 8});
  return w.Take();
}

void ReadSample(StateReader& r) {
  r.Begin("component", 3);
  EXPECT_EQ(r.Get<int64_t>("step"), -42);
  uint8_t flag = 0;
  r.Get("flag", &flag);
  EXPECT_EQ(flag, 1);
  const Pod p = r.Get<Pod>("pod");
  EXPECT_EQ(p.a, 7);
  EXPECT_EQ(p.b, 2.5);
  EXPECT_EQ((r.Get<std::array<int, 3>>("arr")), (std::array<int, 3>{1, 2, 3}));
  EXPECT_EQ(r.GetString("name"), "brain \xc2\xa7 1");
  EXPECT_EQ(r.GetString("empty"), "");
  std::vector<double> v(3);
  r.GetVec("v", &v);
  EXPECT_EQ(v, (std::vector<double>{0.5, -1.25, 1e300}));
  std::vector<float> none;
  r.GetVec("none", &none);
  std::array<uint16_t, 2> s{};
  r.GetSpan<uint16_t>("span", s);
  EXPECT_EQ(s[0], 9);
  EXPECT_EQ(s[1], 8);
  EXPECT_EQ(r.GetBytes("blob"), (std::vector<uint8_t>{1, 2, 3, 4, 5}));
  r.Begin("second", 1);
  std::vector<int32_t> q;
  r.GetVecResize("queue", &q, 10);
  EXPECT_EQ(q, (std::vector<int32_t>{5, 6, 7, 8}));
}

TEST(StateIo, RoundTripOfEveryKindOfField) {
  const std::vector<uint8_t> bytes = SampleState();
  StateReader r(bytes, "sample");
  ReadSample(r);
  EXPECT_TRUE(r.at_end());
  EXPECT_EQ(r.offset(), bytes.size());
  EXPECT_NO_THROW(r.ExpectEnd());
  EXPECT_EQ(r.what(), "sample");
}

TEST(StateIo, TheEncodingIsTaggedLittleEndianFixedWidth) {
  StateWriter w;
  w.Put("ab", uint32_t{0x01020304});
  // u16 name length, name, u32 element size, u64 count, the value.
  const std::vector<uint8_t> expected{2, 0, 'a', 'b', 4, 0, 0, 0, 1, 0,
                                      0, 0, 0,   0,   0, 0, 4, 3, 2, 1};
  EXPECT_EQ(w.bytes(), expected);
}

TEST(StateIo, AWrongFieldNameNamesBothFieldsAndTheOffset) {
  StateWriter w;
  w.Put("first", 1.0);
  w.Put("speed", 2.0);
  const auto bytes = w.Take();
  StateReader r(bytes, "checkpoints/trial-3/body.state");
  r.Get<double>("first");
  const std::size_t at = r.offset();
  const std::string m = StateErrorOf([&] { r.Get<double>("velocity"); });
  EXPECT_HAS(m, "checkpoints/trial-3/body.state");
  EXPECT_HAS(m, "byte " + std::to_string(at));
  EXPECT_HAS(m, "field 'velocity'");
  EXPECT_HAS(m, "found field 'speed'");
  EXPECT_EQ(r.offset(), at) << "a failed read does not move";
}

TEST(StateIo, AWrongSectionOrSectionVersionIsRefused) {
  StateWriter w;
  w.Begin("brain.network", 2);
  const auto bytes = w.Take();
  {
    StateReader r(bytes, "s");
    const std::string m = StateErrorOf([&] { r.Begin("body.plant", 2); });
    EXPECT_HAS(m, "body.plant");
    EXPECT_HAS(m, "brain.network");
  }
  {
    StateReader r(bytes, "s");
    const std::string m = StateErrorOf([&] { r.Begin("brain.network", 3); });
    EXPECT_HAS(m, "expected section version 3, found version 2");
  }
}

TEST(StateIo, AWrongCountIsRefusedNeverTruncated) {
  StateWriter w;
  w.PutVec("v_mV", std::vector<double>{1, 2, 3});
  const auto bytes = w.Take();
  {
    StateReader r(bytes, "s");
    std::vector<double> v(4);
    const std::string m = StateErrorOf([&] { r.GetVec("v_mV", &v); });
    EXPECT_HAS(m, "field 'v_mV'");
    EXPECT_HAS(m, "expected 4 elements, found 3 elements");
  }
  {
    StateReader r(bytes, "s");
    std::vector<double> v(2);
    EXPECT_HAS(StateErrorOf([&] { r.GetVec("v_mV", &v); }), "expected 2 elements, found 3");
  }
  {
    StateReader r(bytes, "s");
    EXPECT_HAS(StateErrorOf([&] { r.Get<double>("v_mV"); }), "expected 1 value, found 3 values");
  }
  {
    StateReader r(bytes, "s");
    std::vector<double> v;
    EXPECT_HAS(StateErrorOf([&] { r.GetVecResize("v_mV", &v, 2); }),
               "expected at most 2 elements, found 3");
  }
}

TEST(StateIo, AWrongElementSizeIsRefused) {
  StateWriter w;
  w.Put("n", int32_t{5});
  const auto bytes = w.Take();
  StateReader r(bytes, "s");
  EXPECT_HAS(StateErrorOf([&] { r.Get<int64_t>("n"); }),
             "expected elements of 8 bytes, found elements of 4 bytes");
}

TEST(StateIo, EveryTruncationIsRefusedAsTruncated) {
  const std::vector<uint8_t> bytes = SampleState();
  for (std::size_t n = 0; n < bytes.size(); ++n) {
    const std::vector<uint8_t> cut(bytes.begin(), bytes.begin() + static_cast<std::ptrdiff_t>(n));
    StateReader r(cut, "cut");
    bool refused = false;
    try {
      ReadSample(r);
    } catch (const StateError& e) {
      refused = true;
      EXPECT_HAS(e.what(), "cut: byte ");
      EXPECT_HAS(e.what(), "truncated");
    }
    EXPECT_TRUE(refused) << "a state cut to " << n << " of " << bytes.size() << " bytes was read";
  }
}

TEST(StateIo, ACorruptCountIsRefusedWithoutAllocatingIt) {
  StateWriter w;
  w.PutVec("q", std::vector<uint64_t>{1, 2});
  std::vector<uint8_t> bytes = w.Take();
  const uint64_t huge = uint64_t{1} << 60;
  std::memcpy(bytes.data() + 2 + 1 + 4, &huge, sizeof huge);  // the count
  StateReader r(bytes, "s");
  std::vector<uint64_t> q;
  const std::string m = StateErrorOf([&] { r.GetVecResize("q", &q, ~uint64_t{0}); });
  EXPECT_HAS(m, "truncated");
  EXPECT_TRUE(q.empty());
}

TEST(StateIo, ExpectEndRefusesBytesLeftOver) {
  StateWriter w;
  w.Put("a", 1);
  w.Put("b", 2);
  const auto bytes = w.Take();
  StateReader r(bytes, "longer");
  r.Get<int>("a");
  EXPECT_FALSE(r.at_end());
  const std::string m = StateErrorOf([&] { r.ExpectEnd(); });
  EXPECT_HAS(m, "longer");
  EXPECT_HAS(m, std::to_string(bytes.size() - r.offset()) + " bytes left");
}

TEST(StateIo, FailThrowsAStateErrorWithTheGivenTexts) {
  const std::vector<uint8_t> none;
  StateReader r(none, "src");
  EXPECT_EQ(StateErrorOf([&] { r.Fail("x", "a", "b"); }),
            "src: byte 0, field 'x': expected a, found b");
}

// --- state files --------------------------------------------------------------------------------

class StateFile : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::temp_directory_path() /
           ("vl_state_file_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::create_directories(dir_);
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }
  std::string Slurp(const std::filesystem::path& p) {
    std::ifstream is(p, std::ios::binary);
    return {std::istreambuf_iterator<char>(is), std::istreambuf_iterator<char>()};
  }
  void Spit(const std::filesystem::path& p, const std::string& s) {
    std::ofstream(p, std::ios::binary | std::ios::trunc) << s;
  }
  std::filesystem::path Write() {
    const auto p = dir_ / "brain.state";
    vorloop::state::WriteStateFile(p, {"brain", "brain", "abc123", 600, "vorloop test"}, payload_);
    return p;
  }
  std::string Refusal(const std::filesystem::path& p) {
    return StateErrorOf([&] { vorloop::state::ReadStateFile(p); });
  }
  std::filesystem::path dir_;
  std::vector<uint8_t> payload_ = SampleState();
};

TEST_F(StateFile, Crc32OfTheCheckString) {
  const std::string s = "123456789";
  EXPECT_EQ(vorloop::state::Crc32({reinterpret_cast<const uint8_t*>(s.data()), s.size()}),
            0xCBF43926u);
}

TEST_F(StateFile, RoundTrip) {
  const auto p = Write();
  EXPECT_FALSE(std::filesystem::exists(p.string() + ".tmp"));
  const vorloop::state::StateFile f = vorloop::state::ReadStateFile(p);
  EXPECT_EQ(f.header.participant, "brain");
  EXPECT_EQ(f.header.role, "brain");
  EXPECT_EQ(f.header.config_sha256, "abc123");
  EXPECT_EQ(f.header.window, 600u);
  EXPECT_EQ(f.header.software_version, "vorloop test");
  EXPECT_EQ(f.payload, payload_);
  const std::string raw = Slurp(p);
  EXPECT_EQ(raw.substr(0, 8), std::string("VLSTATE\0", 8));
}

TEST_F(StateFile, RefusalsNameTheFile) {
  const auto p = Write();
  const std::string good = Slurp(p);
  const std::string name = p.string();

  EXPECT_HAS(Refusal(dir_ / "none.state"), (dir_ / "none.state").string());

  std::string bad = good;
  bad[0] = 'X';
  Spit(p, bad);
  EXPECT_HAS(Refusal(p), name + ": not a vorloop state file");

  bad = good;
  bad[8] = 7;  // format version
  Spit(p, bad);
  EXPECT_HAS(Refusal(p), "state format version 7");

  bad = good;
  bad[bad.size() - 1] = static_cast<char>(bad[bad.size() - 1] ^ 0x80);
  Spit(p, bad);
  EXPECT_HAS(Refusal(p), name + ": CRC mismatch");

  Spit(p, good.substr(0, good.size() - 1));
  EXPECT_HAS(Refusal(p), name + ": truncated");

  Spit(p, good + "x");
  EXPECT_HAS(Refusal(p), name + ": trailing bytes");

  Spit(p, good.substr(0, 12));
  EXPECT_HAS(Refusal(p), name + ": truncated");

  bad = good;
  bad[16] = '[';  // the JSON header
  Spit(p, bad);
  EXPECT_HAS(Refusal(p), name + ": corrupt header");
}

}  // namespace
