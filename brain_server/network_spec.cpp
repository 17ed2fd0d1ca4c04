#include "brain_server/network_spec.h"

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <set>

#include "brain_server/plasticity_config.h"

namespace vorloop::brain {

namespace {

/// ConfigNode::Fail for `key` if present, else for the mapping itself (an absent key has no line).
[[noreturn]] void FailAt(const ConfigNode& n, const char* key, const std::string& message) {
  n.Fail(n.Has(key) ? std::string_view(key) : std::string_view(),
         std::string(key) + ": " + message);
}

void ReadLifParams(const ConfigNode& n, LifParams* p) {
  n.Read("C_m_pF", &p->C_m_pF, 1e-9, 1e9);
  n.Read("g_L_nS", &p->g_L_nS, 1e-12, 1e9);
  n.Read("E_L_mV", &p->E_L_mV, -200.0, 200.0);
  n.Read("V_th_mV", &p->V_th_mV, -200.0, 200.0);
  n.Read("V_reset_mV", &p->V_reset_mV, -200.0, 200.0);
  n.Read("t_ref_ms", &p->t_ref_ms, 0.0, 1e4);
  n.Read("I_e_pA", &p->I_e_pA, -1e9, 1e9);
  n.Read("E_ex_mV", &p->E_ex_mV, -200.0, 200.0);
  n.Read("E_in_mV", &p->E_in_mV, -200.0, 200.0);
  n.Read("E_3_mV", &p->E_3_mV, -200.0, 200.0);
  n.Read("tau_ex_ms", &p->tau_ex_ms, 1e-6, 1e6);
  n.Read("tau_in_ms", &p->tau_in_ms, 1e-6, 1e6);
  n.Read("tau_3_ms", &p->tau_3_ms, 1e-6, 1e6);
  n.Read("V_init_mV", &p->V_init_mV, -200.0, 200.0);
  n.RequireAllKeysUsed();
  if (!(p->V_reset_mV < p->V_th_mV)) {
    FailAt(n, "V_reset_mV",
           "value " + std::to_string(p->V_reset_mV) + " must be below V_th_mV (" +
               std::to_string(p->V_th_mV) + ")");
  }
}

int PopulationIndex(const NetworkSpec& spec, const ConfigNode& n, const char* key) {
  const std::string name = n.RequireString(key);
  const int p = spec.FindPopulation(name);
  if (p < 0) {
    std::string known;
    for (const auto& ps : spec.populations) known += (known.empty() ? "" : ", ") + ps.name;
    n.Fail(key, "unknown population '" + name + "'; known: " + known);
  }
  return p;
}

/// Reads either `<scalar_key>: x` (constant) or `<uniform_key>: [lo, hi]` (U[lo, hi)).
void ReadValueOrUniform(const ConfigNode& n, const char* scalar_key, const char* uniform_key,
                        double lo_bound, double hi_bound, double* lo, double* hi) {
  const bool has_scalar = n.Has(scalar_key);
  const bool has_uniform = n.Has(uniform_key);
  if (has_scalar == has_uniform) {
    // Fail() on an absent key cannot name its line: point at the mapping instead.
    n.Fail(has_scalar ? std::string_view(scalar_key) : std::string_view(),
           std::string("give exactly one of '") + scalar_key + "' (constant) or '" + uniform_key +
               "' ([lo, hi], uniform)");
  }
  if (has_scalar) {
    double v = 0.0;
    n.Read(scalar_key, &v, lo_bound, hi_bound);
    *lo = *hi = v;
    return;
  }
  std::vector<double> v;
  n.Read(uniform_key, &v, lo_bound, hi_bound);
  if (v.size() != 2 || !(v[0] < v[1])) {
    n.Fail(uniform_key, "expected [lo, hi] with lo < hi");
  }
  *lo = v[0];
  *hi = v[1];
}

}  // namespace

int NetworkSpec::FindPopulation(const std::string& name) const {
  for (size_t p = 0; p < populations.size(); ++p) {
    if (populations[p].name == name) return static_cast<int>(p);
  }
  return -1;
}

NetworkSpec ReadNetworkSpec(const ConfigNode& root) {
  NetworkSpec spec;
  if (root.Has("simulation")) {
    const ConfigNode sim = root.Child("simulation");
    sim.Read("h_ms", &spec.h_ms, 1e-3, 10.0);
    sim.Read("steps_per_window", &spec.steps_per_window, 1, 100000);
    sim.Read("substeps", &spec.substeps, 1, 1000);
    sim.Read("threads", &spec.threads, 1, 16);
    sim.Read("seed", &spec.seed);
    sim.RequireAllKeysUsed();
  }

  std::set<std::string> names;
  for (const ConfigNode& n : root.Sequence("populations")) {
    PopulationSpec ps;
    ps.name = n.RequireString("name");
    if (!names.insert(ps.name).second) n.Fail("name", "duplicate population '" + ps.name + "'");
    const std::string model = n.RequireString("model");
    if (!ParseNeuronModel(model, &ps.model)) {
      n.Fail("model",
             "value '" + model +
                 "' is not one of parrot, iaf_cond_alpha, iaf_cond_exp_cs, iaf_cond_exp_cos");
    }
    ps.size = static_cast<int>(n.RequireInt("size", 1, 1000000));
    ps.params = DefaultLifParams(ps.model);
    if (n.Has("params")) {
      if (ps.model == NeuronModel::kParrot) n.Fail("params", "parrot neurons have no parameters");
      ReadLifParams(n.Child("params"), &ps.params);
    }
    n.RequireAllKeysUsed();
    spec.populations.push_back(ps);
  }
  if (spec.populations.empty()) FailAt(root, "populations", "at least one population is required");
  if (spec.populations.size() > 65535) root.Fail("populations", "at most 65535 populations");

  const bool have_plasticity = root.Has("plasticity");
  ConfigNode plasticity_node = have_plasticity ? root.Child("plasticity") : root;

  for (const ConfigNode& n : root.Sequence("projections")) {
    ProjectionSpec pr;
    pr.name = n.RequireString("name");
    pr.pre = PopulationIndex(spec, n, "pre");
    pr.post = PopulationIndex(spec, n, "post");
    std::string rule = "one_to_one";
    n.ReadChoice("connect", &rule,
                 {"one_to_one", "all_to_all", "mf_window", "goc_window", "fixed_indegree"});
    pr.rule = rule == "one_to_one"   ? ConnectRule::kOneToOne
              : rule == "all_to_all" ? ConnectRule::kAllToAll
              : rule == "mf_window"  ? ConnectRule::kMfWindow
              : rule == "goc_window" ? ConnectRule::kGocWindow
                                     : ConnectRule::kFixedIndegree;
    const int n_pre = spec.populations[static_cast<size_t>(pr.pre)].size;
    if (pr.rule == ConnectRule::kFixedIndegree) {
      // Without multapses a post neuron can receive each pre neuron once.
      pr.indegree = static_cast<int>(n.RequireInt("indegree", 1, n_pre));
    } else if (n.Has("indegree")) {
      n.Fail("indegree", "only for connect: fixed_indegree (connect is '" + rule + "')");
    }
    if (n.Has("window")) {
      const ConfigNode w = n.Child("window");
      w.Read("block", &pr.window.block, 1, 1000000);
      w.Read("flank", &pr.window.flank, 0, 1000000);
      w.Read("connect_mf0_to_grc", &pr.window.connect_mf0_to_grc);
      w.RequireAllKeysUsed();
    }
    std::string receptor = "excitatory";
    n.ReadChoice("receptor", &receptor, {"excitatory", "inhibitory", "port3"});
    pr.channel = receptor == "excitatory"   ? Channel::kEx
                 : receptor == "inhibitory" ? Channel::kIn
                                            : Channel::kThird;
    const NeuronModel post_model = spec.populations[static_cast<size_t>(pr.post)].model;
    if (pr.channel == Channel::kThird && post_model != NeuronModel::kIafCondExpCs &&
        post_model != NeuronModel::kIafCondExpCos) {
      n.Fail("receptor", "'port3' needs an iaf_cond_exp_cs or iaf_cond_exp_cos target, '" +
                             spec.populations[static_cast<size_t>(pr.post)].name + "' is " +
                             NeuronModelName(post_model));
    }
    if (post_model == NeuronModel::kParrot && pr.channel != Channel::kEx) {
      n.Fail("receptor", "a parrot target takes only 'excitatory' events");
    }
    if (pr.rule == ConnectRule::kOneToOne &&
        spec.populations[static_cast<size_t>(pr.pre)].size !=
            spec.populations[static_cast<size_t>(pr.post)].size) {
      n.Fail("connect", "one_to_one needs populations of equal size");
    }
    if (pr.rule == ConnectRule::kAllToAll) {
      // The synapses are stored (CSR, 32-bit offsets): refuse what cannot be stored here with the
      // names and the memory it needs instead of a bare std::bad_alloc (issue 11, defect 9).
      const PopulationSpec& a = spec.populations[static_cast<size_t>(pr.pre)];
      const PopulationSpec& b = spec.populations[static_cast<size_t>(pr.post)];
      const double synapses = static_cast<double>(a.size) * static_cast<double>(b.size);
      constexpr double kBytesPerSynapse = 16.0;  // post index, weight, delay and padding
      const double need_gib = synapses * kBytesPerSynapse / (1024.0 * 1024.0 * 1024.0);
      const double have_gib = static_cast<double>(sysconf(_SC_PHYS_PAGES)) *
                              static_cast<double>(sysconf(_SC_PAGE_SIZE)) /
                              (1024.0 * 1024.0 * 1024.0);
      char text[300];
      std::snprintf(text, sizeof text,
                    "all_to_all from '%s' (%d) to '%s' (%d) is %.3g synapses, about %.1f GiB",
                    a.name.c_str(), a.size, b.name.c_str(), b.size, synapses, need_gib);
      if (synapses > 2147483647.0) {
        n.Fail("connect", std::string(text) + "; a projection holds at most 2^31 - 1 synapses");
      }
      if (need_gib > have_gib) {
        char more[80];
        std::snprintf(more, sizeof more, "; this machine has %.1f GiB", have_gib);
        n.Fail("connect", std::string(text) + more);
      }
    }
    ReadValueOrUniform(n, "weight_nS", "weight_uniform_nS", 0.0, 1e6, &pr.weight_lo_nS,
                       &pr.weight_hi_nS);
    ReadValueOrUniform(n, "delay_ms", "delay_uniform_ms", spec.h_ms * 0.5, 16000.0, &pr.delay_lo_ms,
                       &pr.delay_hi_ms);
    if (std::floor(pr.delay_lo_ms / spec.h_ms + 0.5) < 1) {
      n.Fail(n.Has("delay_ms") ? "delay_ms" : "delay_uniform_ms",
             "value " + std::to_string(pr.delay_lo_ms) +
                 " rounds to 0 steps; minimum delay is h = " + std::to_string(spec.h_ms) + " ms");
    }
    std::string plastic = "none";
    n.ReadChoice("plasticity", &plastic, {"none", "pf_pc", "mf_vn"});
    pr.plasticity = plastic == "none"    ? PlasticityKind::kNone
                    : plastic == "pf_pc" ? PlasticityKind::kPfPc
                                         : PlasticityKind::kMfVn;
    if (pr.plasticity != PlasticityKind::kNone) {
      if (!PlasticityAvailable()) {
        n.Fail("plasticity",
               "value '" + plastic + "' needs the plasticity component, which this build lacks");
      }
      if (pr.weight_lo_nS != pr.weight_hi_nS || pr.delay_lo_ms != pr.delay_hi_ms) {
        n.Fail("plasticity", "plastic projections need a constant weight_nS and delay_ms");
      }
    }
    n.RequireAllKeysUsed();
    spec.projections.push_back(pr);
  }
  ReadPlasticityParams(plasticity_node, have_plasticity, &spec);

  if (root.Has("devices")) {
    const ConfigNode dev = root.Child("devices");
    for (const ConfigNode& n : dev.Sequence("poisson")) {
      PoissonSpec ps;
      ps.name = n.RequireString("name");
      ps.target = PopulationIndex(spec, n, "target");
      if (spec.populations[static_cast<size_t>(ps.target)].model != NeuronModel::kParrot) {
        n.Fail("target", "Poisson devices drive parrot populations only");
      }
      n.Read("relay_delay_ms", &ps.relay_delay_ms, spec.h_ms, 16000.0);
      n.Read("delay_ms", &ps.delay_ms, spec.h_ms, 16000.0);
      n.RequireAllKeysUsed();
      spec.poisson.push_back(ps);
    }
    for (const ConfigNode& n : dev.Sequence("readouts")) {
      ReadoutSpec rs;
      rs.name = n.RequireString("name");
      rs.source = PopulationIndex(spec, n, "source");
      const int size = spec.populations[static_cast<size_t>(rs.source)].size;
      rs.to = size;
      n.Read("from", &rs.from, 0, size - 1);
      n.Read("to", &rs.to, rs.from + 1, size);
      n.Read("k_rate", &rs.k_rate, 0.0, 1e6);
      n.Read("unit_weight_pA", &rs.unit_weight_pA, 0.0, 1e9);
      n.Read("tau_rise_ms", &rs.tau_rise_ms, 1e-3, 1e6);
      n.Read("tau_fall_ms", &rs.tau_fall_ms, 1e-3, 1e6);
      n.Read("C_m_pF", &rs.C_m_pF, 1e-6, 1e12);
      n.Read("delay_ms", &rs.delay_ms, spec.h_ms, 16000.0);
      if (rs.tau_rise_ms == rs.tau_fall_ms)
        FailAt(n, "tau_fall_ms", "must differ from tau_rise_ms");
      n.RequireAllKeysUsed();
      spec.readouts.push_back(rs);
    }
    dev.RequireAllKeysUsed();
  }
  root.RequireAllKeysUsed();
  return spec;
}

NetworkSpec LoadNetworkSpec(const std::filesystem::path& file) {
  return ReadNetworkSpec(ConfigNode::LoadFile(file));
}

}  // namespace vorloop::brain
