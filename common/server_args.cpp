#include "common/server_args.h"

#include <charconv>
#include <utility>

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
  if (attach) {
    std::vector<std::string> a{"--serve",
                               "--attach",
                               "--name",
                               name,
                               "--domain",
                               std::to_string(domain_id),
                               "--profiles",
                               profiles_xml.string(),
                               "--participant-profile",
                               participant_profile};
    if (!security_dir.empty()) a.insert(a.end(), {"--security", security_dir.string()});
    if (once) a.push_back("--once");
    if (idle_timeout_s > 0) a.insert(a.end(), {"--idle-timeout-s", std::to_string(idle_timeout_s)});
    return a;
  }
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
  bool idle_given = false;
  for (std::size_t i = 1; i < args.size(); ++i) {
    const std::string& flag = args[i];
    if (flag == "--attach") {
      a.attach = true;
      continue;
    }
    if (flag == "--once") {
      a.once = true;
      continue;
    }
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
      idle_given = true;
    } else if (flag == "--peer-lease-ms") {
      if (!ParseNumber(v, &a.peer_lease_ms) || a.peer_lease_ms < 1)
        return "--peer-lease-ms '" + v + "' is not a positive integer";
    } else {
      return "unknown flag '" + flag + "' in serve mode";
    }
  }
  if (a.name.empty()) return "--name is required in serve mode";
  if (a.attach) {
    // Everything about the run comes in the join handshake, from the orchestrator's host.
    for (const auto& [given, flag] :
         {std::pair{!a.config.empty(), "--config"}, std::pair{a.seed.has_value(), "--seed"},
          std::pair{!a.urdf.empty(), "--urdf"}, std::pair{!a.out_dir.empty(), "--out"},
          std::pair{a.run_id != 0, "--run-id"},
          std::pair{a.peer_lease_ms != 0, "--peer-lease-ms"}}) {
      if (given)
        return std::string(flag) +
               " is not allowed with --attach (the orchestrator sends it in the join handshake)";
    }
    if (!idle_given) a.idle_timeout_s = 0;
    if (a.profiles_xml.empty()) return "--profiles is required in serve mode";
    *out = std::move(a);
    return "";
  }
  if (a.once) return "--once needs --attach";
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
         "      `orchestrator run`, not by hand)\n"
         "  --serve --attach --name NAME --domain D --profiles FILE --participant-profile P\n"
         "          [--security DIR] [--once] [--idle-timeout-s S]\n"
         "      wait in the lobby of domain D until an orchestrator whose config lists NAME with\n"
         "      `launcher: attach` joins it, serve that run, then wait for the next one\n"
         "      (--once: exit after one run; --idle-timeout-s: exit after S s without a join;\n"
         "      SIGINT/SIGTERM: exit 0)\n";
}

}  // namespace vorloop
