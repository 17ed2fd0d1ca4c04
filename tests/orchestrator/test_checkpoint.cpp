// Checkpoint directories (orchestrator/checkpoint.h): round trip, the newest complete checkpoint,
// and every refusal naming the file and the mismatch.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/state/state_file.h"
#include "orchestrator/checkpoint.h"
#include "tests/orchestrator/temp_dir.h"
#include "vorloop/version.h"

namespace vorloop::orchestrator {
namespace {

namespace fs = std::filesystem;
using testing::ReadFile;
using testing::TempDir;
using testing::WriteFile;

constexpr const char* kRunSha = "00112233445566778899aabbccddeeff00112233445566778899aabbccddeeff";

std::vector<uint8_t> Bytes(std::size_t n, uint8_t seed) {
  std::vector<uint8_t> b(n);
  for (std::size_t i = 0; i < n; ++i) b[i] = static_cast<uint8_t>(seed + i * 31);
  return b;
}

Checkpoint Sample(int trial) {
  Checkpoint cp;
  cp.trial = trial;
  cp.window = static_cast<uint64_t>(trial) * 100;
  cp.run_sha256 = kRunSha;
  cp.parts = {{"brain", "brain", "sha-brain", Bytes(5000, 1)},
              {"body", "body", "sha-body", Bytes(300, 2)},
              {"transfer_functions", "tf", "sha-tf", {}},
              {"orchestrator", "orchestrator", kRunSha, Bytes(64, 3)}};
  return cp;
}

const std::vector<std::string> kAllParts{"brain", "body", "transfer_functions", "orchestrator"};

/// The message of ReadCheckpoint's refusal ("" if it read the checkpoint).
std::string Refusal(const fs::path& dir, const std::string& name,
                    const std::string& run_sha = kRunSha,
                    const std::vector<std::string>& parts = kAllParts) {
  try {
    ReadCheckpoint(dir, name, run_sha, parts);
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "";
}

#define EXPECT_HAS(text, part)                               \
  EXPECT_NE(std::string(text).find(part), std::string::npos) \
      << "missing '" << (part) << "' in: " << (text)

void EditManifest(const fs::path& file, const std::string& key, const nlohmann::json& value) {
  nlohmann::json m = nlohmann::json::parse(ReadFile(file));
  m[key] = value;
  WriteFile(file, m.dump(2));
}

TEST(CheckpointFiles, WriteThenReadGivesEveryPartBack) {
  TempDir d;
  const Checkpoint cp = Sample(3);
  const fs::path dir = WriteCheckpoint(d.path(), cp);
  EXPECT_EQ(dir, d / "trial-3");
  // Layout: the manifest and one state file per part, nothing temporary left.
  std::vector<std::string> files;
  for (const auto& e : fs::directory_iterator(dir)) files.push_back(e.path().filename().string());
  std::sort(files.begin(), files.end());
  EXPECT_EQ(files, (std::vector<std::string>{"body.state", "brain.state", "manifest.json",
                                             "orchestrator.state", "transfer_functions.state"}));
  EXPECT_FALSE(fs::exists(d / "trial-3.tmp"));

  const Checkpoint back = ReadCheckpoint(d.path(), "trial-3", kRunSha, kAllParts);
  EXPECT_EQ(back.trial, 3);
  EXPECT_EQ(back.window, 300u);
  EXPECT_EQ(back.run_sha256, kRunSha);
  ASSERT_EQ(back.parts.size(), cp.parts.size());
  for (std::size_t i = 0; i < cp.parts.size(); ++i) {
    EXPECT_EQ(back.parts[i].name, cp.parts[i].name);
    EXPECT_EQ(back.parts[i].role, cp.parts[i].role);
    EXPECT_EQ(back.parts[i].config_sha256, cp.parts[i].config_sha256);
    EXPECT_EQ(back.parts[i].bytes, cp.parts[i].bytes);
  }
  ASSERT_NE(back.Find("body"), nullptr);
  EXPECT_EQ(back.Find("body")->bytes, cp.parts[1].bytes);
  EXPECT_EQ(back.Find("eyes"), nullptr);

  // Each file is a state file whose header repeats the manifest.
  const state::StateFile f = state::ReadStateFile(dir / "brain.state");
  EXPECT_EQ(f.header.participant, "brain");
  EXPECT_EQ(f.header.role, "brain");
  EXPECT_EQ(f.header.window, 300u);
  EXPECT_EQ(f.header.config_sha256, "sha-brain");
  EXPECT_EQ(f.header.software_version, VL_SOFTWARE_VERSION);
  const auto m = nlohmann::json::parse(ReadFile(dir / "manifest.json"));
  EXPECT_EQ(m["format_version"], kCheckpointFormatVersion);
  EXPECT_EQ(m["software_version"], VL_SOFTWARE_VERSION);
  EXPECT_EQ(m["trial"], 3);
  EXPECT_EQ(m["window"], 300);
  EXPECT_EQ(m["parts"].size(), 4u);
  EXPECT_EQ(m["parts"][0]["file"], "brain.state");
  EXPECT_EQ(m["parts"][0]["bytes"], 5000);
}

TEST(CheckpointFiles, WritingTheSameTrialAgainReplacesIt) {
  TempDir d;
  WriteCheckpoint(d.path(), Sample(2));
  Checkpoint again = Sample(2);
  again.parts[1].bytes = Bytes(10, 9);
  WriteCheckpoint(d.path(), again);
  EXPECT_EQ(ReadCheckpoint(d.path(), "trial-2", kRunSha, kAllParts).Find("body")->bytes,
            Bytes(10, 9));
  EXPECT_FALSE(fs::exists(d / "trial-2.old"));
  EXPECT_FALSE(fs::exists(d / "trial-2.tmp"));
}

TEST(CheckpointFiles, LatestPicksTheHighestCompleteTrial) {
  TempDir d;
  EXPECT_EQ(LatestCheckpoint(d / "missing"), "");
  EXPECT_EQ(LatestCheckpoint(d.path()), "");
  for (int t : {1, 3, 10}) WriteCheckpoint(d.path(), Sample(t));
  EXPECT_EQ(LatestCheckpoint(d.path()), "trial-10") << "numeric, not lexicographic";
  // A checkpoint being written (trial-K.tmp, even with its manifest already), one without a
  // manifest, and names that are not checkpoints are ignored.
  fs::copy(d / "trial-10", d / "trial-20.tmp", fs::copy_options::recursive);
  fs::copy(d / "trial-10", d / "trial-30.old", fs::copy_options::recursive);
  fs::create_directories(d / "trial-15");
  fs::create_directories(d / "trial-x");
  WriteFile(d / "trial-x" / "manifest.json", "{}");
  WriteFile(d / "trial-40", "not a directory");
  EXPECT_EQ(LatestCheckpoint(d.path()), "trial-10");
}

TEST(CheckpointFiles, RefusesAFlippedByteByItsCrcNamingTheFile) {
  TempDir d;
  const fs::path dir = WriteCheckpoint(d.path(), Sample(1));
  std::string bytes = ReadFile(dir / "body.state");
  bytes[bytes.size() - 10] = static_cast<char>(bytes[bytes.size() - 10] ^ 0x01);
  WriteFile(dir / "body.state", bytes);
  const std::string m = Refusal(d.path(), "trial-1");
  EXPECT_HAS(m, (dir / "body.state").string());
  EXPECT_HAS(m, "CRC mismatch");
}

TEST(CheckpointFiles, RefusesATruncatedFileNamingIt) {
  TempDir d;
  const fs::path dir = WriteCheckpoint(d.path(), Sample(1));
  fs::resize_file(dir / "brain.state", fs::file_size(dir / "brain.state") - 100);
  const std::string m = Refusal(d.path(), "trial-1");
  EXPECT_HAS(m, (dir / "brain.state").string());
  EXPECT_HAS(m, "truncated");

  fs::resize_file(dir / "brain.state", 10);  // inside the fixed header
  const std::string h = Refusal(d.path(), "trial-1");
  EXPECT_HAS(h, (dir / "brain.state").string());
  EXPECT_HAS(h, "truncated");
}

TEST(CheckpointFiles, RefusesAnotherRunSha256NamingTheManifest) {
  TempDir d;
  const fs::path dir = WriteCheckpoint(d.path(), Sample(1));
  const std::string m = Refusal(d.path(), "trial-1", std::string(64, 'f'));
  EXPECT_HAS(m, (dir / "manifest.json").string());
  EXPECT_HAS(m, "run_sha256");
  EXPECT_HAS(m, kRunSha);
  EXPECT_HAS(m, "seed or trial count changed");
}

TEST(CheckpointFiles, RefusesAMissingPartNamingTheFileItExpected) {
  TempDir d;
  const fs::path dir = WriteCheckpoint(d.path(), Sample(1));
  std::vector<std::string> parts = kAllParts;
  parts.push_back("eyes");
  const std::string m = Refusal(d.path(), "trial-1", kRunSha, parts);
  EXPECT_HAS(m, (dir / "manifest.json").string());
  EXPECT_HAS(m, "no state for participant 'eyes'");
  EXPECT_HAS(m, (dir / "eyes.state").string());

  // A part the manifest lists but whose file is gone.
  fs::remove(dir / "orchestrator.state");
  const std::string f = Refusal(d.path(), "trial-1");
  EXPECT_HAS(f, (dir / "orchestrator.state").string());
  EXPECT_HAS(f, "missing");

  // No manifest: not a checkpoint.
  EXPECT_HAS(Refusal(d.path(), "trial-7"), (d / "trial-7" / "manifest.json").string());
}

TEST(CheckpointFiles, RefusesAnotherSoftwareOrFormatVersionNamingTheManifest) {
  TempDir d;
  const fs::path dir = WriteCheckpoint(d.path(), Sample(1));
  const fs::path manifest = dir / "manifest.json";
  const std::string original = ReadFile(manifest);
  EditManifest(manifest, "software_version", "vorloop 0.0.1");
  const std::string m = Refusal(d.path(), "trial-1");
  EXPECT_HAS(m, manifest.string());
  EXPECT_HAS(m, "written by vorloop 0.0.1");
  EXPECT_HAS(m, VL_SOFTWARE_VERSION);

  WriteFile(manifest, original);
  EditManifest(manifest, "format_version", 99);
  const std::string f = Refusal(d.path(), "trial-1");
  EXPECT_HAS(f, manifest.string());
  EXPECT_HAS(f, "format version 99");

  WriteFile(manifest, "{ not json");
  EXPECT_HAS(Refusal(d.path(), "trial-1"), "not valid JSON");
}

TEST(CheckpointFiles, RefusesAStateFileOfAnotherParticipantOrWindow) {
  TempDir d;
  const fs::path dir = WriteCheckpoint(d.path(), Sample(1));
  fs::copy_file(dir / "brain.state", dir / "body.state", fs::copy_options::overwrite_existing);
  const std::string m = Refusal(d.path(), "trial-1");
  EXPECT_HAS(m, (dir / "body.state").string());
  EXPECT_HAS(m, "header says participant 'brain'");

  // The state files of another checkpoint (another window) under this manifest.
  const fs::path other = WriteCheckpoint(d.path(), Sample(2));
  fs::copy_file(other / "brain.state", dir / "brain.state", fs::copy_options::overwrite_existing);
  fs::copy_file(other / "body.state", dir / "body.state", fs::copy_options::overwrite_existing);
  const std::string w = Refusal(d.path(), "trial-1");
  EXPECT_HAS(w, (dir / "brain.state").string());
  EXPECT_HAS(w, "window 200");
}

}  // namespace
}  // namespace vorloop::orchestrator
