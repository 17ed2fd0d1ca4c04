// Helpers of the end-to-end tests: run the real orchestrator binary (which starts the real server
// processes over Fast DDS) on a config, in a fresh directory, and read what it wrote.
#pragma once

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <optional>

#include <sys/types.h>
#include <sys/wait.h>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>
#include <unistd.h>
#include <nlohmann/json.hpp>

#include "common/transport/child_process.h"

namespace vorloop::e2e {

namespace fs = std::filesystem;

inline fs::path BinDir() { return VL_BIN_DIR; }
inline fs::path SourceDir() { return VL_SOURCE_DIR; }

/// A fresh directory under the build tree for one test.
inline fs::path FreshDir(const std::string& name) {
  const fs::path d = fs::path(VL_BIN_DIR).parent_path() / "e2e" / name;
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

inline std::string ReadFile(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

inline nlohmann::json ReadJson(const fs::path& p) { return nlohmann::json::parse(ReadFile(p)); }

/// The DDS domain of a run, from the orchestrator's start line ("..., DDS domain N profile P,
/// ..." in its log); -1 if the log has none.
inline int LoggedDomain(const std::string& log) {
  const std::string key = "DDS domain ";
  const std::size_t at = log.find(key);
  if (at == std::string::npos) return -1;
  try {
    return std::stoi(log.substr(at + key.size()));
  } catch (const std::exception&) {
    return -1;
  }
}

/// Number of data rows of a CSV file (lines minus the header).
inline int CsvRows(const fs::path& p) {
  std::ifstream in(p);
  int n = 0;
  std::string line;
  while (std::getline(in, line)) ++n;
  return n > 0 ? n - 1 : 0;
}

/// Waits (polling every 5 ms, at most `timeout`) until the CSV file has at least `rows` data rows;
/// returns whether it got there.
inline bool WaitForRows(const fs::path& p, int rows,
                        std::chrono::seconds timeout = std::chrono::seconds(60)) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (CsvRows(p) < rows) {
    if (std::chrono::steady_clock::now() >= deadline) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return true;
}

struct OrchestratorRun {
  transport::ExitStatus status;
  std::string log;  // the orchestrator's stderr
  fs::path out;
};

/// Children of `pid` whose command name is `comm` (/proc/<pid>/task/*/children).
inline std::vector<pid_t> ChildrenNamed(pid_t pid, const std::string& comm) {
  std::vector<pid_t> out;
  const fs::path task = fs::path("/proc") / std::to_string(pid) / "task";
  std::error_code ec;
  for (const auto& t : fs::directory_iterator(task, ec)) {
    std::istringstream children(ReadFile(t.path() / "children"));
    pid_t c = 0;
    while (children >> c) {
      std::string name = ReadFile(fs::path("/proc") / std::to_string(c) / "comm");
      if (!name.empty() && name.back() == '\n') name.pop_back();
      if (name == comm) out.push_back(c);
    }
  }
  return out;
}

/// Starts `orchestrator run config args...` writing into out/ (stderr into out.log).
inline std::unique_ptr<transport::ChildProcess> StartOrchestrator(
    const fs::path& config, const fs::path& out, const std::vector<std::string>& extra) {
  transport::ChildSpec spec;
  spec.executable = BinDir() / "orchestrator";
  spec.args = {"run", config.string(), "--out", out.string(), "--no-figures"};
  spec.args.insert(spec.args.end(), extra.begin(), extra.end());
  spec.stdout_file = out.string() + ".stdout.log";
  spec.stderr_file = out.string() + ".log";
  return std::make_unique<transport::ChildProcess>(spec);
}

/// Runs the orchestrator to completion (bounded by `timeout`; killed if it takes longer).
inline OrchestratorRun RunOrchestrator(const fs::path& config, const fs::path& out,
                                       const std::vector<std::string>& extra,
                                       std::chrono::seconds timeout = std::chrono::seconds(300)) {
  auto p = StartOrchestrator(config, out, extra);
  std::optional<transport::ExitStatus> st = p->WaitFor(timeout);
  OrchestratorRun r;
  r.status = st ? *st : p->Stop(std::chrono::seconds(1));
  r.log = ReadFile(out.string() + ".log");
  r.out = out;
  return r;
}

/// Runs `orchestrator resume out args...` to completion (stderr appended to out.resume.log).
inline OrchestratorRun ResumeOrchestrator(
    const fs::path& out, const std::vector<std::string>& extra,
    std::chrono::seconds timeout = std::chrono::seconds(300)) {
  transport::ChildSpec spec;
  spec.executable = BinDir() / "orchestrator";
  spec.args = {"resume", out.string()};
  spec.args.insert(spec.args.end(), extra.begin(), extra.end());
  spec.stdout_file = out.string() + ".resume.stdout.log";
  spec.stderr_file = out.string() + ".resume.log";
  transport::ChildProcess p(spec);
  std::optional<transport::ExitStatus> st = p.WaitFor(timeout);
  OrchestratorRun r;
  r.status = st ? *st : p.Stop(std::chrono::seconds(1));
  r.log = ReadFile(out.string() + ".resume.log");
  r.out = out;
  return r;
}

/// Writes a copy of configs/experiments/<source> (default rvor.yaml) with `replace` applied
/// (line-based: every line that starts with the key, after indentation, is replaced) into `dir`,
/// with absolute paths.
inline fs::path WriteExperimentConfig(const fs::path& dir, const std::string& name,
                                      const std::vector<std::pair<std::string, std::string>>& set,
                                      const std::string& source = "rvor.yaml") {
  std::string text = ReadFile(SourceDir() / "configs/experiments" / source);
  const std::string cfg = (SourceDir() / "configs").string();
  auto replace_all = [&](const std::string& a, const std::string& b) {
    for (std::size_t pos = 0; (pos = text.find(a, pos)) != std::string::npos; pos += b.size())
      text.replace(pos, a.size(), b);
  };
  replace_all("../brain/", cfg + "/brain/");
  replace_all("../body/", cfg + "/body/");
  replace_all("../dds/", cfg + "/dds/");
  std::stringstream in(text), out;
  std::string line;
  while (std::getline(in, line)) {
    const std::size_t indent = line.find_first_not_of(' ');
    for (const auto& [key, value] : set)
      if (indent != std::string::npos && line.compare(indent, key.size() + 1, key + ":") == 0)
        line = line.substr(0, indent) + key + ": " + value;
    out << line << "\n";
  }
  const fs::path p = dir / name;
  std::ofstream(p) << out.str();
  return p;
}

/// WriteExperimentConfig with the CF TF's maximum rate set to 4 Hz: a TF parameter whose change
/// the replay tests see in the brain's input from window 2 on.
inline fs::path WriteConfigWithAnotherCfRate(const fs::path& dir, const std::string& name) {
  const fs::path cfg = WriteExperimentConfig(dir, name, {});
  std::string text = ReadFile(cfg);
  const std::string from = "params: {device: cf}";
  const std::size_t at = text.find(from);
  if (at == std::string::npos)
    throw std::runtime_error(cfg.string() + ": no '" + from + "' to change (rvor.yaml changed?)");
  text.replace(at, from.size(), "params: {device: cf, rate_max_hz: 4.0}");
  std::ofstream(cfg) << text;
  return cfg;
}

/// Fixture for tests that use `orchestrator control`/`swap`: a control domain of this test
/// process's own, so that runs of other tests (or of a developer) on the default control domain
/// are never addressed.
struct Cli {
  int code{-1};
  std::string out;
};

/// Runs `orchestrator args` (bounded by timeout(1)) and returns its exit code and output.
inline Cli RunCli(const std::string& args, int timeout_s = 30) {
  const std::string cmd = "timeout " + std::to_string(timeout_s) + " " +
                          (BinDir() / "orchestrator").string() + " " + args + " 2>&1";
  Cli r;
  FILE* p = ::popen(cmd.c_str(), "r");
  if (p == nullptr) return r;
  char buf[4096];
  while (std::fgets(buf, sizeof buf, p) != nullptr) r.out += buf;
  const int st = ::pclose(p);
  r.code = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  return r;
}

class OwnControlDomain : public ::testing::Test {
 protected:
  void SetUp() override {
    const int domain = 200 + static_cast<int>(::getpid() % 30);
    ::setenv("VORLOOP_CONTROL_DOMAIN", std::to_string(domain).c_str(), 1);
  }
};

}  // namespace vorloop::e2e
