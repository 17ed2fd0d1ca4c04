#include "orchestrator/experiment_config.h"

#include "common/config.h"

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
}  // namespace

ExperimentConfig LoadExperimentConfig(const fs::path& file, const fs::path& plugin_dir) {
  const ConfigNode root = ConfigNode::LoadFile(file);
  ExperimentConfig c;
  c.file = fs::weakly_canonical(file);
  const fs::path dir = c.file.parent_path();

  const ConfigNode exp = root.Child("experiment");
  exp.Read("name", &c.name);
  exp.Read("seed", &c.seed);
  exp.Read("trials", &c.trials, 1, 100000);
  exp.Read("windows_per_trial", &c.windows_per_trial, 1, 1000000);
  int64_t window_us = c.window_ns / 1000;
  exp.Read("window_us", &window_us, 500, 1000000);
  c.window_ns = window_us * 1000;
  exp.Read("stimulus_hz", &c.stimulus_hz, 1e-3, 1000.0);
  exp.RequireAllKeysUsed();

  const ConfigNode brain = root.Child("brain");
  c.brain_config = RequireFile(brain, "config", dir);
  brain.RequireAllKeysUsed();

  const ConfigNode body = root.Child("body");
  c.body_config = RequireFile(body, "config", dir);
  if (body.Has("urdf")) c.body_urdf = RequireFile(body, "urdf", dir);  // else the config's
  body.RequireAllKeysUsed();

  if (root.Has("transport")) {
    const ConfigNode t = root.Child("transport");
    t.ReadChoice("mode", &c.transport, {"dds", "in-process"});
    t.ReadChoice("participant_profile", &c.dds_profile, {"shm", "udp_loopback"});
    std::string xml = "../dds/vorloop_profiles.xml";
    t.Read("profiles_xml", &xml);
    c.dds_profiles_xml = Resolve(dir, xml);
    if (!fs::is_regular_file(c.dds_profiles_xml))
      t.Fail("profiles_xml", "file '" + c.dds_profiles_xml.string() + "' does not exist");
    t.Read("domain_id", &c.domain_id, -1, 232);
    t.Read("barrier_timeout_ms", &c.barrier_timeout_ms, 10, 600000);
    t.Read("startup_timeout_ms", &c.startup_timeout_ms, 100, 600000);
    t.RequireAllKeysUsed();
  } else {
    c.dds_profiles_xml = Resolve(dir, "../dds/vorloop_profiles.xml");
  }

  for (const ConfigNode& p : root.Sequence("transfer_functions")) {
    PluginSpec spec;
    spec.name = p.RequireString("plugin");
    spec.where = p.file() + ":" + std::to_string(p.line());
    std::string lib;
    p.Read("library", &lib);
    if (lib.empty())
      spec.library = plugin_dir / ("libvl_tf_" + spec.name + ".so");
    else
      spec.library = Resolve(dir, lib);
    spec.params_yaml = p.SubtreeYaml("params");
    p.RequireAllKeysUsed();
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
    sig.RequireAllKeysUsed();
  }
  if (root.Has("outputs")) {
    const ConfigNode o = root.Child("outputs");
    o.Read("spikes", &c.write_spikes);
    o.Read("figures", &c.draw_figures);
    o.RequireAllKeysUsed();
  }
  root.RequireAllKeysUsed();
  return c;
}

}  // namespace vorloop::orchestrator
