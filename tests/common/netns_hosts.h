// Real, separate network stacks on one machine for tests: N Linux network namespaces ("hosts"),
// each with a veth e0 = 10.231.0.<i>/24 whose peer is on bridge br0 in one more namespace (the
// switch), so nothing is added to the host's own namespace. Used by the transport's and the
// orchestrator's multi-host tests (issue 9). Needs root and `ip netns`; Create() says why not.
//
// Thread: one test thread. Destroy() (or the destructor) deletes every namespace it created.
#pragma once

#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "common/transport/child_process.h"

namespace vorloop::testing {

inline std::string ReadWholeFile(const std::filesystem::path& p) {
  std::ifstream f(p);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

/// The `ip` tool of iproute2, or "" if it is not installed.
inline std::filesystem::path IpTool() {
  for (const char* p : {"/usr/sbin/ip", "/sbin/ip", "/usr/bin/ip", "/bin/ip"}) {
    if (std::filesystem::exists(p)) return p;
  }
  return {};
}

/// Runs `executable args` with stdout and stderr to `log`; "" on exit 0 within 10 s, else the
/// command, how it ended and its output.
inline std::string RunTool(const std::filesystem::path& executable,
                           const std::vector<std::string>& args, const std::filesystem::path& log) {
  vorloop::transport::ChildSpec spec;
  spec.executable = executable;
  spec.args = args;
  spec.stdout_file = log;
  spec.stderr_file = log;
  vorloop::transport::ChildProcess p(spec);
  const auto st = p.WaitFor(std::chrono::seconds(10));
  if (st && st->ok()) return {};
  std::string cmd = executable.filename().string();
  for (const auto& a : args) cmd += " " + a;
  return cmd + ": " + (st ? st->Describe() : "timed out") + ": " + ReadWholeFile(log);
}

class NetnsHosts {
 public:
  NetnsHosts() = default;
  NetnsHosts(const NetnsHosts&) = delete;
  NetnsHosts& operator=(const NetnsHosts&) = delete;
  ~NetnsHosts() { Destroy(); }

  /// Deletes every namespace created so far (the processes in them must be stopped first);
  /// "" on success, else the failed commands. Call it before `dir` is removed: it logs there.
  std::string Destroy() {
    std::string errors;
    for (auto it = created_.rbegin(); it != created_.rend(); ++it) {
      if (std::filesystem::exists(dir_))
        errors += Ip({"netns", "del", *it});
      else
        RunTool(IpTool(), {"netns", "del", *it}, "/dev/null");
    }
    created_.clear();
    return errors;
  }

  /// Creates the switch and `n` hosts (names unique to this process); `dir` holds the tool log.
  /// Returns "" on success, else why namespaces cannot be used here (the caller skips).
  std::string Create(const std::filesystem::path& dir, int n) {
    dir_ = dir;
    if (::geteuid() != 0 || IpTool().empty()) {
      return "needs root and the `ip` tool (iproute2) for network namespaces";
    }
    const std::string tag = "vl" + std::to_string(::getpid());
    sw_ = tag + "sw";
    const std::string probe = Ip({"netns", "add", sw_});
    if (!probe.empty()) return "network namespaces are not available here: " + probe;
    created_.push_back(sw_);
    std::vector<std::vector<std::string>> cmds = {
        {"-n", sw_, "link", "add", "br0", "type", "bridge"},
        {"-n", sw_, "link", "set", "br0", "up"}};
    for (int i = 0; i < n; ++i) {
      hosts_.push_back(tag + "h" + std::to_string(i + 1));
      addrs_.push_back("10.231.0." + std::to_string(i + 1));
      std::string s = "s";  // not "s" + to_string(): g++ 12 -Wrestrict false positive
      s += std::to_string(i + 1);
      const std::string add = Ip({"netns", "add", hosts_.back()});
      if (!add.empty()) throw std::runtime_error(add);
      created_.push_back(hosts_.back());
      cmds.push_back({"-n", hosts_.back(), "link", "add", "e0", "type", "veth", "peer", "name", s,
                      "netns", sw_});
      cmds.push_back({"-n", sw_, "link", "set", s, "master", "br0"});
      cmds.push_back({"-n", sw_, "link", "set", s, "up"});
      cmds.push_back({"-n", hosts_.back(), "addr", "add", addrs_.back() + "/24", "dev", "e0"});
      cmds.push_back({"-n", hosts_.back(), "link", "set", "e0", "up"});
      cmds.push_back({"-n", hosts_.back(), "link", "set", "lo", "up"});
    }
    for (const auto& c : cmds) {
      const std::string err = Ip(c);
      if (!err.empty()) throw std::runtime_error(err);
    }
    return {};
  }

  size_t size() const { return hosts_.size(); }
  /// Namespace name of host i (0-based).
  const std::string& ns(size_t i) const { return hosts_.at(i); }
  /// IPv4 address of host i on the bridge.
  const std::string& addr(size_t i) const { return addrs_.at(i); }
  /// The switch namespace (holds br0 and the hosts' peers s1..sN).
  const std::string& switch_ns() const { return sw_; }

  /// `ip ARGS`; "" on success, else the command and its output.
  std::string Ip(const std::vector<std::string>& args) const {
    return RunTool(IpTool(), args, dir_ / "ip.log");
  }

  /// Cuts (up = false) or restores host i's link.
  std::string SetLink(size_t i, bool up) const {
    return Ip({"-n", ns(i), "link", "set", "e0", up ? "up" : "down"});
  }

  /// `tc qdisc add dev e0 root netem delay DELAY` in host i's namespace: every packet the host
  /// sends waits DELAY (e.g. "1ms"). "" on success, else tc's message (a kernel without
  /// sch_netem says "Specified qdisc kind is unknown").
  std::string AddNetemDelay(size_t i, const std::string& delay) const {
    std::filesystem::path tc;
    for (const char* p : {"/usr/sbin/tc", "/sbin/tc", "/usr/bin/tc"}) {
      if (std::filesystem::exists(p)) tc = p;
    }
    if (tc.empty()) return "tc (iproute2) is not installed";
    return RunTool(IpTool(),
                   {"netns", "exec", ns(i), tc.string(), "qdisc", "add", "dev", "e0", "root",
                    "netem", "delay", delay},
                   dir_ / "tc.log");
  }

  /// A child spec that runs `executable args` inside host i's namespace (`ip netns exec` execs
  /// it, so the child's pid is the program's own).
  vorloop::transport::ChildSpec InHost(size_t i, const std::filesystem::path& executable,
                                       const std::vector<std::string>& args) const {
    vorloop::transport::ChildSpec spec;
    spec.executable = IpTool();
    spec.args = {"netns", "exec", ns(i), executable.string()};
    spec.args.insert(spec.args.end(), args.begin(), args.end());
    return spec;
  }

  /// Writes `base_xml` (the repo's profiles) plus a UDP-only participant profile `profile` for
  /// host i into dir/profiles_<addr>.xml: interface white list and unicast locators = the
  /// host's address, initial peers = every other host, no multicast, no shared memory, a 3 s
  /// lease announced every 100 ms. Returns the written file.
  std::filesystem::path WriteUdpProfiles(size_t i, const std::filesystem::path& base_xml,
                                         const std::string& profile = "udp_ns") const {
    std::string initial;
    for (size_t j = 0; j < size(); ++j) {
      if (j != i) initial += Locator(addr(j));
    }
    return WriteProfiles(i, base_xml, profile, "",
                         "<initialPeersList>" + initial + "</initialPeersList>",
                         "profiles_" + addr(i) + ".xml");
  }

  /// The same for Fast DDS's Discovery Server: participant profile `profile` of host i is a
  /// CLIENT of the server with id 0 (GUID prefix 44.53.00.5f.45.50.52.4f.53.49.4d.41, as
  /// `fastdds discovery -i 0` uses) at server_addr:server_port, with no initial peers: the
  /// hosts can find each other only through the server. Writes dir/profiles_ds_<addr>.xml.
  std::filesystem::path WriteDiscoveryClientProfiles(size_t i,
                                                     const std::filesystem::path& base_xml,
                                                     const std::string& server_addr,
                                                     int server_port,
                                                     const std::string& profile = "udp_ds") const {
    const std::string discovery =
        "<discoveryProtocol>CLIENT</discoveryProtocol><discoveryServersList>"
        "<RemoteServer prefix=\"44.53.00.5f.45.50.52.4f.53.49.4d.41\">"
        "<metatrafficUnicastLocatorList><locator><udpv4><address>" +
        server_addr + "</address><port>" + std::to_string(server_port) +
        "</port></udpv4></locator></metatrafficUnicastLocatorList></RemoteServer>"
        "</discoveryServersList>"
        "<clientAnnouncementPeriod><sec>0</sec><nanosec>100000000</nanosec>"
        "</clientAnnouncementPeriod>";
    // No interface white list here: with one, Fast DDS 2.9 clients on different hosts never
    // matched through the server (measured: READY timed out; without it they match at once).
    // The unicast locators still keep all traffic on the host's own address.
    return WriteProfiles(i, base_xml, profile, discovery, "", "profiles_ds_" + addr(i) + ".xml",
                         false);
  }

 private:
  static std::string Locator(const std::string& a) {
    return "<locator><udpv4><address>" + a + "</address></udpv4></locator>";
  }

  // base_xml plus transport vl_udp_ns (white list = host i's address) and participant profile
  // `profile` with `discovery` inside <discovery_config> and `peers` after the metatraffic
  // locators; written to dir/file.
  std::filesystem::path WriteProfiles(size_t i, const std::filesystem::path& base_xml,
                                      const std::string& profile, const std::string& discovery,
                                      const std::string& peers, const std::string& file,
                                      bool white_list = true) const {
    std::string xml = ReadWholeFile(base_xml);
    const std::string& own = addr(i);
    const std::string transport =
        "<transport_descriptor><transport_id>vl_udp_ns</transport_id><type>UDPv4</type>"
        "<sendBufferSize>4194304</sendBufferSize><receiveBufferSize>4194304</receiveBufferSize>"
        "<maxInitialPeersRange>4</maxInitialPeersRange>" +
        (white_list ? "<interfaceWhiteList><address>" + own + "</address></interfaceWhiteList>"
                    : std::string()) +
        "</transport_descriptor>\n";
    const std::string participant =
        "<participant profile_name=\"" + profile + "\"><rtps><builtin><discovery_config>" +
        discovery +
        "<leaseDuration><sec>3</sec><nanosec>0</nanosec></leaseDuration>"
        "<leaseAnnouncement><sec>0</sec><nanosec>100000000</nanosec></leaseAnnouncement>"
        "</discovery_config><metatrafficUnicastLocatorList>" +
        Locator(own) + "</metatrafficUnicastLocatorList>" + peers +
        "</builtin><defaultUnicastLocatorList>" + Locator(own) +
        "</defaultUnicastLocatorList><userTransports><transport_id>vl_udp_ns</transport_id>"
        "</userTransports><useBuiltinTransports>false</useBuiltinTransports></rtps>"
        "</participant>\n";
    const auto t = xml.find("</transport_descriptors>");
    if (t == std::string::npos) throw std::runtime_error("no </transport_descriptors> in profiles");
    xml.insert(t, transport);
    const auto p = xml.find("<participant ");
    if (p == std::string::npos) throw std::runtime_error("no <participant> in profiles");
    xml.insert(p, participant);
    const std::filesystem::path out = dir_ / file;
    std::ofstream(out) << xml;
    return out;
  }

  std::filesystem::path dir_;
  std::string sw_;
  std::vector<std::string> hosts_, addrs_, created_;
};

}  // namespace vorloop::testing
