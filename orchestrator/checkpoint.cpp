#include "orchestrator/checkpoint.h"

#include <fstream>
#include <stdexcept>

#include <nlohmann/json.hpp>

#include "common/state/state_file.h"
#include "vorloop/version.h"

namespace vorloop::orchestrator {

namespace fs = std::filesystem;

const CheckpointPart* Checkpoint::Find(const std::string& n) const {
  for (const CheckpointPart& p : parts)
    if (p.name == n) return &p;
  return nullptr;
}

fs::path WriteCheckpoint(const fs::path& checkpoints_dir, const Checkpoint& cp) {
  const std::string name = "trial-" + std::to_string(cp.trial);
  const fs::path final_dir = checkpoints_dir / name;
  const fs::path tmp = checkpoints_dir / (name + ".tmp");
  std::error_code ec;
  fs::remove_all(tmp, ec);
  fs::create_directories(tmp, ec);
  if (ec) throw std::runtime_error(tmp.string() + ": cannot create: " + ec.message());
  nlohmann::json manifest = {{"format_version", kCheckpointFormatVersion},
                             {"software_version", VL_SOFTWARE_VERSION},
                             {"trial", cp.trial},
                             {"window", cp.window},
                             {"run_sha256", cp.run_sha256},
                             {"parts", nlohmann::json::array()}};
  for (const CheckpointPart& p : cp.parts) {
    const std::string file = p.name + ".state";
    state::WriteStateFile(
        tmp / file, {p.name, p.role, p.config_sha256, cp.window, VL_SOFTWARE_VERSION}, p.bytes);
    manifest["parts"].push_back({{"name", p.name},
                                 {"role", p.role},
                                 {"file", file},
                                 {"config_sha256", p.config_sha256},
                                 {"bytes", p.bytes.size()}});
  }
  const std::string text = manifest.dump(2) + "\n";
  state::WriteFileAtomically(tmp / "manifest.json",
                             {reinterpret_cast<const uint8_t*>(text.data()), text.size()});
  // Replace an older checkpoint of the same trial (a resumed run passes it again): the old one
  // is renamed away first, so at every moment one complete trial-K or trial-K.tmp exists.
  const fs::path old = checkpoints_dir / (name + ".old");
  fs::remove_all(old, ec);
  if (fs::exists(final_dir)) fs::rename(final_dir, old);
  fs::rename(tmp, final_dir);
  fs::remove_all(old, ec);
  return final_dir;
}

std::string LatestCheckpoint(const fs::path& checkpoints_dir) {
  std::error_code ec;
  int best = -1;
  for (const auto& e : fs::directory_iterator(checkpoints_dir, ec)) {
    const std::string n = e.path().filename().string();
    if (n.size() <= 6 || n.size() > 14 || n.rfind("trial-", 0) != 0 ||
        n.find_first_not_of("0123456789", 6) != std::string::npos)
      continue;  // trial-K.tmp (being written), trial-K.old (being replaced), anything else
    if (!fs::is_regular_file(e.path() / "manifest.json")) continue;
    best = std::max(best, std::stoi(n.substr(6)));
  }
  return best < 0 ? "" : "trial-" + std::to_string(best);
}

Checkpoint ReadCheckpoint(const fs::path& checkpoints_dir, const std::string& name,
                          const std::string& run_sha256,
                          const std::vector<std::string>& expected_parts) {
  const fs::path dir = checkpoints_dir / name;
  const fs::path mpath = dir / "manifest.json";
  std::ifstream is(mpath);
  if (!is) throw std::runtime_error(mpath.string() + ": missing (not a checkpoint directory)");
  nlohmann::json m;
  try {
    m = nlohmann::json::parse(is);
  } catch (const std::exception& e) {
    throw std::runtime_error(mpath.string() + ": not valid JSON: " + e.what());
  }
  const auto field = [&](const char* key) -> const nlohmann::json& {
    if (!m.contains(key)) throw std::runtime_error(mpath.string() + ": no field '" + key + "'");
    return m[key];
  };
  if (field("format_version") != kCheckpointFormatVersion)
    throw std::runtime_error(mpath.string() + ": checkpoint format version " +
                             field("format_version").dump() + ", this software reads " +
                             std::to_string(kCheckpointFormatVersion));
  if (field("software_version") != VL_SOFTWARE_VERSION)
    throw std::runtime_error(mpath.string() + ": written by " +
                             field("software_version").get<std::string>() + ", this is " +
                             VL_SOFTWARE_VERSION + " (a state is only valid for the same version)");
  if (field("run_sha256") != run_sha256)
    throw std::runtime_error(mpath.string() + ": run_sha256 " +
                             field("run_sha256").get<std::string>() + " differs from this run's " +
                             run_sha256 + " (the experiment config, seed or trial count changed)");
  Checkpoint cp;
  cp.trial = field("trial").get<int>();
  cp.window = field("window").get<uint64_t>();
  cp.run_sha256 = run_sha256;
  for (const auto& p : field("parts")) {
    CheckpointPart part;
    part.name = p.at("name").get<std::string>();
    part.role = p.at("role").get<std::string>();
    const fs::path file = dir / p.at("file").get<std::string>();
    state::StateFile f = state::ReadStateFile(file);  // magic, version, size, CRC
    if (f.header.participant != part.name || f.header.window != cp.window ||
        f.header.software_version != VL_SOFTWARE_VERSION)
      throw std::runtime_error(file.string() + ": header says participant '" +
                               f.header.participant + "', window " +
                               std::to_string(f.header.window) + ", " + f.header.software_version +
                               "; the manifest expects '" + part.name + "', window " +
                               std::to_string(cp.window) + ", " + VL_SOFTWARE_VERSION);
    if (f.header.config_sha256 != p.at("config_sha256").get<std::string>())
      throw std::runtime_error(file.string() + ": config_sha256 " + f.header.config_sha256 +
                               " differs from the manifest's");
    part.config_sha256 = f.header.config_sha256;
    part.bytes = std::move(f.payload);
    cp.parts.push_back(std::move(part));
  }
  for (const std::string& n : expected_parts)
    if (cp.Find(n) == nullptr)
      throw std::runtime_error(mpath.string() + ": no state for participant '" + n +
                               "' (expected " + (dir / (n + ".state")).string() + ")");
  return cp;
}

}  // namespace vorloop::orchestrator
