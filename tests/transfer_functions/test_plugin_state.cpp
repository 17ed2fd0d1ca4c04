// TF ABI 1.1: 1.0 plugins still load and run, the host finds extensions only through struct_size
// and get_extension, and the state extension saves and restores an instance bit-identically, or
// refuses bytes that are not its state without crashing and without changing the instance.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <functional>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include <gtest/gtest.h>

#include "transfer_functions/host/cdr_codec.h"
#include "transfer_functions/host/plugin_host.h"
#include "vorloop/vorloop_msgs.h"

namespace {

namespace tf = vorloop::tf;
using tf::PluginError;
using tf::PluginInstance;
using tf::PluginLibrary;
using tf::PortBinding;
using Bytes = std::vector<uint8_t>;

constexpr const char* kBytes = "vorloop::test::Bytes";

struct Logged {
  std::vector<std::string> messages;
  tf::LogSink Sink() {
    return [this](int32_t, std::string_view plugin, std::string_view msg) {
      messages.push_back(std::string(plugin) + ": " + std::string(msg));
    };
  }
  bool Has(std::string_view text) const {
    for (const std::string& m : messages)
      if (m.find(text) != std::string::npos) return true;
    return false;
  }
};

void Quiet(int32_t, std::string_view, std::string_view) {}

std::string ErrorOf(const std::function<void()>& fn) {
  try {
    fn();
  } catch (const PluginError& e) {
    return e.what();
  }
  return "<no error>";
}

// An instance of a plugin with one input and one output, bound.
std::unique_ptr<PluginInstance> Make(const std::shared_ptr<const PluginLibrary>& lib,
                                     const std::string& name, std::string_view params = "",
                                     const char* in_port = "in", const char* in_type = kBytes,
                                     const char* out_port = "out", const char* out_type = kBytes,
                                     tf::LogSink log = Quiet) {
  auto p = std::make_unique<PluginInstance>(lib, name, params, "test.yaml:1", std::move(log));
  const PortBinding in[] = {{in_port, in_type}};
  const PortBinding out[] = {{out_port, out_type}};
  p->Bind(in, out);
  return p;
}

Bytes StepOnce(PluginInstance& p, uint64_t window, const Bytes& input) {
  const std::span<const uint8_t> in[] = {input};
  EXPECT_TRUE(p.Step(3, window, static_cast<int64_t>(window) * 10'000'000, in)) << p.last_error();
  return {p.Output(0).begin(), p.Output(0).end()};
}

Bytes Double(double x) {
  Bytes b(sizeof x);
  std::memcpy(b.data(), &x, sizeof x);
  return b;
}

// Two different input sequences for the test plugins.
Bytes Input(int which, uint64_t k) {
  const double x = which == 0
                       ? std::sin(0.7 * static_cast<double>(k)) + 0.1 * static_cast<double>(k)
                       : std::cos(1.3 * static_cast<double>(k)) * 3.0 - 1.0;
  return Double(x);
}

std::shared_ptr<const PluginLibrary> Load(const char* file) {
  return std::make_shared<const PluginLibrary>(file);
}

// ---------------------------------------------------------------------------------------------
// Versions

TEST(TfAbi, TheVersionEncodingKeepsOneMeaningOnePointZero) {
  static_assert(VL_TF_ABI_MAKE_VERSION(1, 0) == 1u);
  static_assert(VL_TF_ABI_MAJOR_OF(1u) == 1u && VL_TF_ABI_MINOR_OF(1u) == 0u);
  static_assert(VL_TF_ABI_MAJOR_OF(VL_TF_ABI_VERSION) == 1u);
  static_assert(VL_TF_ABI_MINOR_OF(VL_TF_ABI_VERSION) == 1u);
  static_assert(VL_TF_ABI_MAJOR_OF(VL_TF_ABI_MAKE_VERSION(2, 7)) == 2u);
  static_assert(VL_TF_ABI_MINOR_OF(VL_TF_ABI_MAKE_VERSION(2, 7)) == 7u);
  // The 1.0 table: two uint32_t, two strings, four functions.
  static_assert(VL_TF_PLUGIN_SIZE_1_0 == 8 + 6 * sizeof(void*));
  EXPECT_EQ(tf::FormatAbiVersion(VL_TF_ABI_VERSION), "1.1");
  EXPECT_EQ(tf::FormatAbiVersion(1), "1.0");
}

// ---------------------------------------------------------------------------------------------
// Backward compatibility

TEST(TfAbiCompat, APluginBuiltAgainstThe10HeaderLoadsStepsAndHasNoExtensions) {
  const auto lib = Load(VL_TF_C_ECHO_PLUGIN);
  EXPECT_EQ(lib->abi_version(), 1u);
  EXPECT_EQ(lib->abi_major(), 1u);
  EXPECT_EQ(lib->abi_minor(), 0u);
  EXPECT_EQ(lib->table().struct_size, VL_TF_PLUGIN_SIZE_1_0);  // built against the 1.0 header
  EXPECT_EQ(lib->table().get_extension, nullptr);
  EXPECT_EQ(lib->negotiated_abi_version(), 1u);
  EXPECT_EQ(lib->extension(VL_TF_EXT_STATE), nullptr);
  EXPECT_EQ(lib->extension(VL_TF_EXT_STATELESS), nullptr);

  const auto tf = Make(lib, "old_echo");
  EXPECT_EQ(tf->abi_version(), 1u);
  const Bytes bytes = {1, 2, 3};
  EXPECT_EQ(StepOnce(*tf, 0, bytes), bytes);
  EXPECT_EQ(StepOnce(*tf, 1, bytes), bytes);

  EXPECT_FALSE(tf->has_state_extension());
  EXPECT_FALSE(tf->declares_stateless());
  EXPECT_FALSE(tf->can_save_state());
  for (const std::string& msg :
       {ErrorOf([&] { (void)tf->SaveState(); }), ErrorOf([&] { tf->LoadState(bytes); })}) {
    EXPECT_NE(msg.find("TF plugin 'old_echo'"), std::string::npos) << msg;
    EXPECT_NE(msg.find("its state is unknown"), std::string::npos) << msg;
    EXPECT_NE(msg.find(VL_TF_EXT_STATE), std::string::npos) << msg;
    EXPECT_NE(msg.find(VL_TF_EXT_STATELESS), std::string::npos) << msg;
    EXPECT_NE(msg.find("built for TF ABI version 1.0"), std::string::npos) << msg;
  }
  // Still steps after the refusals.
  EXPECT_EQ(StepOnce(*tf, 2, bytes), bytes);
}

TEST(TfAbiCompat, TheEntryGetsTheMajorAndEachPluginIsToldTheVersionSpokenWithIt) {
  // c_accumulator's entry accepts only the argument 1, as 1.0 SDK plugins do.
  Logged logged;
  const auto lib = Load(VL_TF_C_ACCUMULATOR_PLUGIN);
  EXPECT_EQ(lib->abi_version(), VL_TF_ABI_VERSION);
  EXPECT_EQ(lib->negotiated_abi_version(), VL_TF_ABI_VERSION);
  const auto acc = Make(lib, "acc", "", "in", kBytes, "out", kBytes, logged.Sink());
  EXPECT_TRUE(logged.Has("acc: c_accumulator: host speaks TF ABI 1.1"));
}

TEST(TfAbiCompat, ATableOfANewerMinorIsAcceptedAndReadOnlyAsFarAsTheHostKnowsIt) {
  Logged logged;
  const auto lib = Load(VL_TF_C_ACCUMULATOR_FUTURE_MINOR_PLUGIN);
  EXPECT_EQ(lib->abi_major(), 1u);
  EXPECT_EQ(lib->abi_minor(), 7u);
  EXPECT_GT(lib->table().struct_size, sizeof(vl_tf_plugin));
  EXPECT_EQ(lib->negotiated_abi_version(), VL_TF_ABI_VERSION);
  ASSERT_NE(lib->state_extension(), nullptr);
  const auto a = Make(lib, "future", "", "in", kBytes, "out", kBytes, logged.Sink());
  EXPECT_TRUE(logged.Has("future: c_accumulator: host speaks TF ABI 1.1"));
  StepOnce(*a, 0, {5});
  const Bytes state = a->SaveState();
  const auto b = Make(lib, "future_b");
  b->LoadState(state);
  EXPECT_EQ(StepOnce(*a, 1, {6}), StepOnce(*b, 1, {6}));
}

TEST(TfAbiCompat, ATableTooShortForGetExtensionIsNeverAskedForExtensions) {
  // The short table's get_extension field (beyond its struct_size) points to a function that
  // aborts: reading or calling it would end this test.
  const auto lib = Load(VL_TF_C_ACCUMULATOR_SHORT_TABLE_PLUGIN);
  EXPECT_EQ(lib->abi_version(), VL_TF_ABI_VERSION);
  EXPECT_EQ(lib->table().struct_size, VL_TF_PLUGIN_SIZE_1_0);
  EXPECT_EQ(lib->table().get_extension, nullptr);
  EXPECT_EQ(lib->extension(VL_TF_EXT_STATE), nullptr);
  EXPECT_EQ(lib->state_extension(), nullptr);
  EXPECT_FALSE(lib->declares_stateless());
  const auto tf = Make(lib, "short");
  EXPECT_FALSE(tf->can_save_state());
  EXPECT_EQ(StepOnce(*tf, 0, {1}).size(), 16u);
}

// ---------------------------------------------------------------------------------------------
// Extensions

TEST(TfExtensions, AnUnknownIdIsNullForEveryPlugin) {
  for (const char* file :
       {VL_TF_C_ACCUMULATOR_PLUGIN, VL_TF_C_ACCUMULATOR_FUTURE_MINOR_PLUGIN,
        VL_TF_STATEFUL_FILTER_PLUGIN, VL_TF_THROWING_PLUGIN, VL_TF_EXAMPLE_PLUGIN,
        VL_TF_PLUGIN_head_twist, VL_TF_PLUGIN_sensory_activity, VL_TF_PLUGIN_error_activity,
        VL_TF_PLUGIN_eye_twist, VL_TF_C_ECHO_PLUGIN}) {
    const auto lib = Load(file);
    for (const char* id :
         {"", "org.vorloop.tf.unknown/1", "org.vorloop.tf.state", "org.vorloop.tf.state/2",
          "org.vorloop.tf.stateless/2", "org.vorloop.tf.state/1 "})
      EXPECT_EQ(lib->extension(id), nullptr) << file << ": '" << id << "'";
  }
}

TEST(TfExtensions, EachPluginDeclaresWhatItHas) {
  const auto filter = Load(VL_TF_STATEFUL_FILTER_PLUGIN);
  EXPECT_NE(filter->state_extension(), nullptr);
  EXPECT_FALSE(filter->declares_stateless());
  const auto acc = Load(VL_TF_C_ACCUMULATOR_PLUGIN);
  EXPECT_NE(acc->state_extension(), nullptr);
  EXPECT_FALSE(acc->declares_stateless());
  // An SDK plugin that says nothing has a get_extension but neither extension: unknown state.
  const auto thrower = Load(VL_TF_THROWING_PLUGIN);
  EXPECT_NE(thrower->table().get_extension, nullptr);
  EXPECT_EQ(thrower->state_extension(), nullptr);
  EXPECT_FALSE(thrower->declares_stateless());
}

TEST(TfExtensions, ContradictoryOrIncompleteStateExtensionsAreRefused) {
  std::string msg = ErrorOf([] { PluginLibrary lib(VL_TF_C_ACCUMULATOR_BOTH_PLUGIN); });
  EXPECT_NE(msg.find("plugin 'org.vorloop.test.c_accumulator' implements both " VL_TF_EXT_STATE
                     " and " VL_TF_EXT_STATELESS),
            std::string::npos)
      << msg;
  EXPECT_NE(msg.find("c_accumulator_both"), std::string::npos) << msg;  // the file
  msg = ErrorOf([] { PluginLibrary lib(VL_TF_C_ACCUMULATOR_NULL_LOAD_PLUGIN); });
  EXPECT_NE(msg.find("implements the extension " VL_TF_EXT_STATE
                     " but leaves save_state or load_state null"),
            std::string::npos)
      << msg;
}

// ---------------------------------------------------------------------------------------------
// State round trips

// Steps `a` through windows [0, n_before), saves it, loads the state into a fresh instance b and
// checks that both give the same bytes for windows [n_before, n_before + n_after).
void ExpectRoundTrip(const std::shared_ptr<const PluginLibrary>& lib, std::string_view params,
                     uint64_t n_before, uint64_t n_after) {
  const auto a = Make(lib, "a", params);
  for (uint64_t k = 0; k < n_before; ++k) StepOnce(*a, k, Input(0, k));
  const Bytes state = a->SaveState();
  ASSERT_FALSE(state.empty());
  EXPECT_EQ(a->SaveState(), state) << "saving changed the state, or is not deterministic";

  const auto b = Make(lib, "b", params);
  const auto fresh = Make(lib, "fresh", params);
  b->LoadState(state);
  EXPECT_EQ(b->SaveState(), state);
  bool differs_from_fresh = false;
  for (uint64_t k = n_before; k < n_before + n_after; ++k) {
    const Bytes out_a = StepOnce(*a, k, Input(0, k));
    EXPECT_EQ(StepOnce(*b, k, Input(0, k)), out_a) << "window " << k;
    differs_from_fresh |= StepOnce(*fresh, k, Input(0, k)) != out_a;
  }
  EXPECT_TRUE(differs_from_fresh) << "the test plugin's outputs do not depend on its state";

  // Restoring the checkpoint into the instance that went on rewinds it.
  a->LoadState(state);
  const auto c = Make(lib, "c", params);
  c->LoadState(state);
  for (uint64_t k = n_before; k < n_before + n_after; ++k)
    EXPECT_EQ(StepOnce(*a, k, Input(1, k)), StepOnce(*c, k, Input(1, k))) << "window " << k;
}

TEST(TfState, TheCPluginRoundTripsItsState) {
  ExpectRoundTrip(Load(VL_TF_C_ACCUMULATOR_PLUGIN), "", 7, 20);
}

TEST(TfState, TheSdkPluginRoundTripsItsStateBitIdentically) {
  const auto lib = Load(VL_TF_STATEFUL_FILTER_PLUGIN);
  ExpectRoundTrip(lib, "alpha: 0.3", 9, 50);
  ExpectRoundTrip(lib, "alpha: 0.3", 1, 5);
}

TEST(TfState, TheCPluginRefusesBytesThatAreNotItsState) {
  const auto lib = Load(VL_TF_C_ACCUMULATOR_PLUGIN);
  const auto a = Make(lib, "acc_a");
  StepOnce(*a, 0, {1, 2, 3});
  const Bytes state = a->SaveState();
  ASSERT_EQ(state.size(), 20u);

  Logged logged;
  const auto b = Make(lib, "acc_b", "", "in", kBytes, "out", kBytes, logged.Sink());
  std::string msg = ErrorOf([&] { b->LoadState(std::span(state).first(19)); });
  EXPECT_NE(msg.find("TF plugin 'acc_b' (org.vorloop.test.c_accumulator 0.1.0"), std::string::npos)
      << msg;
  EXPECT_NE(msg.find("load_state of 19 bytes failed (VL_TF_ERROR): c_accumulator: a state has 20 "
                     "bytes, got 19"),
            std::string::npos)
      << msg;
  EXPECT_TRUE(logged.Has("acc_b: c_accumulator: a state has 20 bytes, got 19"));
  Bytes wrong = state;
  wrong[0] = 'X';
  msg = ErrorOf([&] { b->LoadState(wrong); });
  EXPECT_NE(msg.find("no ACC1 tag"), std::string::npos) << msg;
  msg = ErrorOf([&] { b->LoadState({}); });
  EXPECT_NE(msg.find("got 0"), std::string::npos) << msg;

  // The refused loads left b as it was: fresh.
  const auto fresh = Make(lib, "fresh");
  EXPECT_EQ(StepOnce(*b, 0, {9}), StepOnce(*fresh, 0, {9}));
}

TEST(TfState, TheSdkRefusesForeignTruncatedCorruptAndMismatchedStates) {
  const auto lib = Load(VL_TF_STATEFUL_FILTER_PLUGIN);
  const auto a = Make(lib, "filter_a", "alpha: 0.3");
  for (uint64_t k = 0; k < 5; ++k) StepOnce(*a, k, Input(0, k));
  const Bytes state = a->SaveState();
  const auto b = Make(lib, "filter_b", "alpha: 0.3");

  // Every prefix is refused, with the instance's name and the size.
  for (std::size_t n = 0; n < state.size(); ++n) {
    const std::string msg = ErrorOf([&] { b->LoadState(std::span(state).first(n)); });
    EXPECT_NE(msg.find("TF plugin 'filter_b'"), std::string::npos) << n << ": " << msg;
    EXPECT_NE(msg.find("load_state of " + std::to_string(n) + " bytes failed (VL_TF_ERROR)"),
              std::string::npos)
        << n << ": " << msg;
  }
  const auto refused = [&](const Bytes& bytes, const std::string& why) {
    const std::string msg = ErrorOf([&] { b->LoadState(bytes); });
    EXPECT_NE(msg.find(why), std::string::npos) << msg;
  };
  refused({}, "load_state: not a vorloop TF state: 0 bytes that do not start with 'VLTS'");
  refused(Bytes(state.begin(), state.end() - 1),
          "the state is truncated: its header announces 68 payload bytes, 67 are present");
  Bytes longer = state;
  longer.push_back(0);
  refused(longer, "the state has trailing bytes: its header announces 68 payload bytes, 69");
  Bytes corrupt = state;
  corrupt.back() ^= 0x01;
  refused(corrupt, "the state is corrupt: its CRC-32 does not match");
  Bytes other_id = state;
  const std::string_view id = "org.vorloop.test.stateful_filter";
  const auto at = std::search(other_id.begin(), other_id.end(), id.begin(), id.end());
  ASSERT_NE(at, other_id.end());
  *(at + static_cast<std::ptrdiff_t>(id.size()) - 1) = 'X';
  refused(other_id,
          "the state was saved by plugin 'org.vorloop.test.stateful_filteX', this is plugin "
          "'org.vorloop.test.stateful_filter'");
  Bytes version = state;
  const uint32_t v3 = 3;
  std::memcpy(version.data() + 12, &v3, sizeof v3);
  refused(version, "the state has format version 3, this plugin reads version 2");
  Bytes swapped = state;
  std::reverse(swapped.begin() + 4, swapped.begin() + 8);
  refused(swapped, "saved on a machine of another byte order");
  const auto acc = Make(Load(VL_TF_C_ACCUMULATOR_PLUGIN), "acc");
  refused(acc->SaveState(), "not a vorloop TF state: 20 bytes");
  // The other way round: the C plugin refuses the SDK's bytes.
  EXPECT_NE(ErrorOf([&] { acc->LoadState(state); }).find("a state has 20 bytes, got 132"),
            std::string::npos);

  // The plugin's own checks: other params, and a LoadState that does not read all SaveState wrote.
  const auto other_alpha = Make(lib, "filter_alpha", "alpha: 0.5");
  std::string msg = ErrorOf([&] { other_alpha->LoadState(state); });
  EXPECT_NE(msg.find("TF plugin 'filter_alpha'"), std::string::npos) << msg;
  EXPECT_NE(msg.find("load_state: the state was saved with alpha 0.300000, this filter has alpha "
                     "0.500000"),
            std::string::npos)
      << msg;
  const auto lazy = Make(lib, "filter_lazy", "alpha: 0.3 lazy_load");
  msg = ErrorOf([&] { lazy->LoadState(state); });
  EXPECT_NE(msg.find("LoadState read 24 of the 68 bytes SaveState wrote"), std::string::npos)
      << msg;

  // None of this changed b or other_alpha: they still step as fresh instances do.
  const auto fresh = Make(lib, "fresh", "alpha: 0.3");
  const auto fresh_other = Make(lib, "fresh_other", "alpha: 0.5");
  for (uint64_t k = 0; k < 3; ++k) {
    EXPECT_EQ(StepOnce(*b, k, Input(1, k)), StepOnce(*fresh, k, Input(1, k)));
    EXPECT_EQ(StepOnce(*other_alpha, k, Input(1, k)), StepOnce(*fresh_other, k, Input(1, k)));
  }
  // And b still accepts the real state.
  b->LoadState(state);
  EXPECT_EQ(b->SaveState(), state);
}

TEST(TfState, TwoInstancesShareNoState) {
  for (const char* file : {VL_TF_C_ACCUMULATOR_PLUGIN, VL_TF_STATEFUL_FILTER_PLUGIN}) {
    const auto lib = Load(file);
    constexpr uint64_t kWindows = 30;
    std::vector<Bytes> alone[2];
    for (int which = 0; which < 2; ++which) {
      const auto p = Make(lib, "alone");
      for (uint64_t k = 0; k < kWindows; ++k)
        alone[which].push_back(StepOnce(*p, k, Input(which, k)));
    }
    const auto p0 = Make(lib, "p0");
    const auto p1 = Make(lib, "p1");
    for (uint64_t k = 0; k < kWindows; ++k) {
      EXPECT_EQ(StepOnce(*p0, k, Input(0, k)), alone[0][k]) << file << " window " << k;
      EXPECT_EQ(StepOnce(*p1, k, Input(1, k)), alone[1][k]) << file << " window " << k;
    }
    EXPECT_NE(alone[0].back(), alone[1].back());
  }
}

// ---------------------------------------------------------------------------------------------
// The r-VOR plugins and the example

Bytes JointStateCdr(double p_h, double v_h, double p_e, double v_e) {
  vorloop::msg::JointState js;
  const auto add = [&](const char* name, double p, double v) {
    vorloop::msg::JointSample j;
    j.joint(name);
    j.position(p);
    j.velocity(v);
    js.joints().push_back(j);
  };
  add("neck_yaw", p_h, v_h);
  add("eye_version", p_e, v_e);
  Bytes bytes;
  EXPECT_TRUE(tf::EncodeCdr(js, &bytes));
  return bytes;
}

Bytes BrainOutputCdr(double r_ag, double r_an) {
  vorloop::msg::BrainOutput b;
  b.readout_names({"vn_agonist", "vn_antagonist"});
  b.readout_values({r_ag, r_an});
  Bytes bytes;
  EXPECT_TRUE(tf::EncodeCdr(b, &bytes));
  return bytes;
}

TEST(TfState, TheVorPluginsAndTheExampleDeclareStatelessAndAre) {
  struct Case {
    const char* file;
    const char* in_port;
    const char* in_type;
    const char* out_port;
    const char* out_type;
  };
  constexpr const char* kJs = "vorloop::msg::JointState";
  constexpr const char* kCmd = "vorloop::msg::JointCommands";
  constexpr const char* kRates = "vorloop::msg::DeviceRates";
  for (const Case& c :
       {Case{VL_TF_PLUGIN_head_twist, "joint_state", kJs, "commands", kCmd},
        Case{VL_TF_PLUGIN_sensory_activity, "joint_state", kJs, "rates", kRates},
        Case{VL_TF_PLUGIN_error_activity, "joint_state", kJs, "rates", kRates},
        Case{VL_TF_PLUGIN_eye_twist, "brain_output", "vorloop::msg::BrainOutput", "commands", kCmd},
        Case{VL_TF_EXAMPLE_PLUGIN, "joint_state", kJs, "commands", kCmd}}) {
    const bool brain = std::string_view(c.in_port) == "brain_output";
    const auto input = [&](int i) {
      const double x = 0.1 * i - 0.3;
      return brain ? BrainOutputCdr(1000.0 * i, 50.0 * x) : JointStateCdr(x, -3 * x, x / 2, 2 * x);
    };
    const auto lib = Load(c.file);
    EXPECT_EQ(lib->abi_version(), VL_TF_ABI_VERSION) << c.file;
    const auto warm = Make(lib, "warm", "", c.in_port, c.in_type, c.out_port, c.out_type);
    EXPECT_TRUE(warm->declares_stateless()) << c.file;
    EXPECT_FALSE(warm->has_state_extension()) << c.file;
    EXPECT_TRUE(warm->can_save_state()) << c.file;
    EXPECT_TRUE(warm->SaveState().empty()) << c.file;
    warm->LoadState({});
    const Bytes two = {1, 2};
    const std::string msg = ErrorOf([&] { warm->LoadState(two); });
    EXPECT_NE(msg.find("TF plugin 'warm'"), std::string::npos) << msg;
    EXPECT_NE(msg.find("declares " VL_TF_EXT_STATELESS ", but is given a state of 2 bytes"),
              std::string::npos)
        << msg;

    // The declaration holds: after other windows, the output for a window is a fresh instance's.
    for (int i = 0; i < 6; ++i) StepOnce(*warm, static_cast<uint64_t>(i), input(i));
    const auto fresh = Make(lib, "fresh", "", c.in_port, c.in_type, c.out_port, c.out_type);
    EXPECT_EQ(StepOnce(*warm, 77, input(9)), StepOnce(*fresh, 77, input(9))) << c.file;
  }
}

}  // namespace
