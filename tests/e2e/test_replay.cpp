// End-to-end tests of replay features beyond the basic determinism check of test_recording.cpp
// (docs/recording.md, "Replay"): a recording with hot swaps is replayed with the same swaps, the
// plugin found by its SHA-256 (or the replay refused before the first window); `--publish` plays a
// recording onto DDS for outside readers; `--topic` filters what is compared or published.
//
// The run swaps eye_twist for a variant build (tests/e2e/eye_twist_variant_plugin.cpp: eye_twist
// plus a constant bias) and back, with the real CLI while the test steps the paused run. The bias
// makes the swapped windows visible in the recording (eye_twist's own command is 0 in a short
// run), so a replay that did not apply a swap would mismatch.
#include <gtest/gtest.h>

#include <unistd.h>

#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <optional>
#include <regex>
#include <sstream>
#include <thread>

#include "common/mcap/mcap.h"
#include "common/transport/dds.h"
#include "ros2/ros2_msgs.h"
#include "tests/e2e/e2e_util.h"
#include "transfer_functions/host/cdr_codec.h"
#include "vorloop/vorloop_msgs.h"

namespace vorloop::e2e {
namespace {

using namespace std::chrono_literals;

/// The window of "... done at window N" in a CLI reply, or -1.
int64_t ReplyWindow(const Cli& c) {
  std::smatch m;
  if (!std::regex_search(c.out, m, std::regex(R"(at window (\d+))"))) return -1;
  return std::stoll(m[1]);
}

/// cycles.csv column `name`, one value per window.
std::vector<double> Column(const fs::path& csv, const std::string& name) {
  std::ifstream in(csv);
  std::string line;
  std::getline(in, line);
  std::size_t col = 0, i = 0;
  bool found = false;
  std::stringstream h(line);
  for (std::string c; std::getline(h, c, ','); ++i)
    if (c == name) col = i, found = true;
  EXPECT_TRUE(found) << csv << " has no column " << name;
  std::vector<double> v;
  while (std::getline(in, line)) {
    std::stringstream s(line);
    std::string c;
    for (std::size_t j = 0; j <= col && std::getline(s, c, ','); ++j) {
    }
    v.push_back(std::strtod(c.c_str(), nullptr));
  }
  return v;
}

struct ReplayResult {
  int code{-1};
  std::string log;
  nlohmann::json summary;
};

/// `orchestrator replay <args> --out out --quiet`, bounded by timeout(1).
ReplayResult Replay(const fs::path& out, const std::string& args, int timeout_s = 180) {
  const Cli c = RunCli("replay " + args + " --out " + out.string() + " --quiet", timeout_s);
  ReplayResult r{c.code, c.out, {}};
  if (fs::exists(out / "summary.json")) r.summary = ReadJson(out / "summary.json");
  return r;
}

class ReplaySwaps : public OwnControlDomain {};

TEST_F(ReplaySwaps, ARunWithTwoSwapsReplaysWithThemAndAMissingPluginIsRefused) {
  const fs::path dir = FreshDir("replay_swaps");
  const fs::path out = dir / "run";
  const std::string lib = (BinDir().parent_path() / "lib").string();
  // The variant lives outside the build tree's lib/, so that the test can move it away.
  fs::create_directories(dir / "variant");
  const fs::path variant = dir / "variant" / "libvl_tf_eye_twist_variant.so";
  fs::copy_file(VL_EYE_VARIANT_PLUGIN, variant);

  const std::string run_arg = out.string();
  // Started paused (--paused) and stepped to window 50: the swaps below land where the test
  // wants them however fast the run is (a pause sent after the start once arrived at window 275
  // of the 300, and the run ended during the second swap).
  auto run = StartOrchestrator(SourceDir() / "configs/experiments/rvor.yaml", out,
                               {"--trials", "3", "--quiet", "--paused"});
  const Cli first = RunCli("control " + run_arg + " step 50 --timeout 20000");
  ASSERT_EQ(first.code, 0) << first.out;
  ASSERT_NE(first.out.find("step done at window 0 "), std::string::npos) << first.out;
  // A swap sent to a paused run is answered at once and takes effect at the paused window
  // (docs/control.md); the run is also stepped one window at a time while the requester waits,
  // so that the test does not depend on that (the reply names the window either way).
  const auto swap_while_stepping = [&](const std::string& plugin, const std::string& params) {
    std::atomic<bool> done{false};
    Cli reply;
    std::thread t([&] {
      reply = RunCli("swap " + run_arg + " --tf eye_twist --plugin " + plugin + " --params " +
                     params + " --timeout 20000");
      done = true;
    });
    for (int i = 0; i < 80 && !done; ++i) {
      std::this_thread::sleep_for(250ms);
      if (!done) {
        EXPECT_EQ(RunCli("control " + run_arg + " step 1").code, 0);
      }
    }
    t.join();
    return reply;
  };
  const Cli to_variant = swap_while_stepping(
      variant.string(), "'{agonist_readout: r_ag, antagonist_readout: r_an, bias_rad_s: 0.05}'");
  ASSERT_EQ(to_variant.code, 0) << to_variant.out;
  const int64_t s = ReplyWindow(to_variant);
  ASSERT_LT(s + 100, 300) << "the run was paused too late for the steps below: " << to_variant.out;
  EXPECT_EQ(RunCli("control " + run_arg + " step 30").code, 0);
  const Cli back = swap_while_stepping(lib + "/libvl_tf_eye_twist.so",
                                       "'{agonist_readout: r_ag, antagonist_readout: r_an}'");
  ASSERT_EQ(back.code, 0) << back.out;
  const int64_t b = ReplyWindow(back);
  // "step 30" leaves the run paused at s + 30 or, if a step 1 above came first, later.
  ASSERT_GE(b, s + 30) << back.out;
  EXPECT_EQ(RunCli("control " + run_arg + " resume").code, 0);
  const auto st = run->WaitFor(120s);
  ASSERT_TRUE(st.has_value()) << "the run did not end";
  ASSERT_TRUE(st->ok()) << st->Describe() << "\n" << ReadFile(out.string() + ".log");
  const auto summary = ReadJson(out / "summary.json");
  ASSERT_EQ(summary["swaps"].size(), 2u) << summary["swaps"].dump(1);
  EXPECT_EQ(summary["swaps"][0]["window"], s);
  EXPECT_EQ(summary["swaps"][1]["window"], b);

  // The swaps show in the recorded run: the bias in exactly the windows [s, b), so a replay that
  // missed a swap (or made it at another window) would mismatch.
  const std::vector<double> cmd_eye = Column(out / "cycles.csv", "cmd_eye");
  ASSERT_EQ(cmd_eye.size(), 300u);
  for (int64_t k = 0; k < 300; ++k)
    EXPECT_EQ(cmd_eye[k] != 0.0, k >= s && k < b) << "window " << k << ": " << cmd_eye[k];

  const std::string rec = (out / "recording.mcap").string();
  for (const char* as : {"body", "brain", "tfs"}) {
    SCOPED_TRACE(as);
    const fs::path rout = dir / (std::string("replay_") + as);
    // The live side over DDS for body, in-process for the others (both launchers are covered).
    const std::string args =
        rec + " --as " + as + (std::string(as) == "body" ? "" : " --in-process");
    const ReplayResult r = Replay(rout, args);
    ASSERT_EQ(r.code, 0) << r.log;
    EXPECT_EQ(r.summary["replay_mismatches"], 0);
    EXPECT_EQ(r.summary["replay"]["recorded_swaps"], 2);
    EXPECT_EQ(ReadFile(rout / "cycles.csv"), ReadFile(out / "cycles.csv"));
    if (std::string(as) == "tfs") {  // the recording stands in for the TFs: nothing to swap
      EXPECT_EQ(r.summary["replay"]["applied_swaps"].size(), 0u);
      continue;
    }
    ASSERT_EQ(r.summary["swaps"].size(), 2u) << r.summary.dump(1);
    for (int i = 0; i < 2; ++i) {
      EXPECT_EQ(r.summary["swaps"][i]["result"], "swapped");
      EXPECT_EQ(r.summary["swaps"][i]["window"], summary["swaps"][i]["window"]);
      EXPECT_EQ(r.summary["swaps"][i]["sha256"], summary["swaps"][i]["sha256"]);
    }
  }

  // The variant moved away: refused before the first window, naming TF, window, hash and where
  // it looked; found again with --plugin-path.
  fs::create_directories(dir / "moved");
  fs::rename(variant, dir / "moved" / variant.filename());
  const std::string sha = summary["swaps"][0]["sha256"];
  const ReplayResult refused = Replay(dir / "replay_refused", rec + " --as brain --in-process");
  EXPECT_EQ(refused.code, 2) << refused.log;
  for (const std::string& part :
       {std::string("TF 'eye_twist' at window ") + std::to_string(s), sha, variant.string(),
        std::string("no such file"), std::string("refused before the first window")})
    EXPECT_NE(refused.log.find(part), std::string::npos) << part << " not in:\n" << refused.log;
  EXPECT_FALSE(fs::exists(dir / "replay_refused" / "summary.json"));
  // A different file at the recorded path is refused too, when the searched directories do not
  // hold the file either (build/lib does: the variant is built there).
  fs::copy_file(lib + "/libvl_tf_eye_twist.so", variant);
  const fs::path others = dir / "others";
  fs::create_directories(others);
  fs::copy_file(lib + "/libvl_tf_head_twist.so", others / "libvl_tf_head_twist.so");
  const ReplayResult other = Replay(
      dir / "replay_other", rec + " --as brain --in-process " + "--plugin-path " + others.string());
  EXPECT_EQ(other.code, 2) << other.log;
  EXPECT_NE(other.log.find("a different file"), std::string::npos) << other.log;
  EXPECT_NE(other.log.find("--plugin-path " + others.string() + " (1 file,"), std::string::npos)
      << other.log;
  const ReplayResult found = Replay(
      dir / "replay_found", rec + " --as brain --in-process --plugin-path " + others.string() +
                                " --plugin-path " + (dir / "moved").string());
  ASSERT_EQ(found.code, 0) << found.log;
  EXPECT_EQ(found.summary["replay_mismatches"], 0);
  EXPECT_EQ(found.summary["replay"]["applied_swaps"][0]["file"],
            (dir / "moved" / variant.filename()).string());
}

/// One short in-process recording shared by the publish and topic-filter tests.
class ReplayRecording : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new fs::path(FreshDir("replay_publish"));
    run_ = new OrchestratorRun(RunOrchestrator(SourceDir() / "configs/experiments/rvor.yaml",
                                               *dir_ / "run",
                                               {"--trials", "2", "--in-process", "--quiet"}));
  }
  static void TearDownTestSuite() {
    delete run_;
    delete dir_;
  }
  static fs::path rec() { return run_->out / "recording.mcap"; }
  static fs::path* dir_;
  static OrchestratorRun* run_;
};
fs::path* ReplayRecording::dir_ = nullptr;
OrchestratorRun* ReplayRecording::run_ = nullptr;

/// Everything a Fast DDS reader of ours received from a `replay --publish`.
struct Received {
  std::vector<sensor_msgs::msg::JointState> joints;
  std::vector<msg::BodyStepResult> body_out;
  std::vector<rosgraph_msgs::msg::Clock> clocks;
  double publisher_seconds{0};
  int publisher_code{-1};
  std::string publisher_log;
};

/// Starts readers of rt/icub/joints, rt/clock (default partition) and vl/body/output (the
/// recorded run's partition) on `domain` (udp_loopback), then the publisher with `args`, and
/// collects until it has ended and 0.5 s more.
Received ReadPublished(const std::string& rec, uint64_t run_id, int domain, const std::string& args,
                       const fs::path& log) {
  transport::TransportConfig tc;
  tc.domain_id = domain;
  tc.profiles_xml = SourceDir() / "configs/dds/vorloop_profiles.xml";
  tc.participant_profile = "udp_loopback";
  transport::Participant p(tc, "replay publish test reader");
  auto joints = p.MakeReader<sensor_msgs::msg::JointState>("rt/icub/joints", "vl_observer");
  auto clock = p.MakeReader<rosgraph_msgs::msg::Clock>("rt/clock", "vl_observer");
  auto body = p.MakeReader<msg::BodyStepResult>("vl/body/output", "vl_observer",
                                                transport::RunPartition(run_id));
  Received r;
  transport::ChildSpec spec;
  spec.executable = BinDir() / "orchestrator";
  std::istringstream words(args);
  spec.args = {"replay", rec, "--publish", "--domain", std::to_string(domain)};
  for (std::string w; words >> w;) spec.args.push_back(w);
  spec.stdout_file = log.string() + ".stdout";
  spec.stderr_file = log;
  const auto t0 = std::chrono::steady_clock::now();
  transport::ChildProcess pub(spec);
  std::optional<transport::ExitStatus> st;
  auto drain_until = std::chrono::steady_clock::time_point::max();
  const auto give_up = t0 + 60s;
  while (std::chrono::steady_clock::now() < std::min(drain_until, give_up)) {
    sensor_msgs::msg::JointState j;
    while (joints->Take(&j)) r.joints.push_back(j);
    msg::BodyStepResult b;
    while (body->Take(&b)) r.body_out.push_back(b);
    rosgraph_msgs::msg::Clock c;
    while (clock->Take(&c)) r.clocks.push_back(c);
    if (!st) {
      st = pub.WaitFor(std::chrono::milliseconds(2));
      if (st) {
        r.publisher_seconds =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        drain_until = std::chrono::steady_clock::now() + 500ms;
      }
    } else {
      std::this_thread::sleep_for(2ms);
    }
  }
  if (!st) st = pub.Stop(std::chrono::seconds(1));
  r.publisher_code = st->signaled ? -1 : st->code;
  r.publisher_log = ReadFile(log);
  return r;
}

TEST_F(ReplayRecording, PublishPlaysTheRecordingOntoDdsWithTheLiveTopicsTypesAndValues) {
  ASSERT_TRUE(run_->status.ok()) << run_->log;
  // What the recording holds, by window.
  std::map<uint64_t, sensor_msgs::msg::JointState> ros;
  std::map<uint64_t, msg::JointState> state;
  uint64_t run_id = 0;
  {
    const mcap::Reader r(rec());
    for (const mcap::Metadata& m : r.ReadMetadata())
      if (m.name == "provenance") run_id = std::stoull(m.entries.at("run_id"));
    for (const mcap::Message& m : r.Messages()) {
      if (m.channel->topic == "/icub/joints") {
        ASSERT_TRUE(tf::DecodeCdr(m.data, &ros[m.sequence]));
      } else if (m.channel->topic == "/body/output") {
        ASSERT_TRUE(tf::DecodeCdr(m.data, &state[m.sequence]));
      }
    }
  }
  ASSERT_EQ(ros.size(), 200u);
  ASSERT_NE(run_id, 0u);
  const int domain = 102 + static_cast<int>(::getpid() % 90);

  // Paced at 2x real time: 2 s of simulated time in about 1 s; a reader that is listening gets
  // every window (keep-last 100 and a reader that keeps up).
  const Received all = ReadPublished(rec().string(), run_id, domain, "--rate 2 --wait-ms 10000",
                                     *dir_ / "publish_all.log");
  ASSERT_EQ(all.publisher_code, 0) << all.publisher_log;
  EXPECT_GE(all.publisher_seconds, 0.95) << "not paced by log time";
  ASSERT_EQ(all.joints.size(), 200u) << all.publisher_log;
  for (std::size_t i = 0; i < all.joints.size(); ++i) {
    const auto& j = all.joints[i];
    const uint64_t t = uint64_t{static_cast<uint32_t>(j.header().stamp().sec())} * 1'000'000'000 +
                       j.header().stamp().nanosec();
    const uint64_t k = t / 10'000'000;
    ASSERT_EQ(k, i) << "out of order or missing";
    EXPECT_TRUE(j == ros.at(k)) << "window " << k;
  }
  ASSERT_EQ(all.body_out.size(), 200u);
  for (std::size_t i = 0; i < all.body_out.size(); ++i) {
    const msg::BodyStepResult& b = all.body_out[i];
    EXPECT_EQ(b.reply().window(), i);
    EXPECT_EQ(b.reply().run_id(), run_id);
    EXPECT_EQ(b.reply().status(), msg::STEP_OK);
    msg::JointState want = state.at(i);
    want.run_id(run_id);  // recorded as 0, published as the run's
    EXPECT_TRUE(b.output() == want) << "window " << i;
  }
  ASSERT_EQ(all.clocks.size(), 200u);
  EXPECT_EQ(all.clocks.back().clock().sec(), 2);
  EXPECT_EQ(all.clocks.back().clock().nanosec(), 0u);

  // --topic selects; --rate 0 is as fast as possible.
  const Received joints_only =
      ReadPublished(rec().string(), run_id, domain, "--rate 0 --wait-ms 10000 --topic /icub/*",
                    *dir_ / "publish_joints.log");
  ASSERT_EQ(joints_only.publisher_code, 0) << joints_only.publisher_log;
  EXPECT_GT(joints_only.joints.size(), 0u);
  EXPECT_EQ(joints_only.body_out.size(), 0u);
  EXPECT_EQ(joints_only.clocks.size(), 0u);
  EXPECT_LT(joints_only.publisher_seconds, all.publisher_seconds);

  // Only profiles that stay on this host.
  const Cli wan = RunCli("replay " + rec().string() + " --publish --profile default");
  EXPECT_EQ(wan.code, 2) << wan.out;
  EXPECT_NE(wan.out.find("stay on this host"), std::string::npos) << wan.out;
}

TEST_F(ReplayRecording, TopicFiltersSelectWhatIsCompared) {
  ASSERT_TRUE(run_->status.ok()) << run_->log;
  // The CF TF with another maximum rate, the body replayed: the brain's input differs from
  // window 2 on (test_recording.cpp); the body's topics are filtered by --topic.
  const fs::path cfg = WriteConfigWithAnotherCfRate(*dir_, "changed.yaml");
  const std::string base =
      rec().string() + " --as body --in-process --to 100 --config " + cfg.string();

  const ReplayResult brain = Replay(*dir_ / "filter_brain", base + " --topic /brain/input");
  EXPECT_EQ(brain.code, 3) << brain.log;
  EXPECT_EQ(brain.summary["replay"]["compared_messages"], 100);
  EXPECT_EQ(brain.summary["replay"]["first_mismatch"]["topic"], "/brain/input");
  EXPECT_EQ(brain.summary["replay"]["topics"], nlohmann::json::array({"/brain/input"}));

  const ReplayResult body = Replay(*dir_ / "filter_body", base + " --topic '/body/out*'");
  EXPECT_EQ(body.code, 0) << body.log;  // the body is the recorded one
  EXPECT_EQ(body.summary["replay"]["compared_messages"], 100);
  EXPECT_EQ(body.summary["replay_mismatches"], 0);

  const ReplayResult none = Replay(*dir_ / "filter_none", base + " --topic /nope");
  EXPECT_EQ(none.code, 2) << none.log;
  EXPECT_NE(none.log.find("selects none of the compared topics"), std::string::npos) << none.log;
}

// Issue 8: with the same binaries and seed, replaying the 60-trial r-VOR run as body, as brain
// and as tfs each gives 0 mismatches over all 60 trials. In-process throughout (the recordings
// of DDS and in-process runs are identical: test_recording.cpp), to keep it short; label "slow"
// (tests/e2e/CMakeLists.txt).
TEST(ReplayDeterminism, SixtyTrialsReplayAsBodyBrainAndTfsWithNoMismatches) {
  const fs::path dir = FreshDir("replay_60");
  const auto run = RunOrchestrator(SourceDir() / "configs/experiments/rvor.yaml", dir / "run",
                                   {"--in-process", "--no-control", "--quiet"});
  ASSERT_TRUE(run.status.ok()) << run.log;
  const std::string rec = (dir / "run" / "recording.mcap").string();
  for (const char* as : {"body", "brain", "tfs"}) {
    SCOPED_TRACE(as);
    const fs::path out = dir / (std::string("replay_") + as);
    const ReplayResult r = Replay(out, rec + " --as " + as + " --in-process", 480);
    ASSERT_EQ(r.code, 0) << r.log;
    EXPECT_EQ(r.summary["replay_mismatches"], 0);
    EXPECT_EQ(r.summary["replay"]["compared_messages"], 6000 * 4);
    EXPECT_EQ(r.summary["replay"]["per_trial"].size(), 60u);
    EXPECT_TRUE(ReadFile(out / "cycles.csv") == ReadFile(dir / "run" / "cycles.csv"));
  }
}

}  // namespace
}  // namespace vorloop::e2e
