// The experiment config's participants: section (defaults, launcher and link, refusals) and the
// messages that replace the old brain:/body: sections and transport.mode.
#include <gtest/gtest.h>

#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "common/config.h"
#include "orchestrator/experiment_config.h"
#include "tests/orchestrator/temp_dir.h"

namespace vorloop::orchestrator {
namespace {

using testing::TempDir;
using testing::WriteFile;

constexpr const char* kExperiment = R"(experiment:
  name: t
  kind: rvor
  seed: 3
  trials: 2
  windows_per_trial: 10
)";

constexpr const char* kPlugins = R"(transfer_functions:
  - plugin: head_twist
)";

/// A config directory with the files participants may name.
struct ConfigDir {
  TempDir dir;
  ConfigDir() {
    WriteFile(dir / "brain.yaml", "{}\n");
    WriteFile(dir / "body.yaml", "{}\n");
    WriteFile(dir / "head.urdf", "<robot/>\n");
  }
  ExperimentConfig Load(const std::string& participants, const std::string& rest = kPlugins) {
    const auto file = dir / "exp.yaml";
    WriteFile(file, std::string(kExperiment) + participants + rest);
    return LoadExperimentConfig(file, dir / "plugins");
  }
  /// The ConfigError's message ("" if the config loaded).
  std::string Refusal(const std::string& participants, const std::string& rest = kPlugins) {
    try {
      Load(participants, rest);
    } catch (const ConfigError& e) {
      return e.what();
    }
    return "";
  }
};

#define EXPECT_HAS(text, part)                               \
  EXPECT_NE(std::string(text).find(part), std::string::npos) \
      << "missing '" << (part) << "' in: " << (text)

TEST(ExperimentConfig, ParticipantsDefaultToALocalLauncherAndADdsLink) {
  ConfigDir d;
  const ExperimentConfig c = d.Load(R"(participants:
  - {name: brain, role: brain, config: brain.yaml}
  - {name: body, role: body, config: body.yaml, urdf: head.urdf}
)");
  ASSERT_EQ(c.participants.size(), 2u);
  const ParticipantSpec& brain = c.participants[0];
  EXPECT_EQ(brain.name, "brain");
  EXPECT_EQ(brain.role, "brain");
  EXPECT_EQ(brain.launcher, "local");
  EXPECT_EQ(brain.link, "dds");
  EXPECT_EQ(brain.config, std::filesystem::weakly_canonical(d.dir / "brain.yaml"));
  EXPECT_TRUE(brain.urdf.empty());
  EXPECT_HAS(brain.where, "exp.yaml:");
  const ParticipantSpec& body = c.participants[1];
  EXPECT_EQ(body.role, "body");
  EXPECT_EQ(body.link, "dds");
  EXPECT_EQ(body.urdf, std::filesystem::weakly_canonical(d.dir / "head.urdf"));
  EXPECT_EQ(c.Find("body"), &c.participants[1]);
  EXPECT_EQ(c.Find("eyes"), nullptr);
  EXPECT_EQ(c.seed, 3u);
  EXPECT_EQ(c.total_windows(), 20);
  ASSERT_EQ(c.plugins.size(), 1u);
  EXPECT_EQ(c.plugins[0].library, d.dir / "plugins" / "libvl_tf_head_twist.so");
}

TEST(ExperimentConfig, AnInProcessLauncherGetsAnInProcessLink) {
  ConfigDir d;
  const ExperimentConfig c = d.Load(R"(participants:
  - {name: cortex, role: brain, config: brain.yaml, launcher: in-process}
  - {name: body, role: body, config: body.yaml, launcher: local, link: dds}
)");
  EXPECT_EQ(c.participants[0].name, "cortex");
  EXPECT_EQ(c.participants[0].launcher, "in-process");
  EXPECT_EQ(c.participants[0].link, "in-process");
  EXPECT_EQ(c.participants[1].launcher, "local");
  EXPECT_EQ(c.participants[1].link, "dds");
}

TEST(ExperimentConfig, RefusesALauncherWithTheOtherKindOfLink) {
  ConfigDir d;
  const std::string m = d.Refusal(R"(participants:
  - {name: brain, role: brain, config: brain.yaml, launcher: in-process, link: dds}
)");
  EXPECT_HAS(m, "participant 'brain'");
  EXPECT_HAS(m, "launcher 'in-process' with link 'dds'");
}

TEST(ExperimentConfig, RefusesDuplicateNames) {
  ConfigDir d;
  const std::string m = d.Refusal(R"(participants:
  - {name: brain, role: brain, config: brain.yaml, link: dds}
  - {name: brain, role: body, config: body.yaml, link: dds}
)");
  EXPECT_HAS(m, "participant 'brain' is listed twice");
  EXPECT_HAS(m, "exp.yaml");
}

TEST(ExperimentConfig, RefusesAnUnknownRoleListingTheKnownOnes) {
  ConfigDir d;
  const std::string m = d.Refusal(R"(participants:
  - {name: spleen, role: spleen, config: body.yaml}
)");
  EXPECT_HAS(m, "role");
  EXPECT_HAS(m, "'spleen'");
  EXPECT_HAS(m, "brain, body");
}

TEST(ExperimentConfig, RefusesAMissingRoleAndBadNamesAndAUrdfOnABrain) {
  ConfigDir d;
  EXPECT_HAS(d.Refusal("participants:\n  - {name: b, config: brain.yaml}\n"), "role");
  EXPECT_HAS(d.Refusal("participants:\n  - {name: a/b, role: brain, config: brain.yaml}\n"),
             "not a valid participant name");
  EXPECT_HAS(d.Refusal("participants:\n  - {name: b, role: brain, config: nothere.yaml}\n"),
             "nothere.yaml");
  EXPECT_HAS(
      d.Refusal("participants:\n  - {name: b, role: brain, config: brain.yaml, urdf: head.urdf}\n"),
      "only a body participant has a URDF");
  EXPECT_HAS(d.Refusal("participants:\n  - {name: b, role: brain, config: brain.yaml, "
                       "launcher: remote}\n"),
             "launcher");
  EXPECT_HAS(d.Refusal("participants: []\n"), "at least one participant");
}

TEST(ExperimentConfig, AttachAndSshParticipantsWithHostAndSshSettings) {
  ConfigDir d;
  WriteFile(d.dir / "id_test", "key\n");
  const ExperimentConfig c = d.Load(
      "participants:\n"
      "  - {name: brain, role: brain, config: brain.yaml, launcher: attach, host: h1}\n"
      "  - name: body\n"
      "    role: body\n"
      "    config: body.yaml\n"
      "    launcher: ssh\n"
      "    host: robot.lan\n"
      "    ssh: {user: vl, port: 2222, identity_file: id_test, bin_dir: /opt/vl/bin,\n"
      "          profiles_xml: /opt/vl/lan.xml, participant_profile: udp_lan}\n");
  ASSERT_EQ(c.participants.size(), 2u);
  EXPECT_EQ(c.participants[0].launcher, "attach");
  EXPECT_EQ(c.participants[0].link, "dds");
  EXPECT_EQ(c.participants[0].host, "h1");
  const SshSpec& s = c.participants[1].ssh;
  EXPECT_EQ(c.participants[1].host, "robot.lan");
  EXPECT_EQ(s.user, "vl");
  EXPECT_EQ(s.port, 2222);
  EXPECT_EQ(s.identity_file, std::filesystem::weakly_canonical(d.dir / "id_test"));
  EXPECT_TRUE(s.known_hosts.empty());
  EXPECT_EQ(s.bin_dir, "/opt/vl/bin");  // a path on the remote host: as written
  EXPECT_EQ(s.profiles_xml, "/opt/vl/lan.xml");
  EXPECT_EQ(s.participant_profile, "udp_lan");
  EXPECT_HAS(s.where, "exp.yaml:");

  EXPECT_HAS(d.Refusal("participants:\n  - {name: b, role: body, config: body.yaml, "
                       "launcher: ssh}\n"),
             "launcher ssh needs the ssh destination");
  EXPECT_HAS(d.Refusal("participants:\n  - {name: b, role: body, config: body.yaml, "
                       "host: h1}\n"),
             "only a participant with launcher attach or ssh has a host");
  EXPECT_HAS(d.Refusal("participants:\n  - {name: b, role: body, config: body.yaml, "
                       "launcher: attach, ssh: {user: x}}\n"),
             "only a participant with launcher ssh has ssh settings");
  const std::string m = d.Refusal(
      "participants:\n  - {name: b, role: body, config: body.yaml, launcher: ssh, host: h,\n"
      "      ssh: {port: 70000}}\n");
  EXPECT_HAS(m, "exp.yaml:");
  EXPECT_HAS(m, "ssh.port");
  EXPECT_HAS(d.Refusal("participants:\n  - {name: b, role: body, config: body.yaml, "
                       "launcher: ssh, host: h, ssh: {identity_file: nokey}}\n"),
             "nokey");
  EXPECT_HAS(d.Refusal("participants:\n  - {name: b, role: body, config: body.yaml, "
                       "launcher: ssh, host: h, ssh: {usr: x}}\n"),
             "usr");
}

TEST(ExperimentConfig, RefusesTheOldBrainAndBodySectionsSayingWhatReplacesThem) {
  ConfigDir d;
  for (const char* old : {"brain", "body"}) {
    const std::string m = d.Refusal(std::string(old) + ":\n  config: brain.yaml\n" +
                                    "participants:\n  - {name: b, role: brain, config: "
                                    "brain.yaml}\n");
    EXPECT_HAS(m, std::string("'") + old + "'");
    EXPECT_HAS(m, "participants:");
    EXPECT_HAS(m, "configs/experiments/rvor.yaml");
  }
}

TEST(ExperimentConfig, RefusesTransportModeSayingWhatReplacesIt) {
  ConfigDir d;
  const std::string m = d.Refusal(
      "participants:\n  - {name: b, role: brain, config: brain.yaml, link: dds}\n"
      "transport:\n  mode: in_process\n");
  EXPECT_HAS(m, "mode");
  EXPECT_HAS(m, "launcher: in-process");
  EXPECT_HAS(m, "--in-process");
}

TEST(ExperimentConfig, ReadsBindAndRefusesABindToAnUnknownParticipant) {
  ConfigDir d;
  const std::string participants = R"(participants:
  - {name: left, role: body, config: body.yaml, link: dds}
  - {name: right, role: body, config: body.yaml, link: dds}
)";
  const ExperimentConfig c = d.Load(participants, R"(transfer_functions:
  - plugin: head_twist
    bind: {joint_state: left, commands: right}
)");
  ASSERT_EQ(c.plugins.size(), 1u);
  EXPECT_EQ(c.plugins[0].bind,
            (std::map<std::string, std::string>{{"commands", "right"}, {"joint_state", "left"}}));

  const std::string m = d.Refusal(participants, R"(transfer_functions:
  - plugin: head_twist
    bind: {joint_state: middle}
)");
  EXPECT_HAS(m, "plugin 'head_twist'");
  EXPECT_HAS(m, "bind.joint_state");
  EXPECT_HAS(m, "participant 'middle', which is not listed");
}

// issue 11, defect 8: a second entry of one plugin was accepted silently.
TEST(ExperimentConfig, RefusesAPluginListedTwice) {
  ConfigDir d;
  const std::string m = d.Refusal(R"(participants:
  - {name: body, role: body, config: body.yaml, link: dds}
)",
                                  R"(transfer_functions:
  - plugin: head_twist
  - plugin: head_twist
)");
  EXPECT_HAS(m, "exp.yaml:");
  EXPECT_HAS(m, "plugin 'head_twist' is listed twice (first at ");
}

TEST(ExperimentConfig, ReadsThePlacementOfTheOrchestratorAndOfLocalParticipants) {
  ConfigDir d;
  const std::string participants = R"(participants:
  - {name: brain, role: brain, config: brain.yaml}
  - {name: body, role: body, config: body.yaml}
)";
  const ExperimentConfig none = d.Load(participants);
  EXPECT_TRUE(none.orchestrator_cpus.empty());
  EXPECT_TRUE(none.participants[0].cpus.empty());
  const ExperimentConfig c = d.Load(participants, std::string(kPlugins) + R"(placement:
  orchestrator: 0
  brain: "1,3-4"
)");
  EXPECT_EQ(c.orchestrator_cpus, (std::vector<int>{0}));
  EXPECT_EQ(c.participants[0].cpus, (std::vector<int>{1, 3, 4}));
  EXPECT_TRUE(c.participants[1].cpus.empty());
}

TEST(ExperimentConfig, RefusesAPlacementOfAnUnknownOrRemoteParticipantOrABadCpuList) {
  ConfigDir d;
  const std::string participants = R"(participants:
  - {name: brain, role: brain, config: brain.yaml}
  - {name: body, role: body, config: body.yaml, launcher: in-process}
)";
  std::string m = d.Refusal(participants, std::string(kPlugins) + "placement: {cerebellum: 1}\n");
  EXPECT_HAS(m, "exp.yaml:");
  EXPECT_HAS(m, "cerebellum");
  EXPECT_HAS(m, "names no participant");
  m = d.Refusal(participants, std::string(kPlugins) + "placement: {body: 0}\n");
  EXPECT_HAS(m, "launcher in-process");
  m = d.Refusal(participants, std::string(kPlugins) + "placement: {brain: \"2-1\"}\n");
  EXPECT_HAS(m, "'2-1' is not a CPU list");
  m = d.Refusal(participants, std::string(kPlugins) + "placement: {brain: \"one\"}\n");
  EXPECT_HAS(m, "placement.brain");
}

TEST(ExperimentConfig, TheRepositorysExperimentsLoad) {
  const std::filesystem::path dir = std::filesystem::path(VL_SOURCE_DIR) / "configs/experiments";
  const ExperimentConfig rvor = LoadExperimentConfig(dir / "rvor.yaml", "/plugins");
  EXPECT_EQ(rvor.kind, "rvor");
  ASSERT_EQ(rvor.participants.size(), 2u);
  for (const ParticipantSpec& p : rvor.participants) {
    EXPECT_EQ(p.launcher, "local") << p.name;
    EXPECT_EQ(p.link, "dds") << p.name;
  }
  EXPECT_EQ(rvor.plugins.size(), 4u);

  const ExperimentConfig tracking = LoadExperimentConfig(dir / "sine_tracking.yaml", "/plugins");
  EXPECT_EQ(tracking.kind, "tracking");
  ASSERT_EQ(tracking.participants.size(), 1u);
  EXPECT_EQ(tracking.participants[0].role, "body");
  EXPECT_EQ(tracking.tracking_joint, "neck_yaw");
  EXPECT_FALSE(tracking.draw_figures);
}

}  // namespace
}  // namespace vorloop::orchestrator
