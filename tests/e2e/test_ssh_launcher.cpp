// The ssh launcher (orchestrator/ssh_launcher.h) against a real OpenSSH server: sshd runs in
// namespace h1 of a NetnsHosts with keys made by the test, the launcher's ssh client in h2 (the
// "orchestrator host"); the remote programs are real (brain_server --help, a shell, a
// transport_test_peer DDS server). Needs root, `ip netns` and Debian's openssh-server; skips with
// a message otherwise.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "orchestrator/ssh_launcher.h"
#include "tests/common/netns_hosts.h"
#include "tests/common/sshd_host.h"

namespace fs = std::filesystem;
namespace vo = vorloop::orchestrator;
namespace vt = vorloop::transport;
using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;
using vorloop::testing::InNetns;
using vorloop::testing::NetnsHosts;
using vorloop::testing::ProcessesWith;
using vorloop::testing::ReadWholeFile;
using vorloop::testing::SshdInHost;

namespace {

// Waits until no process has `marker` in its command line; false after `timeout`.
bool GoneWithin(const std::string& marker, std::chrono::nanoseconds timeout) {
  const auto deadline = Clock::now() + timeout;
  while (!ProcessesWith(marker).empty()) {
    if (Clock::now() > deadline) return false;
    std::this_thread::sleep_for(50ms);
  }
  return true;
}

class SshLauncherTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const std::string missing = vorloop::testing::SshToolsMissing();
    if (!missing.empty()) GTEST_SKIP() << "ssh launcher tests skipped: " << missing;
    dir_ = fs::temp_directory_path() / ("vl_ssh_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    const std::string why = net_.Create(dir_, 2);
    if (!why.empty()) GTEST_SKIP() << "ssh launcher tests skipped: " << why;
    const std::string err = sshd_.Start(net_, 0, dir_ / "sshd");
    ASSERT_EQ(err, "");
  }

  void TearDown() override {
    sshd_.Stop();
    const std::string err = net_.Destroy();
    if (!err.empty()) ADD_FAILURE() << err;
    if (HasFailure() && fs::exists(dir_)) {
      for (const auto& e : fs::recursive_directory_iterator(dir_)) {
        if (e.path().extension() == ".log") {
          std::cout << "---- " << e.path().string() << ":\n" << ReadWholeFile(e.path());
        }
      }
    }
    fs::remove_all(dir_);
  }

  vo::SshLaunchSpec Spec(std::vector<std::string> argv, const std::string& log) {
    vo::SshLaunchSpec s;
    s.target.host = sshd_.address();
    s.target.port = sshd_.port();
    s.target.user = "root";
    s.target.identity_file = sshd_.identity_file();
    s.target.known_hosts = sshd_.known_hosts();
    s.remote_argv = std::move(argv);
    s.log_file = dir_ / log;
    s.stop_grace = 2000ms;
    return s;
  }

  // Starts the launcher with its ssh client in host h2's namespace.
  std::unique_ptr<vo::SshLauncher> Launch(const vo::SshLaunchSpec& spec) {
    InNetns in(net_.ns(1));
    EXPECT_TRUE(in.ok()) << "setns into " << net_.ns(1) << " failed";
    return std::make_unique<vo::SshLauncher>(spec);
  }

  // transport_test_peer serving a brain named `marker` on host h1 (a real DDS server that waits
  // for an orchestrator far longer than the test runs).
  std::vector<std::string> RemotePeer(const std::string& marker) {
    const fs::path profiles = net_.WriteUdpProfiles(0, VL_DDS_PROFILES_XML);
    return {VL_TEST_PEER,
            "--mode",
            "serve",
            "--role",
            "brain",
            "--name",
            marker,
            "--domain",
            "7",
            "--profile",
            "udp_ns",
            "--profiles",
            profiles.string(),
            "--run-id",
            "1",
            "--idle-timeout-ms",
            "120000"};
  }

  // Waits until the remote program named by `marker` runs (its comm is transport_test_peer).
  bool RemoteRunning(const std::string& marker, std::chrono::nanoseconds timeout) {
    const auto deadline = Clock::now() + timeout;
    for (;;) {
      for (const pid_t p : ProcessesWith(marker)) {
        std::string comm = ReadWholeFile("/proc/" + std::to_string(p) + "/comm");
        if (comm.rfind("transport_test", 0) == 0) return true;
      }
      if (Clock::now() > deadline) return false;
      std::this_thread::sleep_for(50ms);
    }
  }

  std::string Marker(const std::string& what) {
    return "vlssh" + std::to_string(::getpid()) + what;
  }

  fs::path dir_;
  NetnsHosts net_;
  SshdInHost sshd_;
};

TEST(SshArguments, QuoteAndValidate) {
  EXPECT_EQ(vo::ShellQuote("a b"), "'a b'");
  EXPECT_EQ(vo::ShellQuote("it's"), "'it'\\''s'");
  EXPECT_EQ(vo::ShellQuote(""), "''");
  vo::SshLaunchSpec s;
  s.target.host = "brainhost";
  s.target.user = "vl";
  s.target.port = 2200;
  s.target.identity_file = "/k/id";
  s.target.known_hosts = "/k/known";
  s.remote_argv = {"/opt/vl/brain_server", "--serve"};
  const std::vector<std::string> a = vo::SshArguments(s);
  const auto has = [&](const std::string& x) {
    return std::find(a.begin(), a.end(), x) != a.end();
  };
  EXPECT_TRUE(has("BatchMode=yes"));
  EXPECT_TRUE(has("StrictHostKeyChecking=yes"));
  EXPECT_TRUE(has("UserKnownHostsFile=/k/known"));
  EXPECT_TRUE(has("IdentitiesOnly=yes"));
  EXPECT_TRUE(has("/k/id"));
  EXPECT_TRUE(has("2200"));
  EXPECT_TRUE(has("vl"));
  EXPECT_TRUE(has("-T"));
  ASSERT_GE(a.size(), 3u);
  EXPECT_EQ(a[a.size() - 3], "--");
  EXPECT_EQ(a[a.size() - 2], "brainhost");
  EXPECT_NE(a.back().find("'/opt/vl/brain_server' '--serve'"), std::string::npos) << a.back();
  for (const auto& [field, value] :
       std::vector<std::pair<std::string, std::string>>{{"host", ""},
                                                        {"host", "-oProxyCommand=x"},
                                                        {"host", "a b"},
                                                        {"host", "u@h"},
                                                        {"user", "-l"},
                                                        {"user", "a@b"}}) {
    vo::SshLaunchSpec bad = s;
    (field == "host" ? bad.target.host : bad.target.user) = value;
    EXPECT_THROW(vo::SshArguments(bad), std::invalid_argument) << field << " " << value;
  }
  vo::SshLaunchSpec bad = s;
  bad.target.port = 0;
  EXPECT_THROW(vo::SshArguments(bad), std::invalid_argument);
  bad = s;
  bad.remote_argv.clear();
  EXPECT_THROW(vo::SshArguments(bad), std::invalid_argument);
}

// A real remote program's output arrives in the log, arguments arrive unchanged, and ssh's exit
// status is the remote program's.
TEST_F(SshLauncherTest, RemoteOutputIsStreamedAndTheExitStatusPassedOn) {
  auto help = Launch(Spec({VL_BIN_DIR "/brain_server", "--help"}, "help.log"));
  const auto st = help->WaitFor(20s);
  ASSERT_TRUE(st) << "ssh did not end within 20 s";
  EXPECT_EQ(st->Describe(), "exited with code 0") << ReadWholeFile(help->log_file());
  EXPECT_NE(ReadWholeFile(help->log_file()).find("--serve"), std::string::npos)
      << ReadWholeFile(help->log_file());

  auto sh = Launch(
      Spec({"/bin/sh", "-c", "echo \"out:$1:$2\"; echo err >&2; exit 7", "sh", "a b", "it's $HOME"},
           "sh.log"));
  const auto st2 = sh->WaitFor(20s);
  ASSERT_TRUE(st2);
  EXPECT_EQ(st2->Describe(), "exited with code 7");
  const std::string log = ReadWholeFile(sh->log_file());
  EXPECT_NE(log.find("out:a b:it's $HOME"), std::string::npos) << log;
  EXPECT_NE(log.find("err"), std::string::npos) << log;
  EXPECT_EQ(sh->Describe(*st2), "ssh to " + sshd_.address() + " exited with code 7");
}

// No prompts: an unknown host key or a key the server does not accept ends ssh at once with 255
// and its reason in the log.
TEST_F(SshLauncherTest, UnknownHostKeyAndWrongKeyFailWithoutPrompting) {
  vo::SshLaunchSpec unknown = Spec({"/bin/true"}, "unknown.log");
  unknown.target.known_hosts = dir_ / "empty_known_hosts";
  std::ofstream(unknown.target.known_hosts).flush();
  auto a = Launch(unknown);
  const auto sa = a->WaitFor(20s);
  ASSERT_TRUE(sa) << "ssh waited (a prompt?) for 20 s";
  EXPECT_EQ(sa->Describe(), "exited with code 255");
  EXPECT_NE(ReadWholeFile(a->log_file()).find("Host key verification failed"), std::string::npos)
      << ReadWholeFile(a->log_file());
  EXPECT_NE(a->Describe(*sa).find("ssh failed"), std::string::npos);

  ASSERT_EQ(vorloop::testing::RunTool(
                vorloop::testing::kSshKeygen,
                {"-q", "-t", "ed25519", "-N", "", "-f", (dir_ / "other_key").string()},
                dir_ / "keygen.log"),
            "");
  vo::SshLaunchSpec wrong = Spec({"/bin/true"}, "wrong.log");
  wrong.target.identity_file = dir_ / "other_key";
  auto b = Launch(wrong);
  const auto sb = b->WaitFor(20s);
  ASSERT_TRUE(sb) << "ssh waited (a prompt?) for 20 s";
  EXPECT_EQ(sb->Describe(), "exited with code 255");
  EXPECT_NE(ReadWholeFile(b->log_file()).find("Permission denied"), std::string::npos)
      << ReadWholeFile(b->log_file());
}

// Stop(): the remote server ends (SIGTERM through the wrapper) and no process is left on either
// side; the ssh pidfd became readable when ssh exited.
TEST_F(SshLauncherTest, StopLeavesNoRemoteProcess) {
  const std::string marker = Marker("stop");
  auto l = Launch(Spec(RemotePeer(marker), "stop.log"));
  ASSERT_TRUE(RemoteRunning(marker, 20s)) << ReadWholeFile(l->log_file());
  ASSERT_FALSE(l->Poll());
  const auto t0 = Clock::now();
  const vt::ExitStatus st = l->Stop(10s);
  const auto ms = std::chrono::duration_cast<std::chrono::milliseconds>(Clock::now() - t0);
  EXPECT_FALSE(st.signaled) << st.Describe() << " (ssh itself had to be killed)";
  EXPECT_TRUE(GoneWithin(marker, 5s)) << "left behind: " << ProcessesWith(marker).size();
  std::cout << "Stop(): ssh " << st.Describe() << " after " << ms.count() << " ms" << std::endl;
}

// The local ssh client dies (SIGKILL): sshd closes the session, the wrapper sees its stdin end
// and stops the remote server.
TEST_F(SshLauncherTest, KilledSshClientDoesNotLeaveTheRemoteServer) {
  const std::string marker = Marker("kill");
  auto l = Launch(Spec(RemotePeer(marker), "kill.log"));
  ASSERT_TRUE(RemoteRunning(marker, 20s)) << ReadWholeFile(l->log_file());
  const auto t0 = Clock::now();
  l->process().Signal(SIGKILL);
  const auto st = l->WaitFor(5s);
  ASSERT_TRUE(st);
  EXPECT_EQ(st->Describe(), "killed by signal 9 (Killed)");
  EXPECT_TRUE(GoneWithin(marker, 10s)) << "left behind: " << ProcessesWith(marker).size();
  std::cout << "remote server gone "
            << std::chrono::duration_cast<std::chrono::milliseconds>(Clock::now() - t0).count()
            << " ms after the ssh client was killed" << std::endl;
}

// The orchestrator dies (SIGKILL of the process that owns the launcher): ssh gets SIGKILL with
// it (PDEATHSIG), its stdin pipe closes, and the remote server ends.
TEST_F(SshLauncherTest, DeadOrchestratorDoesNotLeaveTheRemoteServer) {
  const std::string marker = Marker("orch");
  const vo::SshLaunchSpec spec = Spec(RemotePeer(marker), "orch.log");
  const pid_t owner = ::fork();
  ASSERT_GE(owner, 0);
  if (owner == 0) {
    // The stand-in orchestrator: starts the launcher and waits to be killed.
    try {
      auto l = Launch(spec);
      for (;;) ::pause();
    } catch (...) {
    }
    ::_exit(1);
  }
  const bool running = RemoteRunning(marker, 20s);
  const auto t0 = Clock::now();
  ::kill(owner, SIGKILL);
  int ws = 0;
  ::waitpid(owner, &ws, 0);
  ASSERT_TRUE(running) << ReadWholeFile(spec.log_file);
  EXPECT_TRUE(GoneWithin(marker, 10s)) << "left behind: " << ProcessesWith(marker).size();
  std::cout << "remote server gone "
            << std::chrono::duration_cast<std::chrono::milliseconds>(Clock::now() - t0).count()
            << " ms after the orchestrator was killed" << std::endl;
}

}  // namespace
