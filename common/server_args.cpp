#include "common/server_args.h"

#include <charconv>

namespace vorloop {

namespace {
template <class T>
bool ParseNumber(const std::string& s, T* v) {
  const char* end = s.data() + s.size();
  auto [p, ec] = std::from_chars(s.data(), end, *v);
  return ec == std::errc() && p == end;
}
}  // namespace

std::vector<std::string> ServerArgs::ToArgs() const {
  std::vector<std::string> a{"--serve",
                             "--name",
                             name,
                             "--run-id",
                             std::to_string(run_id),
                             "--domain",
                             std::to_string(domain_id),
                             "--profiles",
                             profiles_xml.string(),
                             "--participant-profile",
                             participant_profile,
                             "--config",
                             config.string(),
                             "--idle-timeout-s",
                             std::to_string(idle_timeout_s)};
  if (seed) a.insert(a.end(), {"--seed", std::to_string(*seed)});
  if (!urdf.empty()) a.insert(a.end(), {"--urdf", urdf.string()});
  if (!out_dir.empty()) a.insert(a.end(), {"--out", out_dir.string()});
  if (!security_dir.empty()) a.insert(a.end(), {"--security", security_dir.string()});
  if (peer_lease_ms > 0) a.insert(a.end(), {"--peer-lease-ms", std::to_string(peer_lease_ms)});
  return a;
}

std::string ParseServerArgs(const std::vector<std::string>& args, ServerArgs* out) {
  ServerArgs a;
  if (args.empty() || args[0] != "--serve") return "serve mode must start with --serve";
  for (std::size_t i = 1; i < args.size(); ++i) {
    const std::string& flag = args[i];
    if (i + 1 >= args.size()) return "flag " + flag + " needs a value";
    const std::string& v = args[++i];
    if (flag == "--name") {
      a.name = v;
    } else if (flag == "--run-id") {
      if (!ParseNumber(v, &a.run_id)) return "--run-id '" + v + "' is not a non-negative integer";
    } else if (flag == "--domain") {
      if (!ParseNumber(v, &a.domain_id) || a.domain_id < 0 || a.domain_id > 232)
        return "--domain '" + v + "' is not an integer in [0, 232]";
    } else if (flag == "--profiles") {
      a.profiles_xml = v;
    } else if (flag == "--participant-profile") {
      a.participant_profile = v;
    } else if (flag == "--security") {
      if (v.empty()) return "--security needs a directory (made by scripts/make_security.sh)";
      a.security_dir = v;
    } else if (flag == "--config") {
      a.config = v;
    } else if (flag == "--seed") {
      uint64_t s = 0;
      if (!ParseNumber(v, &s)) return "--seed '" + v + "' is not a non-negative integer";
      a.seed = s;
    } else if (flag == "--urdf") {
      a.urdf = v;
    } else if (flag == "--out") {
      a.out_dir = v;
    } else if (flag == "--idle-timeout-s") {
      if (!ParseNumber(v, &a.idle_timeout_s) || a.idle_timeout_s < 1)
        return "--idle-timeout-s '" + v + "' is not a positive integer";
    } else if (flag == "--peer-lease-ms") {
      if (!ParseNumber(v, &a.peer_lease_ms) || a.peer_lease_ms < 1)
        return "--peer-lease-ms '" + v + "' is not a positive integer";
    } else {
      return "unknown flag '" + flag + "' in serve mode";
    }
  }
  if (a.name.empty()) return "--name is required in serve mode";
  if (a.config.empty()) return "--config is required in serve mode";
  if (a.profiles_xml.empty()) return "--profiles is required in serve mode";
  *out = std::move(a);
  return "";
}

const char* ServerArgsUsage() {
  return "  --serve --name NAME --run-id N --domain D --profiles FILE --participant-profile P\n"
         "          --config FILE [--seed N] [--urdf FILE] [--out DIR] [--idle-timeout-s S]\n"
         "          [--peer-lease-ms MS] [--security DIR]\n"
         "      serve windows for an orchestrator over Fast DDS (normally started by\n"
         "      `orchestrator run`, not by hand)\n";
}

}  // namespace vorloop
