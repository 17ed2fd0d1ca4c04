#include "orchestrator/experiment_config.h"

#include <set>

#include "common/config.h"
#include "common/transport/cpu_placement.h"

namespace vorloop::orchestrator {

namespace {
namespace fs = std::filesystem;

fs::path Resolve(const fs::path& base_dir, const std::string& p) {
  const fs::path path(p);
  return fs::weakly_canonical(path.is_absolute() ? path : base_dir / path);
}

fs::path RequireFile(const ConfigNode& node, std::string_view key, const fs::path& base_dir) {
  const fs::path p = Resolve(base_dir, node.RequireString(key));
  if (!fs::is_regular_file(p)) node.Fail(key, "file '" + p.string() + "' does not exist");
  return p;
}

ParticipantSpec ReadParticipant(const ConfigNode& p, const fs::path& dir) {
  ParticipantSpec s;
  s.name = p.RequireString("name");
  s.where = p.file() + ":" + std::to_string(p.line());
  if (s.name.empty() || s.name.find_first_of("/ \t") != std::string::npos)
    p.Fail("name", "'" + s.name + "' is not a valid participant name (non-empty, no '/' or blank)");
  if (!p.Has("role")) p.Fail("role", "missing; expected brain or body");
  p.ReadChoice("role", &s.role, {"brain", "body"});
  s.config = RequireFile(p, "config", dir);
  if (p.Has("urdf")) {
    if (s.role != "body") p.Fail("urdf", "only a body participant has a URDF");
    s.urdf = RequireFile(p, "urdf", dir);
  }
  p.ReadChoice("launcher", &s.launcher, {"local", "in-process", "attach", "ssh"});
  if (p.Has("link")) p.ReadChoice("link", &s.link, {"dds", "in-process"});
  const bool remote = s.launcher == "attach" || s.launcher == "ssh";
  if (p.Has("host")) {
    if (!remote) p.Fail("host", "only a participant with launcher attach or ssh has a host");
    p.Read("host", &s.host);
    if (s.host.empty() || s.host.find_first_of(" \t") != std::string::npos)
      p.Fail("host", "'" + s.host + "' is not a host name (non-empty, no blank)");
  }
  if (s.launcher == "ssh" && s.host.empty())
    p.Fail("host", "missing; launcher ssh needs the ssh destination (host name or address)");
  if (p.Has("ssh")) {
    if (s.launcher != "ssh") p.Fail("ssh", "only a participant with launcher ssh has ssh settings");
    const ConfigNode n = p.Child("ssh");
    s.ssh.where = n.file() + ":" + std::to_string(n.line());
    n.Read("user", &s.ssh.user);
    n.Read("port", &s.ssh.port, 1, 65535);
    if (n.Has("identity_file")) s.ssh.identity_file = RequireFile(n, "identity_file", dir);
    if (n.Has("known_hosts")) s.ssh.known_hosts = RequireFile(n, "known_hosts", dir);
    n.Read("bin_dir", &s.ssh.bin_dir);
    n.Read("profiles_xml", &s.ssh.profiles_xml);
    n.Read("participant_profile", &s.ssh.participant_profile);
    n.RequireAllKeysUsed();
  }
  p.RequireAllKeysUsed();
  return s;
}
}  // namespace

const ParticipantSpec* ExperimentConfig::Find(const std::string& n) const {
  for (const ParticipantSpec& p : participants)
    if (p.name == n) return &p;
  return nullptr;
}

ExperimentConfig LoadExperimentConfig(const fs::path& file, const fs::path& plugin_dir) {
  const ConfigNode root = ConfigNode::LoadFile(file);
  ExperimentConfig c;
  c.file = fs::weakly_canonical(file);
  const fs::path dir = c.file.parent_path();

  const ConfigNode exp = root.Child("experiment");
  exp.Read("name", &c.name);
  exp.ReadChoice("kind", &c.kind, {"rvor", "tracking"});
  exp.Read("seed", &c.seed);
  exp.Read("trials", &c.trials, 1, 100000);
  exp.Read("windows_per_trial", &c.windows_per_trial, 1, 1000000);
  int64_t window_us = c.window_ns / 1000;
  exp.Read("window_us", &window_us, 500, 1000000);
  c.window_ns = window_us * 1000;
  exp.Read("stimulus_hz", &c.stimulus_hz, 1e-3, 1000.0);
  exp.RequireAllKeysUsed();

  for (const char* old : {"brain", "body"})
    if (root.Has(old))
      root.Fail(old,
                "the brain and body are listed under 'participants:' (name, role, config, "
                "launcher), see configs/experiments/rvor.yaml");
  std::set<std::string> names;
  for (const ConfigNode& p : root.Sequence("participants")) {
    ParticipantSpec s = ReadParticipant(p, dir);
    if (!names.insert(s.name).second)
      p.Fail("name", "participant '" + s.name + "' is listed twice");
    c.participants.push_back(std::move(s));
  }
  if (c.participants.empty())
    root.Fail("participants", "at least one participant (brain, body) must be listed");

  if (root.Has("transport")) {
    const ConfigNode t = root.Child("transport");
    if (t.Has("mode"))
      t.Fail("mode",
             "was replaced by 'launcher: in-process' on each participant (or the "
             "--in-process flag)");
    // Any <participant> profile of profiles_xml: across hosts each host has its own (e.g. a UDP
    // profile with its address and its peers); a name the file lacks is refused when the DDS
    // participant is created, naming the file.
    t.Read("participant_profile", &c.dds_profile);
    if (c.dds_profile.empty() || c.dds_profile.find_first_of(" \t") != std::string::npos)
      t.Fail("participant_profile",
             "'" + c.dds_profile + "' is not a profile name (e.g. shm or udp_loopback)");
    std::string xml = "../dds/vorloop_profiles.xml";
    t.Read("profiles_xml", &xml);
    c.dds_profiles_xml = Resolve(dir, xml);
    if (!fs::is_regular_file(c.dds_profiles_xml))
      t.Fail("profiles_xml", "file '" + c.dds_profiles_xml.string() + "' does not exist");
    t.Read("domain_id", &c.domain_id, -1, 232);
    if (t.Has("security")) {
      std::string sec;
      t.Read("security", &sec);
      if (sec.empty())
        t.Fail("security", "is empty: expected the directory made by scripts/make_security.sh");
      c.dds_security_dir = Resolve(dir, sec);
      if (!fs::is_directory(c.dds_security_dir))
        t.Fail("security", "directory '" + c.dds_security_dir.string() +
                               "' does not exist (make it with scripts/make_security.sh)");
    }
    t.Read("barrier_timeout_ms", &c.barrier_timeout_ms, 10, 600000);
    t.Read("startup_timeout_ms", &c.startup_timeout_ms, 100, 600000);
    if (t.Has("server_idle_timeout_s")) {
      t.Read("server_idle_timeout_s", &c.server_idle_timeout_s, 2, 86400);
      if (c.server_idle_timeout_s * 1000 < c.barrier_timeout_ms + 1000)
        t.Fail("server_idle_timeout_s",
               std::to_string(c.server_idle_timeout_s) +
                   " s is too short: expected at least the barrier timeout (" +
                   std::to_string(c.barrier_timeout_ms) +
                   " ms) + 1 s, else a server that waits "
                   "for a slow one ends by itself");
    }
    t.RequireAllKeysUsed();
  } else {
    c.dds_profiles_xml = Resolve(dir, "../dds/vorloop_profiles.xml");
  }
  for (ParticipantSpec& p : c.participants) {
    if (p.link.empty()) p.link = p.launcher == "in-process" ? "in-process" : "dds";
    if ((p.launcher == "in-process") != (p.link == "in-process"))
      throw ConfigError(p.where + ": participant '" + p.name + "': launcher '" + p.launcher +
                        "' with link '" + p.link +
                        "': an in-process participant has an in-process link, a process a DDS "
                        "link");
  }

  for (const ConfigNode& p : root.Sequence("transfer_functions")) {
    PluginSpec spec;
    spec.name = p.RequireString("plugin");
    spec.where = p.file() + ":" + std::to_string(p.line());
    // Plugins are named by `plugin` in bindings, messages and checkpoint states: a second entry of
    // the same plugin would be ambiguous there (issue 11, defect 8).
    for (const PluginSpec& earlier : c.plugins)
      if (earlier.name == spec.name)
        throw ConfigError(spec.where + ": plugin '" + spec.name + "' is listed twice (first at " +
                          earlier.where + "); each plugin may appear once");
    std::string lib;
    p.Read("library", &lib);
    if (lib.empty())
      spec.library = plugin_dir / ("libvl_tf_" + spec.name + ".so");
    else
      spec.library = Resolve(dir, lib);
    spec.params_yaml = p.SubtreeYaml("params");
    if (p.Has("bind")) {
      const ConfigNode b = p.Child("bind");
      for (const std::string& port : b.Keys()) {
        const std::string to = b.RequireString(port);
        spec.bind[port] = to;
      }
      b.RequireAllKeysUsed();
    }
    p.RequireAllKeysUsed();
    for (const auto& [port, to] : spec.bind)
      if (c.Find(to) == nullptr)
        throw ConfigError(spec.where + ": plugin '" + spec.name + "': bind." + port +
                          " names participant '" + to + "', which is not listed");
    c.plugins.push_back(std::move(spec));
  }
  if (c.plugins.empty())
    root.Fail("transfer_functions", "at least one transfer-function plugin must be listed");

  if (root.Has("signals")) {
    const ConfigNode sig = root.Child("signals");
    sig.Read("head_joint", &c.head_joint);
    sig.Read("eye_joint", &c.eye_joint);
    sig.Read("agonist_readout", &c.agonist_readout);
    sig.Read("antagonist_readout", &c.antagonist_readout);
    sig.Read("mf_device", &c.mf_device);
    sig.Read("cf_device", &c.cf_device);
    sig.Read("tracking_joint", &c.tracking_joint);
    sig.RequireAllKeysUsed();
  }
  if (root.Has("outputs")) {
    const ConfigNode o = root.Child("outputs");
    o.Read("spikes", &c.write_spikes);
    o.Read("figures", &c.draw_figures);
    o.RequireAllKeysUsed();
  }
  if (root.Has("placement")) {
    const ConfigNode pl = root.Child("placement");
    c.placement_where = pl.file() + ":" + std::to_string(pl.line());
    for (const std::string& name : pl.Keys()) {
      ParticipantSpec* who = nullptr;
      if (name != "orchestrator") {
        for (ParticipantSpec& p : c.participants)
          if (p.name == name) who = &p;
        if (who == nullptr)
          pl.Fail(name, "names no participant (expected 'orchestrator' or a participant's name)");
        if (who->launcher != "local")
          pl.Fail(name, "participant '" + name + "' has launcher " + who->launcher +
                            ": only the orchestrator and launcher-local participants are placed");
      }
      std::string text;
      pl.Read(name, &text);
      std::vector<int> cpus;
      const std::string error = transport::ParseCpuList(text, &cpus);
      if (!error.empty()) pl.Fail(name, error);
      (who != nullptr ? who->cpus : c.orchestrator_cpus) = std::move(cpus);
    }
  }
  root.RequireAllKeysUsed();
  return c;
}

}  // namespace vorloop::orchestrator
