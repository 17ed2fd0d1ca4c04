#include "orchestrator/recording/run_recording.h"

#include <fstream>
#include <sstream>

#include "body_server/body_config.h"
#include "common/sha256.h"
#include "vorloop/version.h"

namespace vorloop::orchestrator::recording {

namespace fs = std::filesystem;

namespace {

std::string FirstLine(const fs::path& p) {
  std::ifstream in(p);
  std::string line;
  std::getline(in, line);
  while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.pop_back();
  return line;
}

bool IsHex40(const std::string& s) {
  if (s.size() != 40) return false;
  for (char c : s)
    if (!((c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'))) return false;
  return true;
}

}  // namespace

fs::path RecordingPath(const RunOptions& options) {
  if (options.resume_from.empty()) return options.out_dir / kRecordingFile;
  return options.out_dir / ("recording-" + options.resume_from + ".mcap");
}

std::string GitRevision(const fs::path& source_dir) {
  std::error_code ec;
  fs::path git = source_dir / ".git";
  fs::path common = git;
  if (fs::is_regular_file(git, ec)) {  // a worktree: "gitdir: <dir>", refs live in commondir
    const std::string l = FirstLine(git);
    if (l.rfind("gitdir: ", 0) != 0) return "";
    git = l.substr(8);
    if (git.is_relative()) git = source_dir / git;
    common = git;
    const std::string c = FirstLine(git / "commondir");
    if (!c.empty()) common = fs::path(c).is_relative() ? git / c : fs::path(c);
  } else if (!fs::is_directory(git, ec)) {
    return "";
  }
  const std::string head = FirstLine(git / "HEAD");
  if (IsHex40(head)) return head;
  if (head.rfind("ref: ", 0) != 0) return "";
  const std::string ref = head.substr(5);
  for (const fs::path& dir : {git, common}) {
    const std::string loose = FirstLine(dir / ref);
    if (IsHex40(loose)) return loose;
  }
  std::ifstream packed(common / "packed-refs");
  std::string line;
  while (std::getline(packed, line))
    if (line.size() > 41 && line.compare(41, std::string::npos, ref) == 0 &&
        IsHex40(line.substr(0, 40)))
      return line.substr(0, 40);
  return "";
}

std::unique_ptr<Recorder> StartRecording(const ExperimentConfig& config, const RunOptions& options,
                                         const LinkSet& links, uint64_t run_id) {
  auto rec = std::make_unique<Recorder>(RecordingPath(options), links.links(), config.window_ns);
  Provenance p;
  p.command_line = options.command_line;
  p.experiment_config = config.file;
  p.values["experiment"] = config.name;
  p.values["kind"] = config.kind;
  p.values["seed"] = std::to_string(config.seed);
  p.values["trials"] = std::to_string(config.trials);
  p.values["windows_per_trial"] = std::to_string(config.windows_per_trial);
  p.values["window_ns"] = std::to_string(config.window_ns);
  p.values["run_id"] = std::to_string(run_id);
  p.values["first_window"] = std::to_string(links.next_window());
  if (!options.resume_from.empty()) p.values["resumed_from"] = options.resume_from;
  p.values["experiment_config_sha256"] = Sha256OfFile(config.file);
  p.values["software_version"] = VL_SOFTWARE_VERSION;
  p.values["compiler"] = __VERSION__;
  p.values["fast_dds"] = "2.9 (Debian)";
  p.values["simbody"] = "3.7 (Debian)";
  if (!options.git_revision.empty()) p.values["git_revision"] = options.git_revision;
  for (const PluginSpec& s : config.plugins) {
    const std::string k = "plugin." + s.name;
    p.values[k + ".library"] = s.library.string();
    p.values[k + ".sha256"] = Sha256OfFile(s.library);
    p.values[k + ".params"] = s.params_yaml;
  }
  for (std::size_t i = 0; i < config.participants.size(); ++i) {
    const ParticipantSpec& s = config.participants[i];
    const std::string k = "participant." + s.name;
    p.values[k + ".role"] = s.role;
    p.values[k + ".launcher"] = s.launcher;
    p.values[k + ".link"] = s.link;
    p.values[k + ".config_sha256"] = links.links()[i]->config_sha256();
    p.files.push_back({"participants/" + s.name + "/" + s.config.filename().string(), s.config});
    if (s.role == "body") {
      const fs::path urdf = s.urdf.empty() ? body::LoadBodyConfigFile(s.config).urdf : s.urdf;
      p.values[k + ".urdf_sha256"] = Sha256OfFile(urdf);
      p.files.push_back({"participants/" + s.name + "/" + urdf.filename().string(), urdf});
    }
    if (s.role == "brain") p.values[k + ".seed"] = std::to_string(config.seed);
  }
  rec->AddProvenance(p);
  return rec;
}

}  // namespace vorloop::orchestrator::recording
