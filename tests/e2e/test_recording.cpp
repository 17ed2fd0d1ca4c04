// End-to-end tests of the run recording (docs/recording.md): the real orchestrator over DDS and
// in-process writes DIR/recording.mcap; the two are identical but for wall-clock publish times;
// its values are those of cycles.csv; inspect/export/recover work on it and on a cut-off copy.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include "common/mcap/mcap.h"
#include "e2e_util.h"
#include "transfer_functions/host/cdr_codec.h"
#include "vorloop/vorloop_msgs.h"

namespace vorloop::e2e {
namespace {

struct Recorded {
  std::string topic;
  uint32_t sequence;
  uint64_t log_time, publish_time;
  std::vector<uint8_t> data;
};

std::vector<Recorded> ReadAll(const fs::path& rec) {
  const mcap::Reader r(rec);
  std::vector<Recorded> out;
  for (const mcap::Message& m : r.Messages())
    out.push_back({m.channel->topic, m.sequence, m.log_time, m.publish_time,
                   std::vector<uint8_t>(m.data.begin(), m.data.end())});
  return out;
}

/// cycles.csv as column name -> values (one per window).
std::map<std::string, std::vector<double>> ReadCycles(const fs::path& csv) {
  std::ifstream in(csv);
  std::string line;
  std::getline(in, line);
  std::vector<std::string> names;
  std::stringstream h(line);
  for (std::string c; std::getline(h, c, ',');) names.push_back(c);
  std::map<std::string, std::vector<double>> cols;
  while (std::getline(in, line)) {
    std::stringstream s(line);
    std::size_t i = 0;
    for (std::string c; std::getline(s, c, ',') && i < names.size(); ++i)
      cols[names[i]].push_back(std::strtod(c.c_str(), nullptr));  // stod refuses subnormals
  }
  return cols;
}

/// `orchestrator <args>` with stdout into `out`; returns the exit code.
int Tool(const std::vector<std::string>& args, const fs::path& out) {
  transport::ChildSpec spec;
  spec.executable = BinDir() / "orchestrator";
  spec.args = args;
  spec.stdout_file = out;
  spec.stderr_file = out.string() + ".err";
  transport::ChildProcess p(spec);
  auto st = p.WaitFor(std::chrono::seconds(60));
  if (!st) st = p.Stop(std::chrono::seconds(1));
  return st->signaled ? -1 : st->code;
}

class Recording : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new fs::path(FreshDir("recording"));
    const fs::path cfg = SourceDir() / "configs/experiments/rvor.yaml";
    const uint64_t t0 = static_cast<uint64_t>(std::chrono::system_clock::now().time_since_epoch() /
                                              std::chrono::nanoseconds(1));
    dds_ = new OrchestratorRun(RunOrchestrator(cfg, *dir_ / "dds", {"--trials", "3"}));
    inproc_ = new OrchestratorRun(
        RunOrchestrator(cfg, *dir_ / "inproc", {"--trials", "3", "--in-process"}));
    t_end_ = static_cast<uint64_t>(std::chrono::system_clock::now().time_since_epoch() /
                                   std::chrono::nanoseconds(1));
    t_start_ = t0;
  }
  static void TearDownTestSuite() {
    delete dds_;
    delete inproc_;
    delete dir_;
  }
  static fs::path* dir_;
  static OrchestratorRun *dds_, *inproc_;
  static uint64_t t_start_, t_end_;
};
fs::path* Recording::dir_ = nullptr;
OrchestratorRun* Recording::dds_ = nullptr;
OrchestratorRun* Recording::inproc_ = nullptr;
uint64_t Recording::t_start_ = 0;
uint64_t Recording::t_end_ = 0;

TEST_F(Recording, DdsAndInProcessRecordingsAreIdenticalButForPublishTimes) {
  ASSERT_TRUE(dds_->status.ok()) << dds_->log;
  ASSERT_TRUE(inproc_->status.ok()) << inproc_->log;
  const auto a = ReadAll(dds_->out / "recording.mcap");
  const auto b = ReadAll(inproc_->out / "recording.mcap");
  // 300 windows x (2 inputs + 2 outputs + /icub/joints) + the run_end event.
  ASSERT_EQ(a.size(), 300u * 5 + 1);
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    SCOPED_TRACE("message " + std::to_string(i) + " " + a[i].topic);
    EXPECT_EQ(a[i].topic, b[i].topic);
    EXPECT_EQ(a[i].sequence, b[i].sequence);
    EXPECT_EQ(a[i].log_time, b[i].log_time);
    EXPECT_EQ(a[i].log_time, uint64_t{a[i].sequence} * 10'000'000);
    ASSERT_EQ(a[i].data, b[i].data);
    EXPECT_GE(a[i].publish_time, t_start_);
    EXPECT_LE(a[i].publish_time, t_end_);
  }
  const mcap::Reader ra(dds_->out / "recording.mcap"), rb(inproc_->out / "recording.mcap");
  EXPECT_TRUE(ra.Verify().empty());
  ASSERT_EQ(ra.schemas().size(), rb.schemas().size());
  for (const auto& [id, s] : ra.schemas()) {
    EXPECT_EQ(s.name, rb.schemas().at(id).name);
    EXPECT_EQ(s.data, rb.schemas().at(id).data);
  }
}

TEST_F(Recording, ValuesAreThoseOfCyclesCsvAndProvenanceIsComplete) {
  ASSERT_TRUE(dds_->status.ok()) << dds_->log;
  const auto cycles = ReadCycles(dds_->out / "cycles.csv");
  ASSERT_EQ(cycles.at("p_h").size(), 300u);
  const mcap::Reader r(dds_->out / "recording.mcap");
  int checked_body = 0, checked_brain = 0;
  for (const mcap::Message& m : r.Messages()) {
    if (m.channel->topic == "/body/output") {
      msg::JointState s;
      ASSERT_TRUE(tf::DecodeCdr(m.data, &s));
      EXPECT_EQ(s.window(), m.sequence);
      EXPECT_EQ(s.run_id(), 0u);  // normalised (docs/recording.md)
      for (const auto& q : s.joints())
        if (q.joint() == "neck_yaw") {
          EXPECT_EQ(q.position(), cycles.at("p_h")[s.window()]) << s.window();
          EXPECT_EQ(q.velocity(), cycles.at("v_h")[s.window()]) << s.window();
          ++checked_body;
        }
    } else if (m.channel->topic == "/brain/output") {
      msg::BrainOutput o;
      ASSERT_TRUE(tf::DecodeCdr(m.data, &o));
      for (std::size_t i = 0; i < o.readout_names().size(); ++i)
        if (o.readout_names()[i] == "r_ag") {
          EXPECT_EQ(o.readout_values()[i], cycles.at("r_ag")[o.window()]) << o.window();
          ++checked_brain;
        }
    }
  }
  EXPECT_EQ(checked_body, 300);
  EXPECT_EQ(checked_brain, 300);

  std::map<std::string, std::string> prov;
  for (const mcap::Metadata& md : r.ReadMetadata())
    if (md.name == "provenance") prov = md.entries;
  EXPECT_EQ(prov.at("seed"), "1");
  EXPECT_EQ(prov.at("trials"), "3");
  EXPECT_NE(prov.at("command_line").find("--trials 3"), std::string::npos);
  EXPECT_EQ(prov.at("plugin.eye_twist.sha256").size(), 64u);
  EXPECT_EQ(prov.at("software_version").rfind("vorloop ", 0), 0u);
  std::set<std::string> names;
  for (const mcap::AttachmentInfo& a : r.attachments()) names.insert(a.name);
  EXPECT_TRUE(names.count("experiment_config.yaml"));
  EXPECT_TRUE(names.count("participants/brain/cerebellum.yaml"));
  EXPECT_TRUE(names.count("participants/body/icub_vor_head.urdf"));
  for (const mcap::AttachmentInfo& a : r.attachments())
    if (a.name == "experiment_config.yaml") {
      const mcap::Attachment att = r.ReadAttachment(a);
      EXPECT_EQ(std::string(att.data.begin(), att.data.end()),
                ReadFile(SourceDir() / "configs/experiments/rvor.yaml"));
    }
}

TEST_F(Recording, InspectAndExportReportTheChannels) {
  ASSERT_TRUE(dds_->status.ok()) << dds_->log;
  const fs::path rec = dds_->out / "recording.mcap";
  const fs::path js = *dir_ / "inspect.json";
  ASSERT_EQ(Tool({"inspect", rec.string(), "--json"}, js), 0) << ReadFile(js.string() + ".err");
  const auto j = ReadJson(js);
  EXPECT_EQ(j["message_count"], 1501);
  EXPECT_EQ(j["end_time_ns"], 3'000'000'000ull);
  EXPECT_FALSE(j["truncated"].get<bool>());
  EXPECT_GT(j["chunks"]["ratio"].get<double>(), 2.0);
  EXPECT_EQ(j["chunks"]["compression"]["zstd"], j["chunks"]["count"]);
  std::map<std::string, std::string> types;
  for (const auto& c : j["channels"]) {
    types[c["topic"]] = c.value("type", "");
    if (c["topic"] != "/vorloop/events") {
      EXPECT_EQ(c["messages"], 300) << c.dump();
    }
  }
  EXPECT_EQ(types["/body/output"], "vorloop::msg::JointState");
  EXPECT_EQ(types["/brain/input"], "vorloop::msg::BrainInput");
  EXPECT_EQ(types["/icub/joints"], "sensor_msgs::msg::JointState");
  EXPECT_EQ(j["metadata"]["provenance"]["experiment"], "rvor");

  const fs::path csv = *dir_ / "body_output.csv";
  ASSERT_EQ(Tool({"export", rec.string(), "--topic", "/body/output", "--csv"}, csv), 0)
      << ReadFile(csv.string() + ".err");
  const auto exported = ReadCycles(csv);  // same CSV shape: header + one row per window
  const auto cycles = ReadCycles(dds_->out / "cycles.csv");
  ASSERT_EQ(exported.at("neck_yaw.position").size(), 300u);
  EXPECT_EQ(exported.at("neck_yaw.position"), cycles.at("p_h"));
  EXPECT_EQ(Tool({"export", rec.string(), "--topic", "/nope"}, *dir_ / "nope.csv"), 2);
  EXPECT_NE(ReadFile(*dir_ / "nope.csv.err").find("no channel with topic '/nope'"),
            std::string::npos);
}

TEST_F(Recording, ACutOffRecordingIsReadAndRecovered) {
  ASSERT_TRUE(dds_->status.ok()) << dds_->log;
  const std::string full = ReadFile(dds_->out / "recording.mcap");
  const fs::path cut = *dir_ / "cut.mcap";
  std::ofstream(cut, std::ios::binary) << full.substr(0, full.size() * 2 / 3);
  const fs::path js = *dir_ / "cut.json";
  ASSERT_EQ(Tool({"inspect", cut.string(), "--json"}, js), 0) << ReadFile(js.string() + ".err");
  const auto j = ReadJson(js);
  EXPECT_TRUE(j["truncated"].get<bool>());
  const uint64_t n = j["message_count"];
  EXPECT_GT(n, 0u);
  EXPECT_LT(n, 1501u);
  const fs::path fixed = *dir_ / "fixed.mcap";
  ASSERT_EQ(Tool({"recover", cut.string(), "--out", fixed.string()}, *dir_ / "recover.log"), 0);
  const mcap::Reader r(fixed);
  EXPECT_FALSE(r.truncated());
  EXPECT_TRUE(r.Verify().empty());
  EXPECT_EQ(r.statistics()->message_count, n);
  // Garbage is refused with the file's name, not a crash.
  const fs::path junk = *dir_ / "junk.mcap";
  std::ofstream(junk) << "not an mcap file at all";
  EXPECT_EQ(Tool({"inspect", junk.string()}, *dir_ / "junk.out"), 1);
  EXPECT_NE(ReadFile(*dir_ / "junk.out.err").find(junk.string()), std::string::npos);
}

/// `orchestrator replay <args>`; returns the exit code and the replay's summary.json.
std::pair<int, nlohmann::json> Replay(const fs::path& out, std::vector<std::string> args) {
  args.insert(args.begin(), "replay");
  args.insert(args.end(), {"--out", out.string(), "--quiet"});
  const int rc = Tool(args, out.string() + ".stdout");
  nlohmann::json s;
  if (fs::exists(out / "summary.json")) s = ReadJson(out / "summary.json");
  return {rc, s};
}

TEST_F(Recording, ReplayAsBodyBrainAndTfsGivesNoMismatches) {
  ASSERT_TRUE(dds_->status.ok()) << dds_->log;
  const std::string rec = (dds_->out / "recording.mcap").string();
  for (const char* as : {"body", "brain", "tfs"}) {
    SCOPED_TRACE(as);
    const fs::path out = *dir_ / (std::string("replay_") + as);
    // The live side over DDS for body, in-process for the others (both launchers are covered).
    std::vector<std::string> args = {rec, "--as", as};
    if (std::string(as) != "body") args.push_back("--in-process");
    const auto [rc, s] = Replay(out, args);
    ASSERT_EQ(rc, 0) << ReadFile(out.string() + ".stdout.err");
    EXPECT_EQ(s["status"], "completed");
    EXPECT_EQ(s["replay_mismatches"], 0);
    EXPECT_EQ(s["replay"]["compared_messages"], 300 * 4);
    EXPECT_TRUE(s["replay"]["first_mismatch"].is_null());
    // The live run's results are the recorded run's (not printed: the file is large).
    EXPECT_TRUE(ReadFile(out / "cycles.csv") == ReadFile(dds_->out / "cycles.csv"));
  }
}

TEST_F(Recording, ReplayWithAChangedConfigReportsWhereAndHowMuchOutputsDiffer) {
  ASSERT_TRUE(dds_->status.ok()) << dds_->log;
  // The CF TF with another maximum rate: the body is the recorded one, the brain and the TFs are
  // live; the first difference is a CF rate sent to the brain, then the brain's outputs differ.
  const fs::path cfg = WriteConfigWithAnotherCfRate(*dir_, "changed.yaml");
  const fs::path out = *dir_ / "replay_changed";
  const auto [rc, s] = Replay(out, {(dds_->out / "recording.mcap").string(), "--as", "body",
                                    "--in-process", "--config", cfg.string(), "--to", "200"});
  ASSERT_EQ(rc, 3) << ReadFile(out.string() + ".stdout.err");
  EXPECT_GT(s["replay_mismatches"].get<int>(), 0);
  const auto& first = s["replay"]["first_mismatch"];
  EXPECT_EQ(first["topic"], "/brain/input") << first.dump();
  EXPECT_NE(first["field"].get<std::string>().find("devices[cf].rates_hz["), std::string::npos)
      << first.dump();
  EXPECT_EQ(s["replay"]["compared_windows"][1], 200);
  const auto& per = s["replay"]["per_trial"];
  ASSERT_EQ(per.size(), 2u);
  double mae = 0;
  for (const auto& t : per) mae += t["mae"].value("/brain/output", 0.0);
  EXPECT_GT(mae, 0.0) << per.dump();
}

TEST(RecordingOptions, NoRecordWritesNoFileAndAnOccupiedRecordingPathIsRefused) {
  const fs::path dir = FreshDir("recording_options");
  const fs::path cfg = SourceDir() / "configs/experiments/rvor.yaml";
  const auto off =
      RunOrchestrator(cfg, dir / "off", {"--trials", "1", "--in-process", "--no-record"});
  ASSERT_TRUE(off.status.ok()) << off.log;
  EXPECT_FALSE(fs::exists(off.out / "recording.mcap"));
  EXPECT_FALSE(ReadJson(off.out / "summary.json").contains("recording"));
  // Something is in the way of recording.mcap: the directory is not empty, so the run is refused
  // before it starts (without --force) and nothing in it is touched. Write errors of the recorder
  // itself (a full disk) are tested by tests/faults/full_disk.sh.
  fs::create_directories(dir / "blocked" / "recording.mcap");
  const auto blocked = RunOrchestrator(cfg, dir / "blocked", {"--trials", "1", "--in-process"});
  EXPECT_FALSE(blocked.status.ok());
  EXPECT_NE(blocked.log.find("blocked"), std::string::npos) << blocked.log;
  EXPECT_NE(blocked.log.find("--force"), std::string::npos) << blocked.log;
  EXPECT_TRUE(fs::is_directory(dir / "blocked" / "recording.mcap"));
  EXPECT_FALSE(fs::exists(dir / "blocked" / "summary.json"));
}

}  // namespace
}  // namespace vorloop::e2e
