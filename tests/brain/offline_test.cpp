// The offline CLI: argument parsing, input files, outputs and error reporting.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "brain_server/network_spec.h"
#include "brain_server/offline.h"
#include "common/config.h"

namespace vorloop::brain {
namespace {

namespace fs = std::filesystem;
const fs::path kSource = VL_SOURCE_DIR;

fs::path TempDir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() /
                     ("vorloop_brain_" + name + "_" +
                      std::to_string(::testing::UnitTest::GetInstance()->random_seed()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

void WriteFile(const fs::path& p, const std::string& text) { std::ofstream(p) << text; }

std::string ReadFile(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

int RunCli(const std::vector<std::string>& args, std::string* err_text) {
  OfflineOptions o;
  const std::string perr = ParseOfflineArgs(args, &o);
  if (!perr.empty()) {
    *err_text = perr;
    return -1;
  }
  o.progress = false;
  std::ostringstream out, err;
  const int rc = RunOffline(o, out, err);
  *err_text = err.str();
  return rc;
}

TEST(Offline, SingleNeuronInjectedSpikesAndVm) {
  const fs::path dir = TempDir("single");
  WriteFile(dir / "in.csv",
            "time_ms,population,index\n9.0,stim_grc,0\n10.0,stim_grc,0\n9.0,stim_vn,0\n");
  std::string err;
  const int rc =
      RunCli({"--offline", "--config", (kSource / "configs/brain/single_neuron.yaml").string(),
              "--out", (dir / "out").string(), "--spikes", (dir / "in.csv").string(),
              "--duration-s", "0.05", "--record-v", "GrC:0,VN:0"},
             &err);
  ASSERT_EQ(rc, 0) << err;
  for (const char* f : {"spikes.csv", "spikes.bin", "rates.csv", "vm.csv", "summary.json"}) {
    EXPECT_TRUE(fs::exists(dir / "out" / f)) << f;
  }
  const std::string spikes = ReadFile(dir / "out/spikes.csv");
  // Same step: populations in config order; the parrots emit at the injected times.
  EXPECT_NE(spikes.find("9.0,stim_grc,0\n9.0,stim_vn,0\n10.0,stim_grc,0\n"), std::string::npos)
      << spikes;
  // Two GrC events 1 ms apart reach threshold (B.1.2).
  EXPECT_NE(spikes.find(",GrC,0"), std::string::npos) << spikes;
  const auto summary = nlohmann::json::parse(ReadFile(dir / "out/summary.json"));
  EXPECT_EQ(summary["steps"], 100);
  EXPECT_EQ(summary["populations"]["stim_grc"]["spikes"], 2);
  // vm.csv: 2 neurons x 100 steps + header.
  const std::string vm = ReadFile(dir / "out/vm.csv");
  EXPECT_EQ(std::count(vm.begin(), vm.end(), '\n'), 201);
  EXPECT_EQ(vm.rfind("time_ms,population,index,v_mV\n0.5,GrC,0,-70\n", 0), 0u) << vm.substr(0, 80);
  fs::remove_all(dir);
}

TEST(Offline, RatesCsvDrivesDevices) {
  const fs::path dir = TempDir("rates");
  WriteFile(dir / "net.yaml", R"(
populations:
  - {name: P, model: parrot, size: 2}
devices:
  poisson:
    - {name: src, target: P}
)");
  WriteFile(dir / "rates.csv", "src_1\n0\n2000\n2000\n");
  std::string err;
  ASSERT_EQ(RunCli({"--offline", "--config", (dir / "net.yaml").string(), "--out",
                    (dir / "out").string(), "--rates", (dir / "rates.csv").string()},
                   &err),
            0)
      << err;
  const auto summary = nlohmann::json::parse(ReadFile(dir / "out/summary.json"));
  EXPECT_EQ(summary["windows"], 3);
  EXPECT_EQ(summary["populations"]["P"]["spikes"].get<int>() > 0, true);
  const std::string spikes = ReadFile(dir / "out/spikes.csv");
  EXPECT_EQ(spikes.find(",P,0"), std::string::npos);  // source 0 had no column: 0 Hz
  fs::remove_all(dir);
}

// --drive open-loop-vor on a network with f times the sources: channel m drives [m f, (m + 1) f),
// so with the drive of the default network the MF rates of the x10 network repeat in blocks of 10;
// sizes that are not 100 f / 200 f are refused.
TEST(Offline, OpenLoopDriveOnScaledSources) {
  const fs::path dir = TempDir("scaled");
  const std::string devices = R"(
devices:
  poisson:
    - {name: mf, target: MF}
    - {name: cf, target: IO}
)";
  WriteFile(dir / "x10.yaml",
            "populations:\n  - {name: MF, model: parrot, size: 1000}\n"
            "  - {name: IO, model: parrot, size: 2000}\n" +
                devices);
  std::string err;
  ASSERT_EQ(RunCli({"--offline", "--config", (dir / "x10.yaml").string(), "--out",
                    (dir / "out").string(), "--drive", "open-loop-vor", "--duration-s", "2"},
                   &err),
            0)
      << err;
  // Spike counts per MF: the ten sources of a block share one rate, different blocks differ.
  std::vector<int> count(1000, 0);
  std::istringstream csv(ReadFile(dir / "out/spikes.csv"));
  std::string line;
  std::getline(csv, line);  // header
  while (std::getline(csv, line)) {
    const auto a = line.find(',');
    const auto b = line.find(',', a + 1);
    if (line.substr(a + 1, b - a - 1) == "MF")
      ++count[static_cast<size_t>(std::stoi(line.substr(b + 1)))];
  }
  int total = 0, max_block = 0, min_block = 1 << 30;
  for (int m = 0; m < 100; ++m) {
    int block = 0;
    for (int i = 0; i < 10; ++i) block += count[static_cast<size_t>(m * 10 + i)];
    total += block;
    max_block = std::max(max_block, block);
    min_block = std::min(min_block, block);
  }
  EXPECT_GT(total, 0);
  EXPECT_GT(max_block, 2 * min_block + 10);  // the tuning of the transfer function is visible
  WriteFile(dir / "bad.yaml",
            "populations:\n  - {name: MF, model: parrot, size: 1000}\n"
            "  - {name: IO, model: parrot, size: 200}\n" +
                devices);
  EXPECT_EQ(RunCli({"--offline", "--config", (dir / "bad.yaml").string(), "--out",
                    (dir / "bad").string(), "--drive", "open-loop-vor"},
                   &err),
            2);
  EXPECT_NE(err.find("found 1000 and 200"), std::string::npos) << err;
  fs::remove_all(dir);
}

TEST(Offline, BadInputsGiveClearErrors) {
  const fs::path dir = TempDir("bad");
  const std::string cfg = (kSource / "configs/brain/single_neuron.yaml").string();
  const std::string out = (dir / "out").string();
  std::string err;
  EXPECT_EQ(RunCli({"--offline", "--config", cfg}, &err), -1);
  EXPECT_NE(err.find("--out"), std::string::npos);
  EXPECT_EQ(RunCli({"--offline", "--config", cfg, "--out", out, "--seed", "x"}, &err), -1);
  EXPECT_NE(err.find("--seed"), std::string::npos);
  EXPECT_EQ(RunCli({"--offline", "--config", cfg, "--out", out, "--bogus"}, &err), -1);
  EXPECT_NE(err.find("--bogus"), std::string::npos);

  EXPECT_EQ(RunCli({"--offline", "--config", (dir / "missing.yaml").string(), "--out", out,
                    "--duration-s", "1"},
                   &err),
            2);
  EXPECT_NE(err.find("missing.yaml"), std::string::npos) << err;

  WriteFile(dir / "s1.csv", "time_ms,population,index\n9.25,stim_grc,0\n");
  EXPECT_EQ(
      RunCli({"--offline", "--config", cfg, "--out", out, "--spikes", (dir / "s1.csv").string()},
             &err),
      2);
  EXPECT_NE(err.find("s1.csv:2"), std::string::npos) << err;
  EXPECT_NE(err.find("time_ms"), std::string::npos) << err;

  WriteFile(dir / "s2.csv", "time_ms,population,index\n9.0,GrC,0\n");
  EXPECT_EQ(
      RunCli({"--offline", "--config", cfg, "--out", out, "--spikes", (dir / "s2.csv").string()},
             &err),
      2);
  EXPECT_NE(err.find("parrot"), std::string::npos) << err;

  WriteFile(dir / "s3.csv", "time_ms,population,index\n9.0,stim_grc,7\n");
  EXPECT_EQ(
      RunCli({"--offline", "--config", cfg, "--out", out, "--spikes", (dir / "s3.csv").string()},
             &err),
      2);
  EXPECT_NE(err.find("index"), std::string::npos) << err;

  WriteFile(dir / "r.csv", "nope_3\n1\n");
  EXPECT_EQ(
      RunCli({"--offline", "--config", cfg, "--out", out, "--rates", (dir / "r.csv").string()},
             &err),
      2);
  EXPECT_NE(err.find("nope_3"), std::string::npos) << err;

  EXPECT_EQ(RunCli({"--offline", "--config", cfg, "--out", out, "--duration-s", "1", "--record-v",
                    "GrC:5"},
                   &err),
            2);
  EXPECT_NE(err.find("GrC"), std::string::npos) << err;

  EXPECT_EQ(RunCli({"--offline", "--config", cfg, "--out", out, "--drive", "open-loop-vor"}, &err),
            2);
  EXPECT_NE(err.find("'mf'"), std::string::npos) << err;
  fs::remove_all(dir);
}

// issue 11, defects 8 and 9: inputs that were accepted silently or reported unclearly.
TEST(Offline, CsvInputsAreRefusedClearlyNotDropped) {
  const fs::path dir = TempDir("csv11");
  const Network net(ReadNetworkSpec(ConfigNode::LoadString(R"(
simulation: {h_ms: 0.1, steps_per_window: 100, seed: 1}
populations:
  - {name: MF, size: 3, model: parrot}
devices:
  poisson:
    - {name: mf, target: MF}
)",
                                                           "t.yaml")));
  auto error_of = [&](auto read) -> std::string {
    try {
      read();
    } catch (const InputError& e) {
      return e.what();
    }
    return "no error";
  };
  WriteFile(dir / "dup.csv", "mf_0,mf_1,mf_0\n1,2,3\n");
  EXPECT_NE(error_of([&] {
              ReadRatesCsv(dir / "dup.csv", net);
            }).find("column 'mf_0' is given twice (columns 1 and 3)"),
            std::string::npos);
  WriteFile(dir / "bom.csv", "\xEF\xBB\xBFmf_0,mf_2\n4,5\n");
  const RatesTable bom = ReadRatesCsv(dir / "bom.csv", net);
  ASSERT_EQ(bom.rows.size(), 1u);
  EXPECT_EQ(bom.rows[0][0], 4.0);
  EXPECT_EQ(bom.rows[0][2], 5.0);
  EXPECT_NE(error_of([&] { ReadRatesCsv(dir, net); }).find("is a directory"), std::string::npos);
  WriteFile(dir / "t0.csv", "time_ms,population,index\n0,MF,0\n");
  EXPECT_NE(error_of([&] { ReadSpikesCsv(dir / "t0.csv", net); })
                .find("t0.csv:2: field 'time_ms': value 0 is before the end of the first step; the "
                      "earliest spike time is h"),
            std::string::npos);

  const std::string cfg = (kSource / "configs/brain/single_neuron.yaml").string();
  const std::string out = (dir / "out").string();
  std::string err;
  WriteFile(dir / "late.csv", "time_ms,population,index\n5.0,stim_grc,0\n2500.0,stim_grc,0\n");
  EXPECT_EQ(RunCli({"--offline", "--config", cfg, "--out", out, "--duration-s", "1", "--spikes",
                    (dir / "late.csv").string()},
                   &err),
            2);
  EXPECT_NE(err.find("late.csv:3: field 'time_ms': spike at 2500"), std::string::npos) << err;
  EXPECT_NE(err.find("after the end of the run"), std::string::npos) << err;
  EXPECT_EQ(
      RunCli({"--offline", "--config", dir.string(), "--out", out, "--duration-s", "1"}, &err), 2);
  EXPECT_NE(err.find("is a directory; expected a YAML config file"), std::string::npos) << err;
  fs::remove_all(dir);
}

}  // namespace
}  // namespace vorloop::brain
