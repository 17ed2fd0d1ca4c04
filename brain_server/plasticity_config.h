// YAML reading of the two plasticity parameter sets (docs/model.md §5.1, 5.2) into a NetworkSpec.
#pragma once

#include "brain_server/network_spec.h"
#include "common/config.h"

namespace vorloop::brain {

/// Reads the optional children `pf_pc` and `mf_vn` of `node` (the `plasticity` mapping, if
/// `present`) into spec->pfpc / spec->mfvn whenever a projection uses that rule (defaults =
/// docs/model.md values). Keys are the member names of PfPcParams / MfVnParams; h_ms comes from the
/// simulation.
void ReadPlasticityParams(const ConfigNode& node, bool present, NetworkSpec* spec);

}  // namespace vorloop::brain
