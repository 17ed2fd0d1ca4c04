#include "body_server/offline.h"

#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <sstream>
#include <stdexcept>
#include <string_view>

#include "common/checked_io.h"
#include "transfer_functions/vor_tfs.h"

namespace vorloop::body {
namespace {

constexpr char kUsage[] =
    "usage: body_server --offline --urdf FILE.urdf --config FILE.yaml\n"
    "                   (--commands FILE.csv | --drive head-sine [--commands EYES.csv])\n"
    "                   [--windows N] --out DIR\n"
    "  --commands  rows 'window,joint,mode,value' (mode: position|velocity|effort), held until\n"
    "              the next command for that joint\n"
    "  --drive head-sine  neck_yaw follows the head twist of docs/model.md §6.1 (closed loop\n"
    "              on the sampled neck_yaw angle); other joints from --commands or held\n"
    "  --windows   number of 10 ms windows (default 6000 = 60 s)\n"
    "  --urdf      overrides the config's 'urdf:'\n";

std::string Trim(std::string_view s) {
  const auto b = s.find_first_not_of(" \t\r");
  if (b == std::string_view::npos) return {};
  const auto e = s.find_last_not_of(" \t\r");
  return std::string(s.substr(b, e - b + 1));
}

struct Options {
  std::filesystem::path urdf, config, commands, out;
  std::string drive;
  int64_t windows{6000};
};

Options ParseArgs(int argc, char** argv) {
  Options o;
  bool offline = false;
  for (int i = 1; i < argc; ++i) {
    const std::string_view a = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) throw std::runtime_error("option " + std::string(a) + " needs a value");
      return argv[++i];
    };
    if (a == "--offline") {
      offline = true;
    } else if (a == "--urdf") {
      o.urdf = value();
    } else if (a == "--config") {
      o.config = value();
    } else if (a == "--commands") {
      o.commands = value();
    } else if (a == "--out") {
      o.out = value();
    } else if (a == "--drive") {
      o.drive = value();
      if (o.drive != "head-sine") {
        throw std::runtime_error("--drive '" + o.drive + "': expected 'head-sine'");
      }
    } else if (a == "--windows") {
      const std::string v = value();
      char* end = nullptr;
      o.windows = std::strtoll(v.c_str(), &end, 10);
      if (end == v.c_str() || *end != '\0' || o.windows < 1 || o.windows > 100'000'000) {
        throw std::runtime_error("--windows '" + v + "': expected an integer in [1, 100000000]");
      }
    } else if (a == "--help" || a == "-h") {
      std::cout << kUsage;
      std::exit(0);
    } else {
      throw std::runtime_error("unknown option '" + std::string(a) + "'");
    }
  }
  if (!offline) {
    throw std::runtime_error(
        "no mode: give --offline (run the plant alone, options below) or --serve (answer an "
        "orchestrator over DDS, see body_server --serve --help)");
  }
  if (o.config.empty()) throw std::runtime_error("--config is required");
  if (o.out.empty()) throw std::runtime_error("--out is required");
  if (o.commands.empty() && o.drive.empty()) {
    throw std::runtime_error("give --commands FILE.csv and/or --drive head-sine");
  }
  return o;
}

// Peak-to-peak/2 of x over the rows of the last whole seconds (at least 1 s skipped), a plain
// amplitude estimate for the summary.
double Amplitude(const std::vector<double>& x, int64_t windows_per_s) {
  const int64_t n = static_cast<int64_t>(x.size());
  if (n < 2 * windows_per_s) return std::nan("");
  const int64_t from = n - ((n / windows_per_s) - 1) * windows_per_s;
  double lo = x[from], hi = x[from];
  for (int64_t i = from; i < n; ++i) {
    lo = std::min(lo, x[i]);
    hi = std::max(hi, x[i]);
  }
  return (hi - lo) / 2;
}

std::string JsonNumber(double x) {
  if (!std::isfinite(x)) return "null";
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.9g", x);
  return buf;
}

std::string JsonString(const std::string& s) {
  std::string out = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') out += '\\';
    out += c;
  }
  return out + "\"";
}

}  // namespace

std::vector<TimedCommand> ReadCommandCsv(const std::filesystem::path& file,
                                         const BodyPlant& plant) {
  if (std::filesystem::is_directory(file)) {
    throw std::runtime_error(file.string() + ": is a directory; --commands needs a CSV file");
  }
  std::ifstream in(file);
  if (!in) throw std::runtime_error(file.string() + ": cannot open command CSV");
  std::vector<TimedCommand> out;
  std::string line;
  for (int line_no = 1; std::getline(in, line); ++line_no) {
    const std::string where = file.string() + ":" + std::to_string(line_no) + ": ";
    const std::string trimmed = Trim(line);
    if (trimmed.empty() || trimmed[0] == '#') continue;
    std::vector<std::string> f;
    std::stringstream ss(trimmed);
    for (std::string cell; std::getline(ss, cell, ',');) f.push_back(Trim(cell));
    if (f.size() != 4) {
      throw std::runtime_error(where + "expected 4 fields 'window,joint,mode,value', got " +
                               std::to_string(f.size()));
    }
    if (out.empty() && f[0] == "window") continue;  // header
    TimedCommand c;
    char* end = nullptr;
    errno = 0;
    c.window = std::strtoll(f[0].c_str(), &end, 10);
    if (end == f[0].c_str() || *end != '\0' || c.window < 0 || errno == ERANGE) {
      throw std::runtime_error(where + "field 'window': '" + f[0] +
                               "' is not a non-negative integer");
    }
    if (!out.empty() && c.window < out.back().window) {
      throw std::runtime_error(where + "field 'window': " + f[0] + " comes after window " +
                               std::to_string(out.back().window) + " (rows must be in order)");
    }
    try {
      c.command.joint = plant.joint_index(f[1]);
    } catch (const std::invalid_argument& e) {
      throw std::runtime_error(where + "field 'joint': " + e.what());
    }
    if (f[2] == "position") {
      c.command.mode = CommandMode::kPosition;
    } else if (f[2] == "velocity") {
      c.command.mode = CommandMode::kVelocity;
    } else if (f[2] == "effort") {
      c.command.mode = CommandMode::kEffort;
    } else {
      throw std::runtime_error(where + "field 'mode': '" + f[2] +
                               "' (expected position, velocity or effort)");
    }
    c.command.value = std::strtod(f[3].c_str(), &end);
    if (end == f[3].c_str() || *end != '\0' || !std::isfinite(c.command.value)) {
      throw std::runtime_error(where + "field 'value': '" + f[3] + "' is not a finite number");
    }
    if (plant.is_locked(c.command.joint)) {
      throw std::runtime_error(where + "field 'joint': '" + f[1] + "' is locked by the config");
    }
    out.push_back(c);
  }
  if (in.bad()) throw std::runtime_error(file.string() + ": read error");
  return out;
}

int RunBodyServerMain(int argc, char** argv) {
  try {
    const Options o = ParseArgs(argc, argv);
    BodyConfig config = LoadBodyConfigFile(o.config);
    if (!o.urdf.empty()) config.urdf = o.urdf;
    if (config.urdf.empty())
      throw std::runtime_error("no URDF: give --urdf or 'urdf:' in the config");
    const UrdfModel urdf = ParseUrdfFile(config.urdf);
    const std::unique_ptr<BodyPlant> plant = BodyPlant::Build(urdf, config);
    const std::vector<TimedCommand> commands =
        o.commands.empty() ? std::vector<TimedCommand>{} : ReadCommandCsv(o.commands, *plant);
    const int head = o.drive.empty() ? -1 : plant->joint_index("neck_yaw");
    const tf::HeadTwistParams head_twist;  // docs/model.md §6.1 defaults

    std::filesystem::create_directories(o.out);
    const std::filesystem::path csv_path = o.out / "joint_states.csv";
    std::FILE* csv = std::fopen(csv_path.c_str(), "w");
    if (csv == nullptr) throw std::runtime_error(csv_path.string() + ": cannot write");
    std::fprintf(csv, "window,t_sample_s");
    for (const std::string& n : plant->joint_names()) {
      std::fprintf(csv, ",%s_pos,%s_vel,%s_eff", n.c_str(), n.c_str(), n.c_str());
    }
    std::fprintf(csv, ",gyro_x,gyro_y,gyro_z\n");

    const double h_s = static_cast<double>(plant->physics_step_ns()) * 1e-9;
    const int64_t windows_per_s =
        static_cast<int64_t>(std::llround(1.0 / (h_s * plant->window_steps())));
    BodyState state = plant->MakeInitialState();
    JointState sample = plant->MakeJointState();
    std::vector<JointCommand> batch;
    std::vector<std::vector<double>> pos(plant->num_joints()), vel(plant->num_joints());
    size_t next = 0;
    int64_t rejected = 0;
    double physics_s = 0.0;
    for (int64_t k = 0; k < o.windows; ++k) {
      batch.clear();
      while (next < commands.size() && commands[next].window == k) {
        batch.push_back(commands[next++].command);
      }
      // docs/model.md §1.2: the head command of window k comes from the state sampled in window
      // k−1, evaluated with the TF time argument T_{k−1}; window 0 holds the initial position.
      if (head >= 0 && k > 0) {
        const double t_tf_s = static_cast<double>(k - 1) * h_s * plant->window_steps();
        batch.push_back({head, CommandMode::kVelocity,
                         tf::HeadTwistCommand(t_tf_s, sample.position[head], head_twist)});
      }
      const auto t0 = std::chrono::steady_clock::now();
      if (!plant->StepWindow(batch, &state, &sample)) ++rejected;
      physics_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      std::fprintf(csv, "%lld,%.6f", static_cast<long long>(k),
                   static_cast<double>(sample.sample_step) * h_s);
      for (int j = 0; j < plant->num_joints(); ++j) {
        std::fprintf(csv, ",%.9g,%.9g,%.9g", sample.position[j], sample.velocity[j],
                     sample.effort[j]);
        pos[j].push_back(sample.position[j]);
        vel[j].push_back(sample.velocity[j]);
      }
      std::fprintf(csv, ",%.9g,%.9g,%.9g\n", sample.w_WG_G_rad_s[0], sample.w_WG_G_rad_s[1],
                   sample.w_WG_G_rad_s[2]);
      if (std::ferror(csv)) CloseChecked(csv, csv_path);  // throws: stop at the first lost row
      if ((k + 1) % std::max<int64_t>(1, o.windows / 10) == 0 || k + 1 == o.windows) {
        std::fprintf(stderr, "\rbody_server: window %lld/%lld (%.0f%%)",
                     static_cast<long long>(k + 1), static_cast<long long>(o.windows),
                     100.0 * static_cast<double>(k + 1) / static_cast<double>(o.windows));
      }
    }
    std::fprintf(stderr, "\n");
    CloseChecked(csv, csv_path);  // a full disk shows here at the latest

    std::ostringstream json;
    json << "{\n  \"urdf\": " << JsonString(config.urdf.string())
         << ",\n  \"config\": " << JsonString(o.config.string()) << ",\n  \"integrator\": "
         << (config.integrator == IntegratorKind::kSemiImplicitEuler ? "\"semi_implicit_euler\""
             : config.integrator == IntegratorKind::kRungeKuttaMerson
                 ? "\"rk_merson\""
                 : "\"semi_implicit_euler_window\"")
         << ",\n  \"windows\": " << o.windows
         << ",\n  \"physics_step_ns\": " << plant->physics_step_ns()
         << ",\n  \"window_steps\": " << plant->window_steps()
         << ",\n  \"joint_state_lag_steps\": " << config.joint_state_lag_steps
         << ",\n  \"rejected_command_windows\": " << rejected
         << ",\n  \"physics_wall_s\": " << JsonNumber(physics_s) << ",\n  \"us_per_window\": "
         << JsonNumber(1e6 * physics_s / static_cast<double>(o.windows)) << ",\n  \"joints\": {";
    for (int j = 0; j < plant->num_joints(); ++j) {
      double lo = pos[j][0], hi = pos[j][0], vmax = 0.0;
      for (size_t i = 0; i < pos[j].size(); ++i) {
        lo = std::min(lo, pos[j][i]);
        hi = std::max(hi, pos[j][i]);
        vmax = std::max(vmax, std::abs(vel[j][i]));
      }
      json << (j ? "," : "") << "\n    " << JsonString(plant->joint_names()[j])
           << ": {\"min_pos\": " << JsonNumber(lo) << ", \"max_pos\": " << JsonNumber(hi)
           << ", \"max_abs_vel\": " << JsonNumber(vmax)
           << ", \"pos_amplitude_last_s\": " << JsonNumber(Amplitude(pos[j], windows_per_s))
           << ", \"vel_amplitude_last_s\": " << JsonNumber(Amplitude(vel[j], windows_per_s)) << "}";
    }
    json << "\n  }\n}\n";
    WriteFileChecked(o.out / "summary.json", json.str());
    std::fprintf(stderr, "body_server: %lld windows, %.1f us per window; wrote %s and %s\n",
                 static_cast<long long>(o.windows),
                 1e6 * physics_s / static_cast<double>(o.windows), csv_path.c_str(),
                 (o.out / "summary.json").c_str());
    return rejected == 0 ? 0 : 3;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "body_server: error: %s\n", e.what());
    return 2;
  }
}

}  // namespace vorloop::body
