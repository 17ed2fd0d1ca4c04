// Checkpoint/resume of the body (BodyService::SaveState / LoadState): a run stopped between two
// windows, saved, and continued by a new service from the saved bytes is bit-identical to the
// uninterrupted run, on all three integrators; states that do not fit are refused with a
// StateError naming the field and leave the service as it was.
#include <gtest/gtest.h>

#include <bit>
#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <numbers>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "body_server/body_service.h"
#include "common/state/state_io.h"

namespace vorloop::body {
namespace {

namespace fs = std::filesystem;
using state::StateError;
using state::StateReader;
using state::StateWriter;

const fs::path kSource = VL_SOURCE_DIR;
const fs::path kVorConfig = kSource / "configs/body/icub_vor_head.yaml";

std::string ReadText(const fs::path& file) {
  std::ifstream in(file);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

void ReplaceOnce(std::string* text, const std::string& from, const std::string& to) {
  const auto at = text->find(from);
  if (at == std::string::npos) throw std::runtime_error("'" + from + "' not in the config");
  text->replace(at, from.size(), to);
}

/// A variant of the VOR body config (written next to the test's temporary files), with its URDF
/// given by absolute path.
fs::path VorVariant(const std::string& name, const std::function<void(std::string*)>& edit) {
  std::string yaml = ReadText(kVorConfig);
  ReplaceOnce(&yaml, "urdf: icub_vor_head.urdf",
              "urdf: " + (kSource / "configs/body/icub_vor_head.urdf").string());
  edit(&yaml);
  const fs::path file = fs::path(::testing::TempDir()) / ("body_state_" + name + ".yaml");
  std::ofstream(file) << yaml;
  return file;
}

fs::path WithIntegrator(const std::string& integrator) {
  return VorVariant(integrator, [&](std::string* yaml) {
    ReplaceOnce(yaml, "integrator: semi_implicit_euler_window", "integrator: " + integrator);
  });
}

/// Window w of a varying command sequence: a head velocity sine (held in some windows), eye
/// version in velocity then position mode, a few windows of direct effort on one pan, single-pan
/// position commands and vergence steps (all modes and both virtual joints).
msg::JointCommands CommandsOf(uint64_t w) {
  msg::JointCommands in;
  in.window(w);
  auto add = [&](const char* joint, msg::JointMode mode, double value) {
    msg::JointCommand c;
    c.joint(joint);
    c.mode(mode);
    c.value(value);
    in.commands().push_back(c);
  };
  const double t_s = static_cast<double>(w) * 0.01;
  const double two_pi = 2.0 * std::numbers::pi;
  if (w % 11 != 5) add("neck_yaw", msg::JOINT_VELOCITY, 1.2 * std::sin(two_pi * 0.5 * t_s));
  const uint64_t phase = w % 60;
  if (phase < 25) {
    add("eye_version", msg::JOINT_VELOCITY, -1.1 * std::sin(two_pi * 0.5 * t_s));
  } else if (phase < 45) {
    add("eye_version", msg::JOINT_POSITION, 0.05 * std::cos(3.0 * t_s));
  } else if (phase < 48) {
    add("left_eye_pan", msg::JOINT_TORQUE, 2e-4);  // N·m, bypasses the servo
  } else if (phase == 50) {
    add("right_eye_pan", msg::JOINT_POSITION, -0.02);
  }
  if (w % 7 == 3) add("eye_vergence", msg::JOINT_POSITION, 0.01 * std::sin(t_s));
  return in;
}

/// Everything a window returns, as bit patterns (so that -0.0 and NaN payloads compare too).
std::vector<uint64_t> Bits(const BodyService& s, const msg::JointState& out) {
  std::vector<uint64_t> b{out.sim_time_ns()};
  for (const msg::JointSample& j : out.joints()) {
    for (double x : {j.position(), j.velocity(), j.effort()})
      b.push_back(std::bit_cast<uint64_t>(x));
  }
  for (double x : s.last_sample().w_WG_G_rad_s) b.push_back(std::bit_cast<uint64_t>(x));
  return b;
}

/// Runs windows [from, to) under CommandsOf; returns the outputs of each window.
std::vector<std::vector<uint64_t>> RunWindows(BodyService& s, uint64_t from, uint64_t to) {
  std::vector<std::vector<uint64_t>> outputs;
  msg::JointState out;
  std::string detail;
  for (uint64_t w = from; w < to; ++w) {
    const msg::StepStatus status = s.Step(w, s.window_ns(), CommandsOf(w), &out, &detail);
    EXPECT_EQ(status, msg::STEP_OK) << "window " << w << ": " << detail;
    outputs.push_back(Bits(s, out));
  }
  return outputs;
}

std::vector<uint8_t> Save(const BodyService& s) {
  StateWriter w;
  s.SaveState(w);
  return w.Take();
}

void Load(BodyService& s, const std::vector<uint8_t>& bytes) {
  StateReader r(bytes, "test state");
  s.LoadState(r);
  r.ExpectEnd();
}

/// W windows, save, M more; then a new service loads the saved state and runs the same M.
void ExpectResumeIsBitIdentical(const fs::path& config, uint64_t W, uint64_t M) {
  BodyService a(config);
  RunWindows(a, 0, W);
  const std::vector<uint8_t> saved = Save(a);
  const std::vector<std::vector<uint64_t>> uninterrupted = RunWindows(a, W, W + M);
  const std::vector<uint8_t> saved_again = Save(a);

  BodyService b(config);
  Load(b, saved);
  EXPECT_EQ(b.next_window(), W);
  EXPECT_EQ(Save(b), saved) << "save(load(x)) != x";
  const std::vector<std::vector<uint64_t>> resumed = RunWindows(b, W, W + M);
  ASSERT_EQ(resumed.size(), uninterrupted.size());
  for (size_t k = 0; k < M; ++k) {
    ASSERT_EQ(resumed[k], uninterrupted[k]) << config.filename() << ": window " << W + k;
  }
  EXPECT_EQ(Save(b), saved_again);
  EXPECT_EQ(b.next_window(), W + M);
}

TEST(BodyCheckpoint, ResumeIsBitIdenticalOnTheDefaultPath) {
  ExpectResumeIsBitIdentical(kVorConfig, 300, 300);  // semi_implicit_euler_window
}

TEST(BodyCheckpoint, ResumeIsBitIdenticalOnTheReferencePath) {
  ExpectResumeIsBitIdentical(WithIntegrator("semi_implicit_euler"), 120, 120);
}

// Simbody's RK-Merson integrator is re-initialised from the state every physics step
// (initialize() resets its step-size prediction), so it carries nothing across windows.
TEST(BodyCheckpoint, ResumeIsBitIdenticalWithRungeKuttaMerson) {
  ExpectResumeIsBitIdentical(WithIntegrator("rk_merson"), 25, 25);
}

TEST(BodyCheckpoint, ResumeFromTheInitialStateIsBitIdentical) {
  ExpectResumeIsBitIdentical(kVorConfig, 0, 50);
}

TEST(BodyCheckpoint, SizeAndTimes) {
  BodyService s(kVorConfig);
  RunWindows(s, 0, 100);
  constexpr int kRepeats = 2000;
  std::vector<uint8_t> bytes;
  const auto t0 = std::chrono::steady_clock::now();
  for (int i = 0; i < kRepeats; ++i) bytes = Save(s);
  const auto t1 = std::chrono::steady_clock::now();
  for (int i = 0; i < kRepeats; ++i) Load(s, bytes);
  const auto t2 = std::chrono::steady_clock::now();
  const double save_us = std::chrono::duration<double, std::micro>(t1 - t0).count() / kRepeats;
  const double load_us = std::chrono::duration<double, std::micro>(t2 - t1).count() / kRepeats;
  std::cout << "body state: " << bytes.size() << " bytes, SaveState " << save_us
            << " us, LoadState " << load_us << " us\n";
  RecordProperty("state_bytes", static_cast<int>(bytes.size()));
  EXPECT_LT(bytes.size(), 4096u);
  EXPECT_EQ(Save(s), bytes);
  EXPECT_EQ(s.next_window(), 100u);
}

// ---- refusals ----------------------------------------------------------------------------------

/// Loading `bytes` into `s` must throw a StateError whose message contains `needle`, and leave
/// `s` exactly as it was.
void ExpectRefused(BodyService& s, const std::vector<uint8_t>& bytes, const std::string& needle) {
  const std::vector<uint8_t> before = Save(s);
  try {
    Load(s, bytes);
    ADD_FAILURE() << "loaded; expected a StateError with '" << needle << "'";
  } catch (const StateError& e) {
    EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
  }
  EXPECT_EQ(Save(s), before) << "a refused state changed the service";
}

/// The offset of the payload of the first field `name` of elements of `elem_size` bytes at or
/// after byte `from` (the record layout of common/state/state_io.cpp: u16 name length, name, u32
/// element size, u64 count, payload).
size_t PayloadOf(const std::vector<uint8_t>& bytes, const std::string& name, uint32_t elem_size,
                 size_t from = 0) {
  std::vector<uint8_t> tag(2 + name.size() + 4);
  const auto len = static_cast<uint16_t>(name.size());
  std::memcpy(tag.data(), &len, 2);
  std::memcpy(tag.data() + 2, name.data(), name.size());
  std::memcpy(tag.data() + 2 + name.size(), &elem_size, 4);
  for (size_t i = from; i + tag.size() + 8 <= bytes.size(); ++i) {
    if (std::memcmp(bytes.data() + i, tag.data(), tag.size()) == 0) return i + tag.size() + 8;
  }
  throw std::runtime_error("no field '" + name + "'");
}

class BodyCheckpointRefusal : public ::testing::Test {
 protected:
  void SetUp() override {
    BodyService source(kVorConfig);
    RunWindows(source, 0, 40);
    saved_ = Save(source);
    RunWindows(target_, 0, 7);  // not at the same window, so that a partial load would show
  }
  /// After every refusal the target still steps from where it was.
  void TearDown() override {
    EXPECT_EQ(target_.next_window(), 7u);
    RunWindows(target_, 7, 9);
  }
  std::vector<uint8_t> saved_;
  BodyService target_{kVorConfig};
};

TEST_F(BodyCheckpointRefusal, TruncatedAtEveryLength) {
  for (size_t n = 0; n < saved_.size(); ++n) {
    const std::vector<uint8_t> cut(saved_.begin(), saved_.begin() + static_cast<long>(n));
    ExpectRefused(target_, cut, "test state");
  }
}

TEST(BodyCheckpoint, TrailingBytesAreLeftForTheCaller) {
  BodyService source(kVorConfig);
  RunWindows(source, 0, 3);
  std::vector<uint8_t> longer = Save(source);
  longer.push_back(0);
  BodyService target(kVorConfig);
  StateReader r(longer, "test state");
  EXPECT_NO_THROW(target.LoadState(r));
  EXPECT_THROW(r.ExpectEnd(), StateError);
  EXPECT_EQ(target.next_window(), 3u);
}

TEST_F(BodyCheckpointRefusal, AnotherLockedJointSet) {
  BodyService other(VorVariant("unlocked_tilt", [](std::string* yaml) {
    ReplaceOnce(yaml, "locked_joints: [neck_pitch, neck_roll, eye_tilt]",
                "locked_joints: [neck_pitch, neck_roll]");
  }));
  RunWindows(other, 0, 3);
  ExpectRefused(target_, Save(other), "field 'q'");
  ExpectRefused(other, saved_, "field 'q'");
}

TEST_F(BodyCheckpointRefusal, AnotherUrdf) {
  const fs::path dir = ::testing::TempDir();
  std::ofstream(dir / "body_state_rotor.urdf") << R"(<robot name="rotor"><link name="base"/>
  <joint name="rotor" type="continuous"><parent link="base"/><child link="wheel"/>
    <axis xyz="0 0 1"/></joint>
  <link name="wheel"><inertial><mass value="1"/>
    <inertia ixx="0.5" iyy="0.5" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
</robot>)";
  std::ofstream(dir / "body_state_rotor.yaml") << "urdf: body_state_rotor.urdf\n"
                                                  "servos:\n"
                                                  "  rotor:\n"
                                                  "    position: {kp: 1, ki: 0, kd: 0}\n"
                                                  "    velocity: {kp: 1, ki: 0, kd: 0}\n";
  BodyService rotor(dir / "body_state_rotor.yaml");
  ExpectRefused(target_, Save(rotor), "field 'joints'");
  ExpectRefused(rotor, saved_, "field 'joints'");
}

TEST_F(BodyCheckpointRefusal, AnotherIntegratorOrSampling) {
  ExpectRefused(target_, Save(BodyService(WithIntegrator("semi_implicit_euler"))),
                "field 'integrator'");
  const fs::path lag0 = VorVariant("lag0", [](std::string* yaml) {
    ReplaceOnce(yaml, "joint_state_lag_steps: 1", "joint_state_lag_steps: 0");
  });
  ExpectRefused(target_, Save(BodyService(lag0)), "field 'joint_state_lag_steps'");
}

TEST_F(BodyCheckpointRefusal, CorruptedCountsAndValues) {
  const size_t sample_section = PayloadOf(saved_, "§body.sample", 4);
  auto corrupt = [&](const std::string& field, uint32_t elem_size,
                     const std::function<void(uint8_t*)>& edit, size_t from = 0) {
    std::vector<uint8_t> bytes = saved_;
    edit(bytes.data() + PayloadOf(bytes, field, elem_size, from));
    return bytes;
  };
  // The element count is the 8 bytes before the payload.
  ExpectRefused(target_, corrupt("q", 8, [](uint8_t* p) { ++p[-8]; }), "field 'q'");
  ExpectRefused(target_, corrupt("tau_N_m", 8, [](uint8_t* p) { --p[-8]; }), "field 'tau_N_m'");
  ExpectRefused(target_, corrupt("position", 8, [](uint8_t* p) { ++p[-8]; }), "field 'position'");
  // mode[0] is neck_pitch, a locked joint: effort (2) is the only mode it can be in.
  ExpectRefused(target_, corrupt("mode", 1, [](uint8_t* p) { p[0] = 7; }), "mode[0]");
  ExpectRefused(target_, corrupt("mode", 1, [](uint8_t* p) { p[0] = 0; }), "is locked");
  ExpectRefused(target_, corrupt("step", 8, [](uint8_t* p) { ++p[0]; }), "field 'step'");
  ExpectRefused(target_, corrupt("time_s", 8, [](uint8_t* p) { p[0] ^= 1; }), "field 'time_s'");
  ExpectRefused(target_, corrupt("joint", 1, [](uint8_t* p) { p[0] = 'X'; }), "field 'joint'");
  // The sample must be the one of the window before the state's next window.
  auto next_window = [](uint8_t* p) { ++p[0]; };
  ExpectRefused(target_, corrupt("window", 8, next_window, sample_section), "field 'window'");
  ExpectRefused(target_, corrupt("window", 8, next_window), "field 'step'");
}

}  // namespace
}  // namespace vorloop::body
