// Unit tests of the replay's pieces that need no run (orchestrator/replay.h): the recorded swaps
// read from /vorloop/events, the plugin lookup by SHA-256, the topic filter. The e2e test
// (tests/e2e/test_replay.cpp) replays real recordings with swaps.
#include <gtest/gtest.h>

#include <fstream>

#include "common/sha256.h"
#include "orchestrator/replay.h"
#include "tests/orchestrator/temp_dir.h"

namespace vorloop::orchestrator {
namespace {

using testing::TempDir;
namespace fs = std::filesystem;

void Write(const fs::path& p, const std::string& text) {
  std::ofstream(p, std::ios::binary) << text;
}

std::string SwapEvent(uint64_t window, const std::string& plugin, const std::string& sha,
                      const std::string& result) {
  return R"({"event":"control","command":"swap","window":)" + std::to_string(window) +
         R"(,"ok":true,"swap":{"tf":"eye_twist","plugin":")" + plugin + R"(","sha256":")" + sha +
         R"(","params":"{gain: 2}","result":")" + result + R"("}})";
}

TEST(ReplaySwapsUnit, RecordedSwapsKeepsTheSwappedOnesInWindowOrderAndNamesAMalformedEvent) {
  RecordedRun run;
  run.file = "r.mcap";
  const std::string sha(64, 'a');
  run.events = {{40, SwapEvent(40, "/b.so", sha, "swapped")},
                {12, SwapEvent(12, "/a.so", sha, "swapped")},
                {20, SwapEvent(20, "/c.so", sha, "refused")},
                {30, R"({"event":"control","command":"pause","window":30})"},
                {100, R"({"event":"run_end","window":100})"}};
  const std::vector<RecordedSwap> s = RecordedSwaps(run);
  ASSERT_EQ(s.size(), 2u);
  EXPECT_EQ(s[0].window, 12u);
  EXPECT_EQ(s[0].plugin, "/a.so");
  EXPECT_EQ(s[1].window, 40u);
  EXPECT_EQ(s[1].tf, "eye_twist");
  ASSERT_TRUE(s[1].params_yaml.has_value());
  EXPECT_EQ(*s[1].params_yaml, "{gain: 2}");

  run.events = {
      {7, R"({"event":"control","command":"swap","swap":{"tf":"x","result":"swapped"}})"}};
  try {
    RecordedSwaps(run);
    FAIL() << "a swap event without plugin was accepted";
  } catch (const std::runtime_error& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("r.mcap: /vorloop/events window 7"), std::string::npos) << what;
    EXPECT_NE(what.find("\"plugin\""), std::string::npos) << what;
  }
  run.events = {{3, "not json"}};
  EXPECT_THROW(RecordedSwaps(run), std::runtime_error);
  run.events = {{3, SwapEvent(3, "/a.so", "abc", "swapped")}};
  EXPECT_THROW(RecordedSwaps(run), std::runtime_error);  // not a SHA-256
}

TEST(ReplaySwapsUnit, FindPluginTakesTheRecordedPathThenSearchesTheDirectoriesByHash) {
  const TempDir dir;
  fs::create_directories(dir / "d1");
  fs::create_directories(dir / "d2");
  Write(dir / "wanted.so", "the wanted build");
  Write(dir / "d1" / "other.so", "another build");
  Write(dir / "d2" / "copy.so", "the wanted build");
  RecordedSwap s;
  s.tf = "eye_twist";
  s.window = 5;
  s.plugin = (dir / "wanted.so").string();
  s.sha256 = Sha256OfFile(dir / "wanted.so");
  std::map<fs::path, std::string> hashes;
  std::string searched;
  EXPECT_EQ(FindPlugin(s, {}, &hashes, &searched), dir / "wanted.so");

  fs::remove(dir / "wanted.so");
  EXPECT_EQ(FindPlugin(s, {dir / "d1", dir / "d2"}, &hashes, &searched), dir / "d2" / "copy.so");

  fs::remove(dir / "d2" / "copy.so");
  Write(dir / "wanted.so", "a rebuild with other bytes");
  hashes.clear();
  EXPECT_EQ(FindPlugin(s, {dir / "d1", dir / "d2"}, &hashes, &searched), fs::path());
  EXPECT_NE(searched.find("a different file"), std::string::npos) << searched;
  EXPECT_NE(searched.find((dir / "d1").string() + " (1 file, none"), std::string::npos) << searched;
  EXPECT_NE(searched.find((dir / "d2").string() + " (0 files, none"), std::string::npos)
      << searched;
  fs::remove(dir / "wanted.so");
  EXPECT_EQ(FindPlugin(s, {}, &hashes, &searched), fs::path());
  EXPECT_NE(searched.find("(no such file); no --plugin-path DIR given"), std::string::npos)
      << searched;
}

TEST(ReplaySwapsUnit, TopicSelectedTakesExactNamesAndGlobs) {
  EXPECT_TRUE(TopicSelected({}, "/body/input"));
  EXPECT_TRUE(TopicSelected({"/body/input"}, "/body/input"));
  EXPECT_FALSE(TopicSelected({"/body/input"}, "/body/output"));
  EXPECT_TRUE(TopicSelected({"/body*"}, "/body/output"));
  EXPECT_TRUE(TopicSelected({"/nope", "/*/out?ut"}, "/brain/output"));
  EXPECT_FALSE(TopicSelected({"/brain/*"}, "/icub/joints"));
  EXPECT_TRUE(TopicSelected({"/icub/[jk]oints"}, "/icub/joints"));
}

}  // namespace
}  // namespace vorloop::orchestrator
