#include <gtest/gtest.h>

#include "common/server_args.h"

namespace {

TEST(ServerArgs, RoundTripsThroughTheCommandLine) {
  vorloop::ServerArgs a;
  a.name = "brain";
  a.run_id = 42;
  a.domain_id = 17;
  a.profiles_xml = "/x/profiles.xml";
  a.participant_profile = "udp_loopback";
  a.config = "/x/brain.yaml";
  a.seed = 3;
  a.out_dir = "/tmp/out";
  vorloop::ServerArgs b;
  ASSERT_EQ(vorloop::ParseServerArgs(a.ToArgs(), &b), "");
  EXPECT_EQ(b.name, "brain");
  EXPECT_EQ(b.run_id, 42u);
  EXPECT_EQ(b.domain_id, 17);
  EXPECT_EQ(b.participant_profile, "udp_loopback");
  EXPECT_EQ(b.config, "/x/brain.yaml");
  ASSERT_TRUE(b.seed.has_value());
  EXPECT_EQ(*b.seed, 3u);
  EXPECT_EQ(b.out_dir, "/tmp/out");
  EXPECT_TRUE(b.urdf.empty());
}

TEST(ServerArgs, BadValuesAreNamed) {
  vorloop::ServerArgs b;
  EXPECT_EQ(vorloop::ParseServerArgs({"--serve", "--domain", "400"}, &b),
            "--domain '400' is not an integer in [0, 232]");
  EXPECT_EQ(vorloop::ParseServerArgs({"--serve", "--bogus", "1"}, &b),
            "unknown flag '--bogus' in serve mode");
  EXPECT_EQ(vorloop::ParseServerArgs({"--serve", "--name"}, &b), "flag --name needs a value");
  EXPECT_EQ(vorloop::ParseServerArgs({"--serve", "--name", "x", "--profiles", "p"}, &b),
            "--config is required in serve mode");
}

TEST(ServerArgs, AttachModeRoundTripsAndRefusesWhatTheJoinSends) {
  vorloop::ServerArgs a;
  a.attach = true;
  a.once = true;
  a.name = "body";
  a.domain_id = 9;
  a.profiles_xml = "/x/p.xml";
  a.participant_profile = "udp_ns";
  a.idle_timeout_s = 30;
  vorloop::ServerArgs b;
  ASSERT_EQ(vorloop::ParseServerArgs(a.ToArgs(), &b), "");
  EXPECT_TRUE(b.attach);
  EXPECT_TRUE(b.once);
  EXPECT_EQ(b.name, "body");
  EXPECT_EQ(b.domain_id, 9);
  EXPECT_EQ(b.participant_profile, "udp_ns");
  EXPECT_EQ(b.idle_timeout_s, 30);
  EXPECT_TRUE(b.config.empty());
  // Without --idle-timeout-s an attached server waits in its lobby for ever (0).
  ASSERT_EQ(
      vorloop::ParseServerArgs({"--serve", "--attach", "--name", "b", "--profiles", "p.xml"}, &b),
      "");
  EXPECT_EQ(b.idle_timeout_s, 0);
  EXPECT_FALSE(b.once);
  EXPECT_EQ(
      vorloop::ParseServerArgs(
          {"--serve", "--attach", "--name", "b", "--profiles", "p", "--config", "c.yaml"}, &b),
      "--config is not allowed with --attach (the orchestrator sends it in the join "
      "handshake)");
  EXPECT_EQ(vorloop::ParseServerArgs(
                {"--serve", "--attach", "--name", "b", "--profiles", "p", "--run-id", "3"}, &b),
            "--run-id is not allowed with --attach (the orchestrator sends it in the join "
            "handshake)");
  EXPECT_EQ(vorloop::ParseServerArgs(
                {"--serve", "--name", "b", "--profiles", "p", "--config", "c.yaml", "--once"}, &b),
            "--once needs --attach");
}

}  // namespace
