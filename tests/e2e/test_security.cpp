// DDS-Security end to end (docs/security.md): material made by scripts/make_security.sh, a run
// with authentication, access control and AES-GCM encryption on every topic over UDP on
// 127.0.0.1, and rogue participants (tests/e2e/rogue_participant.cpp) next to it that must get
// nothing in and nothing out.
#include <gtest/gtest.h>

#include <arpa/inet.h>
#include <linux/if_packet.h>
#include <net/ethernet.h>
#include <net/if.h>
#include <sys/socket.h>

#include <atomic>
#include <cstdlib>
#include <cstring>
#include <map>
#include <thread>

#include "tests/e2e/e2e_util.h"

namespace vorloop::e2e {
namespace {

using namespace std::chrono_literals;

// Runs a shell command; returns its exit code.
int Sh(const std::string& cmd) {
  const int rc = std::system(cmd.c_str());
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

fs::path MakeSecurity(const fs::path& dir, const std::string& extra = "") {
  const std::string cmd = (SourceDir() / "scripts/make_security.sh").string() + " " + dir.string() +
                          " " + extra + " > " + dir.string() + ".log 2>&1";
  EXPECT_EQ(Sh(cmd), 0) << cmd << "\n" << ReadFile(dir.string() + ".log");
  return dir;
}

// Counts the UDP packets on the loopback interface whose bytes contain `needle`, from
// construction to Stop(), with a raw packet socket (needs root, as CI has). This is how the test
// checks the wire itself: the joint names travel as CDR strings in every JointState and joint
// command, so they are in clear in a plain run and must never appear in a secured one.
class LoopbackSniffer {
 public:
  explicit LoopbackSniffer(std::string needle) : needle_(std::move(needle)) {
    fd_ = ::socket(AF_PACKET, SOCK_DGRAM, htons(ETH_P_ALL));
    if (fd_ < 0) {
      error_ = std::string("socket(AF_PACKET): ") + std::strerror(errno) + " (needs root)";
      return;
    }
    sockaddr_ll addr{};
    addr.sll_family = AF_PACKET;
    addr.sll_protocol = htons(ETH_P_ALL);
    addr.sll_ifindex = static_cast<int>(if_nametoindex("lo"));
    timeval tv{0, 100000};  // recv wakes up every 100 ms to see Stop()
    if (::bind(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0 ||
        ::setsockopt(fd_, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv)) != 0) {
      error_ = std::string("bind/setsockopt on lo: ") + std::strerror(errno);
      return;
    }
    thread_ = std::thread([this] {
      std::vector<char> buf(1 << 16);
      while (!stop_) {
        const ssize_t n = ::recv(fd_, buf.data(), buf.size(), 0);
        if (n <= 0) continue;
        ++packets_;
        if (std::string_view(buf.data(), static_cast<size_t>(n)).find(needle_) !=
            std::string_view::npos)
          ++hits_;
      }
    });
  }
  ~LoopbackSniffer() {
    Stop();
    if (fd_ >= 0) ::close(fd_);
  }
  void Stop() {
    stop_ = true;
    if (thread_.joinable()) thread_.join();
  }
  const std::string& error() const { return error_; }
  int64_t packets() const { return packets_; }
  int64_t hits() const { return hits_; }

 private:
  std::string needle_, error_;
  int fd_{-1};
  std::atomic<bool> stop_{false};
  std::atomic<int64_t> packets_{0}, hits_{0};
  std::thread thread_;
};

// A domain of its own for each test process (the rogue must find the run's domain).
int TestDomain(int offset) { return 150 + (static_cast<int>(::getpid()) + offset) % 60; }

// A rogue in one mode (read or write) whose JSON result goes to `json`.
struct Rogue {
  fs::path json;
  std::unique_ptr<transport::ChildProcess> process;
};

Rogue StartRogue(const fs::path& json, const std::string& mode, int domain,
                 const std::vector<std::string>& extra) {
  transport::ChildSpec spec;
  spec.executable = BinDir() / "vl_test_rogue_participant";
  spec.args = {"--mode",
               mode,
               "--json",
               json.string(),
               "--domain",
               std::to_string(domain),
               "--participant-profile",
               "udp_loopback",
               "--seconds",
               "6"};
  spec.args.insert(spec.args.end(), extra.begin(), extra.end());
  spec.stdout_file = json.string() + ".log";
  spec.stderr_file = json.string() + ".log";
  spec.append_output = true;
  return {json, std::make_unique<transport::ChildProcess>(spec)};
}

nlohmann::json RogueResult(Rogue& r) {
  const auto st = r.process->WaitFor(60s);
  EXPECT_TRUE(st && st->ok()) << ReadFile(r.json.string() + ".log");
  return nlohmann::json::parse(ReadFile(r.json));
}

// Every endpoint of the rogue received no sample and matched no reader of the run.
void ExpectGotNothing(const nlohmann::json& r, const std::string& who) {
  ASSERT_TRUE(r.contains("endpoints") || !r.value("created", false)) << who << ": " << r.dump();
  if (!r.value("created", false)) return;
  for (const auto& [key, e] : r["endpoints"].items()) {
    EXPECT_EQ(e["samples"], 0) << who << " " << key << ": " << r.dump();
    EXPECT_EQ(e["matched"], 0) << who << " " << key << ": " << r.dump();
  }
}

TEST(Security, SecuredRunIsBitIdenticalAndRoguesGetNothing) {
  const fs::path dir = FreshDir("security");
  const fs::path sec = MakeSecurity(dir / "sec");
  const fs::path other_ca = MakeSecurity(dir / "other_ca");
  // A valid certificate of the run's CA for an identity the run does not know, whose signed
  // permissions grant only its own vl/rogue/* topics.
  const fs::path no_perm = MakeSecurity(dir / "no_perm", "rogue:brain --ca " + sec.string());
  const int domain = TestDomain(0);
  const fs::path cfg = WriteExperimentConfig(dir, "rvor.yaml",
                                             {{"trials", "3"},
                                              {"participant_profile", "udp_loopback"},
                                              {"domain_id", std::to_string(domain)}});

  LoopbackSniffer plain_wire("neck_yaw");
  ASSERT_EQ(plain_wire.error(), "");
  const OrchestratorRun plain = RunOrchestrator(cfg, dir / "plain", {"--seed", "5"});
  plain_wire.Stop();
  ASSERT_TRUE(plain.status.ok()) << plain.log;
  // The sniffer sees the joint names of a plain run in clear (so it would see a leak).
  EXPECT_GT(plain_wire.hits(), 300) << plain_wire.packets() << " packets";
  const auto s_plain = ReadJson(dir / "plain/summary.json");

  // The rogues start before a secured run and outlive its start-up. Readers and writers go to
  // separate runs: rogues of one kind would otherwise match each other.
  const std::vector<std::pair<std::string, std::vector<std::string>>> kinds = {
      {"unsecured", {}},
      {"other_ca", {"--security", other_ca.string(), "--identity", "brain"}},
      {"no_perm", {"--security", no_perm.string(), "--identity", "rogue"}}};
  for (const std::string mode : {"read", "write"}) {
    std::map<std::string, Rogue> rogues;
    for (const auto& [kind, args] : kinds)
      rogues[kind] = StartRogue(dir / ("rogue_" + kind + "_" + mode + ".json"), mode, domain, args);
    const fs::path out = dir / ("secured_" + mode);
    LoopbackSniffer wire("neck_yaw");
    const OrchestratorRun secured =
        RunOrchestrator(cfg, out, {"--seed", "5", "--secure", sec.string()});
    wire.Stop();
    ASSERT_TRUE(secured.status.ok()) << secured.log;
    // Encrypted on the wire: no joint name in clear in any packet of the secured run.
    EXPECT_EQ(wire.hits(), 0) << mode << ": of " << wire.packets() << " packets";
    EXPECT_GT(wire.packets(), 300) << mode;
    const auto s_sec = ReadJson(out / "summary.json");
    EXPECT_EQ(s_sec["status"], "completed");
    EXPECT_EQ(s_plain["spike_raster_sha256"], s_sec["spike_raster_sha256"]) << mode;
    EXPECT_EQ(ReadFile(dir / "plain/cycles.csv"), ReadFile(out / "cycles.csv")) << mode;

    for (auto& [kind, rogue] : rogues) {
      const nlohmann::json r = RogueResult(rogue);
      const std::string who = kind + " rogue (" + mode + ")";
      ExpectGotNothing(r, who);
      if (kind == "unsecured") {
        // Without security it can make endpoints; the run's participants never match them.
        EXPECT_TRUE(r.value("created", false)) << who << ": " << r.dump();
        for (const auto& [key, e] : r["endpoints"].items())
          EXPECT_TRUE(e["created"].get<bool>()) << who << " " << key << ": " << r.dump();
      }
      if (kind == "no_perm") {
        // Its signed permissions refuse the run's topics locally: no endpoint can be created.
        ASSERT_TRUE(r.value("created", false)) << who << ": " << r.dump();
        for (const auto& [key, e] : r["endpoints"].items())
          EXPECT_FALSE(e["created"].get<bool>()) << who << " " << key << ": " << r.dump();
      }
    }
  }
}

TEST(Security, ExpiredCertificateIsRefusedWithAClearMessage) {
  const fs::path dir = FreshDir("security_expired");
  const fs::path sec = MakeSecurity(dir / "sec");
  // Re-issue the brain's certificate with validity in the past.
  const std::string b = (sec / "brain").string();
  const std::string cmd =
      "cd " + sec.string() +
      " && mkdir -p ca_db && : > ca_db/index.txt && echo 01 > ca_db/serial"
      " && printf '[ca]\\ndefault_ca=d\\n[d]\\ndatabase=ca_db/index.txt\\nserial=ca_db/serial\\n"
      "new_certs_dir=ca_db\\ndefault_md=sha256\\npolicy=p\\n[p]\\nCN=supplied\\n' > ca.cnf"
      " && openssl req -new -key " +
      b +
      "/key.pem -subj /C=DE/O=vorloop/CN=brain -out csr.pem"
      " && openssl ca -batch -config ca.cnf -cert ca_cert.pem -keyfile ca_key.pem"
      " -startdate 20200101000000Z -enddate 20210101000000Z -in csr.pem -out " +
      b + "/cert.pem > ca.log 2>&1";
  ASSERT_EQ(Sh(cmd), 0) << cmd << "\n" << ReadFile(sec / "ca.log");
  const fs::path cfg = WriteExperimentConfig(dir, "rvor.yaml",
                                             {{"trials", "1"},
                                              {"participant_profile", "udp_loopback"},
                                              {"domain_id", std::to_string(TestDomain(1))}});
  const OrchestratorRun r =
      RunOrchestrator(cfg, dir / "run", {"--secure", sec.string()}, std::chrono::seconds(120));
  EXPECT_FALSE(r.status.ok());
  const std::string brain_log = ReadFile(dir / "run/brain_server.log");
  const std::string all = r.log + brain_log;
  EXPECT_NE(all.find("expired on 2021-01-01"), std::string::npos) << r.log << "\n" << brain_log;
  EXPECT_NE(all.find("brain/cert.pem"), std::string::npos) << all;
}

}  // namespace
}  // namespace vorloop::e2e
