#include "brain_server/plasticity_config.h"

#include <stdexcept>

#include "brain_server/plasticity/plasticity.h"

namespace vorloop::brain {

namespace {
/// ConfigNode::Fail for `key` if present, else for the mapping itself (an absent key has no line).
[[noreturn]] void FailAt(const ConfigNode& n, const char* key, const std::string& message) {
  n.Fail(n.Has(key) ? std::string_view(key) : std::string_view(),
         std::string(key) + ": " + message);
}
}  // namespace

// The plasticity component is always built; kept for callers of network_spec.h.
bool PlasticityAvailable() { return true; }

void ReadPlasticityParams(const ConfigNode& node, bool present, NetworkSpec* spec) {
  // Both sets are always read and validated (absent = the defaults of docs/model.md §5.1/§5.2),
  // used or not.
  {
    auto p = std::make_shared<PfPcParams>();
    if (present && node.Has("pf_pc")) {
      const ConfigNode n = node.Child("pf_pc");
      n.Read("exponent", &p->exponent, 2, 20);
      if (p->exponent % 2 != 0) {
        n.Fail("exponent", "value " + std::to_string(p->exponent) + " must be even (2..20)");
      }
      n.Read("peak_ms", &p->peak_ms, 1e-3, 1e5);
      n.Read("a_plus", &p->a_plus, 0.0, 1e3);
      n.Read("a_minus", &p->a_minus, 0.0, 1e3);
      n.Read("w_min_nS", &p->w_min_nS, 0.0, 1e6);
      n.Read("w_max_nS", &p->w_max_nS, 0.0, 1e6);
      n.Read("counts_multiplicity", &p->counts_multiplicity);
      n.Read("emulate_luts", &p->emulate_luts);
      n.RequireAllKeysUsed();
      if (!(p->w_min_nS <= p->w_max_nS)) FailAt(n, "w_max_nS", "must be >= w_min_nS");
    }
    p->h_ms = spec->h_ms;
    try {
      p->Validate();
    } catch (const std::invalid_argument& e) {
      FailAt(node, "pf_pc", e.what());
    }
    spec->pfpc = std::move(p);
  }
  {
    auto p = std::make_shared<MfVnParams>();
    if (present && node.Has("mf_vn")) {
      const ConfigNode n = node.Child("mf_vn");
      n.Read("n_s", &p->n_s, 1e-3, 1e3);
      n.Read("tau_s_ms", &p->tau_s_ms, 1e-3, 1e5);
      n.Read("n_v", &p->n_v, 1e-3, 1e3);
      n.Read("tau_v_ms", &p->tau_v_ms, 1e-3, 1e5);
      n.Read("a_plus", &p->a_plus, 0.0, 1e3);
      n.Read("a_minus", &p->a_minus, 0.0, 1e3);
      n.Read("w_min_nS", &p->w_min_nS, 0.0, 1e6);
      n.Read("w_max_nS", &p->w_max_nS, 0.0, 1e6);
      n.Read("mfvn_pre_side_ltd", &p->mfvn_pre_side_ltd);
      n.Read("counts_multiplicity", &p->counts_multiplicity);
      n.Read("emulate_luts", &p->emulate_luts);
      n.RequireAllKeysUsed();
      if (!(p->w_min_nS <= p->w_max_nS)) FailAt(n, "w_max_nS", "must be >= w_min_nS");
    }
    p->h_ms = spec->h_ms;
    try {
      p->Validate();
    } catch (const std::invalid_argument& e) {
      FailAt(node, "mf_vn", e.what());
    }
    spec->mfvn = std::move(p);
  }
  if (present) node.RequireAllKeysUsed({"pf_pc", "mf_vn"});
}

}  // namespace vorloop::brain
