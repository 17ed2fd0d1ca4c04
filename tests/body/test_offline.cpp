// The `body_server --offline` driver (vorloop::body_offline): the head-sine drive with a command
// CSV writes one joint-state row per window and a summary; bad options and CSV rows are errors
// with exit code 2 naming the option, file, line and field.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "body_server/offline.h"

namespace vorloop::body {
namespace {

namespace fs = std::filesystem;
const fs::path kSource = VL_SOURCE_DIR;
const std::string kConfig = (kSource / "configs/body/icub_vor_head.yaml").string();

fs::path TempDir(const std::string& name) {
  const fs::path d = fs::path(::testing::TempDir()) / ("vorloop_body_offline_" + name);
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

int RunCli(std::vector<std::string> args) {
  args.insert(args.begin(), "body_server");
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  return RunBodyServerMain(static_cast<int>(argv.size()), argv.data());
}

std::vector<std::string> Lines(const fs::path& file) {
  std::ifstream in(file);
  std::vector<std::string> lines;
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  return lines;
}

TEST(BodyOffline, HeadSineWithEyeCommandsWritesEveryWindow) {
  const fs::path dir = TempDir("run");
  std::ofstream(dir / "eyes.csv") << "window,joint,mode,value\n"
                                     "0,eye_version,velocity,0.5\n"
                                     "10,eye_vergence,position,0.02\n";
  ASSERT_EQ(
      RunCli({"--offline", "--config", kConfig, "--drive", "head-sine", "--commands",
              (dir / "eyes.csv").string(), "--windows", "120", "--out", (dir / "out").string()}),
      0);
  const std::vector<std::string> rows = Lines(dir / "out" / "joint_states.csv");
  ASSERT_EQ(rows.size(), 121u);
  EXPECT_EQ(rows[0].rfind("window,t_sample_s,neck_pitch_pos,", 0), 0u) << rows[0];
  EXPECT_EQ(rows[1].rfind("0,0.009000,", 0), 0u) << rows[1];  // sampled at T_0 + 9 ms
  std::ifstream summary(dir / "out" / "summary.json");
  std::stringstream text;
  text << summary.rdbuf();
  EXPECT_NE(text.str().find("\"windows\": 120"), std::string::npos) << text.str();
  EXPECT_NE(text.str().find("\"rejected_command_windows\": 0"), std::string::npos);
  fs::remove_all(dir);
}

TEST(BodyOffline, BadOptionsAndRowsAreUserErrors) {
  const fs::path dir = TempDir("errors");
  const std::string out = (dir / "out").string();
  EXPECT_EQ(RunCli({"--offline", "--out", out, "--drive", "head-sine"}), 2);  // no --config
  EXPECT_EQ(RunCli({"--offline", "--config", kConfig, "--out", out, "--drive", "sine"}), 2);
  EXPECT_EQ(RunCli({"--offline", "--config", kConfig, "--out", out, "--drive", "head-sine",
                    "--windows", "0"}),
            2);
  std::ofstream(dir / "bad.csv") << "window,joint,mode,value\n0,neck_pitch,velocity,1\n";
  EXPECT_EQ(RunCli({"--offline", "--config", kConfig, "--out", out, "--commands",
                    (dir / "bad.csv").string()}),
            2);  // neck_pitch is locked by the config
  fs::remove_all(dir);
}

// issue 11, defects 8 and 9: a directory as --commands ran with no commands; a window number past
// the 64-bit range was clamped; no mode at all claimed that only --offline exists.
TEST(BodyOffline, DirectoryAsCommandsHugeWindowsAndNoModeAreNamed) {
  const fs::path dir = TempDir("issue11");
  const std::string out = (dir / "out").string();
  auto stderr_of = [](std::vector<std::string> args, int* rc) {
    ::testing::internal::CaptureStderr();
    *rc = RunCli(std::move(args));
    return ::testing::internal::GetCapturedStderr();
  };
  int rc = 0;
  std::string err =
      stderr_of({"--offline", "--config", kConfig, "--out", out, "--commands", dir.string()}, &rc);
  EXPECT_EQ(rc, 2);
  EXPECT_NE(err.find("is a directory; --commands needs a CSV file"), std::string::npos) << err;
  std::ofstream(dir / "big.csv")
      << "window,joint,mode,value\n99999999999999999999,neck_yaw,velocity,1\n";
  err = stderr_of(
      {"--offline", "--config", kConfig, "--out", out, "--commands", (dir / "big.csv").string()},
      &rc);
  EXPECT_EQ(rc, 2);
  EXPECT_NE(err.find("big.csv:2: field 'window'"), std::string::npos) << err;
  err = stderr_of({"--config", kConfig, "--out", out}, &rc);
  EXPECT_EQ(rc, 2);
  EXPECT_NE(err.find("no mode: give --offline"), std::string::npos) << err;
  EXPECT_NE(err.find("--serve"), std::string::npos) << err;
  fs::remove_all(dir);
}

}  // namespace
}  // namespace vorloop::body
