#include <fcntl.h>
#include <signal.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <vector>

#include <gtest/gtest.h>

#include "common/transport/child_process.h"
#include "common/transport/cpu_placement.h"

namespace vt = vorloop::transport;
namespace fs = std::filesystem;
using namespace std::chrono_literals;

namespace {

fs::path TempDir() {
  const fs::path d = fs::temp_directory_path() / ("vl_child_" + std::to_string(::getpid()));
  fs::create_directories(d);
  return d;
}

std::string ReadFile(const fs::path& p) {
  std::ifstream f(p);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

TEST(ChildProcess, RedirectsOutputAndReportsExitCode) {
  const fs::path dir = TempDir();
  vt::ChildSpec spec;
  spec.executable = "/bin/sh";
  spec.args = {"-c", "echo out-$VL_X; echo err >&2; exit 3"};
  spec.stdout_file = dir / "out.txt";
  spec.stderr_file = dir / "err.txt";
  spec.env = {{"VL_X", "42"}};
  vt::ChildProcess p(spec);
  const auto st = p.WaitFor(10s);
  ASSERT_TRUE(st);
  EXPECT_FALSE(st->ok());
  EXPECT_EQ(st->code, 3);
  EXPECT_EQ(st->Describe(), "exited with code 3");
  EXPECT_EQ(ReadFile(dir / "out.txt"), "out-42\n");
  EXPECT_EQ(ReadFile(dir / "err.txt"), "err\n");
  fs::remove_all(dir);
}

// ChildSpec::cpus: the child runs on the given CPUs only (here the last CPU this test may use).
TEST(ChildProcess, TheChildRunsOnTheCpusOfItsSpec) {
  const std::vector<int> allowed = vt::AllowedCpus();
  ASSERT_FALSE(allowed.empty());
  const fs::path dir = TempDir();
  vt::ChildSpec spec;
  spec.executable = "/bin/grep";
  spec.args = {"Cpus_allowed_list", "/proc/self/status"};
  spec.stdout_file = dir / "out.txt";
  spec.cpus = {allowed.back()};
  vt::ChildProcess p(spec);
  const auto st = p.WaitFor(10s);
  ASSERT_TRUE(st && st->ok());
  EXPECT_EQ(ReadFile(dir / "out.txt"),
            "Cpus_allowed_list:\t" + std::to_string(allowed.back()) + "\n");
  spec.cpus = {-1};
  EXPECT_THROW(vt::ChildProcess{spec}, std::runtime_error);
  fs::remove_all(dir);
}

TEST(CpuPlacement, ParsesAndFormatsCpuLists) {
  std::vector<int> cpus;
  EXPECT_EQ(vt::ParseCpuList("1", &cpus), "");
  EXPECT_EQ(cpus, (std::vector<int>{1}));
  EXPECT_EQ(vt::ParseCpuList("4,0-2,1", &cpus), "");
  EXPECT_EQ(cpus, (std::vector<int>{0, 1, 2, 4}));
  EXPECT_EQ(vt::FormatCpuList(cpus), "0-2,4");
  EXPECT_EQ(vt::FormatCpuList({3}), "3");
  for (const char* bad : {"", "a", "1,", "-1", "3-1", "0-", "1 2", "99999"}) {
    cpus = {7};
    const std::string e = vt::ParseCpuList(bad, &cpus);
    EXPECT_NE(e.find("is not a CPU list"), std::string::npos) << bad << ": " << e;
    EXPECT_EQ(cpus, (std::vector<int>{7})) << bad;  // unchanged on error
  }
  EXPECT_EQ(vt::CheckCpusAllowed({0, 2}, {0, 1, 2}), "");
  const std::string e = vt::CheckCpusAllowed({0, 5}, {0, 1, 2});
  EXPECT_NE(e.find("CPU 5 is not available"), std::string::npos) << e;
  EXPECT_NE(e.find("allowed: 0-2"), std::string::npos) << e;
}

// A descriptor of the parent without O_CLOEXEC (as Fast DDS opens its shared-memory lock files,
// with an flock() on them) must not reach the child: sharing it would share the lock.
TEST(ChildProcess, TheChildInheritsNoDescriptorButStdio) {
  const fs::path dir = TempDir();
  const int fd = ::open((dir / "lock").c_str(), O_RDWR | O_CREAT, 0644);  // no O_CLOEXEC
  ASSERT_GE(fd, 3);
  vt::ChildSpec spec;
  spec.executable = "/bin/sh";
  const std::string n = std::to_string(fd);
  spec.args = {"-c", "if [ -e /proc/$$/fd/" + n + " ]; then echo inherited; else echo closed; fi"};
  spec.stdout_file = dir / "out.txt";
  vt::ChildProcess p(spec);
  const auto st = p.WaitFor(10s);
  ASSERT_TRUE(st && st->ok());
  EXPECT_EQ(ReadFile(dir / "out.txt"), "closed\n");
  ::close(fd);
  fs::remove_all(dir);
}

TEST(ChildProcess, ExecFailureThrowsWithTheExecutableName) {
  vt::ChildSpec spec;
  spec.executable = "/nonexistent/vl_server";
  try {
    vt::ChildProcess p(spec);
    FAIL() << "expected an exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/vl_server"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("No such file"), std::string::npos) << e.what();
  }
}

TEST(ChildProcess, ReportsKillSignalAndPidfdBecomesReadable) {
  vt::ChildSpec spec;
  spec.executable = "/bin/sleep";
  spec.args = {"30"};
  vt::ChildProcess p(spec);
  EXPECT_FALSE(p.Poll().has_value());
  ASSERT_EQ(::kill(p.pid(), SIGKILL), 0);
  const auto st = p.WaitFor(10s);
  ASSERT_TRUE(st);
  EXPECT_TRUE(st->signaled);
  EXPECT_EQ(st->signal, SIGKILL);
  EXPECT_NE(st->Describe().find("killed by signal 9"), std::string::npos) << st->Describe();
}

TEST(ChildProcess, DestructorStopsARunningChild) {
  pid_t pid = -1;
  const auto t0 = std::chrono::steady_clock::now();
  {
    vt::ChildSpec spec;
    spec.executable = "/bin/sleep";
    spec.args = {"30"};
    vt::ChildProcess p(spec);
    pid = p.pid();
    ASSERT_EQ(::kill(pid, 0), 0);
  }
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 5s);
  EXPECT_NE(::kill(pid, 0), 0);  // reaped: the pid no longer exists (or belongs to no child)
}

TEST(ChildProcess, BadOutputFileThrowsNamingTheFile) {
  vt::ChildSpec spec;
  spec.executable = "/bin/true";
  spec.stdout_file = "/nonexistent_dir/out.txt";
  EXPECT_THROW(
      {
        try {
          vt::ChildProcess p(spec);
        } catch (const std::runtime_error& e) {
          EXPECT_NE(std::string(e.what()).find("/nonexistent_dir/out.txt"), std::string::npos);
          throw;
        }
      },
      std::runtime_error);
}

}  // namespace
