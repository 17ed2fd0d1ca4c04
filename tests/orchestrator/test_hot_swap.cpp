// Hot swap of a TF in the chain (TfChain::RequestSwap), with real plugins: the c_accumulator of
// tests/transfer_functions and its variants (a "new version", and one broken plugin per refusal).
// The accumulator's output is {hash of every input so far, step count}: it shows exactly whether
// the state was handed over, whether a window was lost or stepped twice, and which version ran.
#include <signal.h>

#include <gtest/gtest.h>

#include <cstring>
#include <fstream>
#include <memory>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "common/sha256.h"
#include "orchestrator/control.h"
#include "orchestrator/hot_swap.h"
#include "orchestrator/tf_chain.h"
#include "tests/orchestrator/fake_link.h"
#include "tests/orchestrator/temp_dir.h"

namespace vorloop::orchestrator {
namespace {

using testing::CallLog;
using testing::FakeLink;
using testing::TempDir;

#define EXPECT_HAS(text, part)                               \
  EXPECT_NE(std::string(text).find(part), std::string::npos) \
      << "missing '" << (part) << "' in: " << (text)

void QuietLog(int32_t, std::string_view, std::string_view) {}

struct Acc {
  uint64_t hash{0};
  uint64_t count{0};
};

/// One fake participant "a" and the TF "acc" (c_accumulator) reading and writing it.
struct Rig {
  std::shared_ptr<CallLog> log = std::make_shared<CallLog>();
  FakeLink a{"a", "test", log};
  std::unique_ptr<TfChain> chain;
  explicit Rig(const std::filesystem::path& plugin = VL_TF_C_ACCUMULATOR_PLUGIN) {
    chain =
        std::make_unique<TfChain>(std::vector<PluginSpec>{{"acc", plugin, "", "exp.yaml:acc", {}}},
                                  std::vector<Link*>{&a}, QuietLog);
  }
  /// Runs window k on a fixed participant output and returns what acc wrote.
  Acc Run(uint64_t k) {
    a.SetFixedOutput(testing::U64Bytes(1000 + 7 * k));
    EXPECT_TRUE(chain->Run(1, k, static_cast<int64_t>(k) * 10'000'000)) << chain->error();
    Acc out;
    if (a.input().size() != 1 || a.input()[0].second.size() != 16) {
      ADD_FAILURE() << "window " << k << ": acc wrote no 16-byte output";
      return out;
    }
    std::memcpy(&out.hash, a.input()[0].second.data(), 8);
    std::memcpy(&out.count, a.input()[0].second.data() + 8, 8);
    return out;
  }
};

/// What acc outputs in windows 0..n-1 without any swap.
std::vector<Acc> Reference(uint64_t n) {
  Rig r;
  std::vector<Acc> out;
  for (uint64_t k = 0; k < n; ++k) out.push_back(r.Run(k));
  return out;
}

/// Lines of /proc/self/maps that map a private copy of the library file `plugin`.
int MappedCopies(const std::string& plugin) {
  const std::string stem = std::filesystem::path(plugin).stem().string() + "-";
  std::ifstream maps("/proc/self/maps");
  int n = 0;
  for (std::string line; std::getline(maps, line);)
    if (line.find("vorloop-tf-") != std::string::npos && line.find(stem) != std::string::npos) ++n;
  return n;
}

TEST(HotSwap, TakesEffectAtTheRequestedWindowWithTheStateAndSwapsBack) {
  const std::vector<Acc> ref = Reference(8);
  Rig r;
  std::vector<SwapRecord> heard;
  r.chain->set_swap_listener([&](const SwapRecord& s) { heard.push_back(s); });
  for (uint64_t k = 0; k < 3; ++k) EXPECT_EQ(r.Run(k).count, ref[k].count);
  ASSERT_TRUE(r.chain->RequestSwap({"acc", VL_TF_C_ACCUMULATOR_V2_PLUGIN, {}, "test"}, 3));
  EXPECT_TRUE(heard.empty()) << "decided before its first step";
  for (uint64_t k = 3; k < 5; ++k) {
    const Acc got = r.Run(k);
    EXPECT_EQ(got.hash, ref[k].hash) << "window " << k << ": the state was not handed over";
    EXPECT_EQ(got.count, ref[k].count + 1000) << "window " << k << ": v2 is not running";
  }
  EXPECT_GT(MappedCopies(VL_TF_C_ACCUMULATOR_V2_PLUGIN), 0);
  ASSERT_TRUE(r.chain->RequestSwap({"acc", VL_TF_C_ACCUMULATOR_PLUGIN, {}, "test"}, 5));
  for (uint64_t k = 5; k < 8; ++k) {
    const Acc got = r.Run(k);
    EXPECT_EQ(got.hash, ref[k].hash) << "window " << k;
    EXPECT_EQ(got.count, ref[k].count) << "window " << k << ": the swap back did not take";
  }
  EXPECT_EQ(MappedCopies(VL_TF_C_ACCUMULATOR_V2_PLUGIN), 0)
      << "the library of v2 is still loaded though no instance of it is left";

  ASSERT_EQ(r.chain->swaps().size(), 2u);
  ASSERT_EQ(heard.size(), 2u);
  const SwapRecord& first = r.chain->swaps()[0];
  EXPECT_TRUE(first.ok) << first.reason;
  EXPECT_EQ(first.window, 3u);
  EXPECT_EQ(first.tf, "acc");
  EXPECT_EQ(first.plugin, VL_TF_C_ACCUMULATOR_V2_PLUGIN);
  EXPECT_EQ(first.sha256, Sha256OfFile(VL_TF_C_ACCUMULATOR_V2_PLUGIN));
  EXPECT_HAS(first.reason, "state handed over (20 bytes)");
  EXPECT_EQ(r.chain->swaps()[1].window, 5u);
  EXPECT_TRUE(r.chain->swaps()[1].ok);
  EXPECT_HAS(r.chain->Describe()[0], "org.vorloop.test.c_accumulator");
}

struct BadCase {
  const char* what;
  std::string plugin;
  const char* reason;
  bool decided_at_request;  // refused by RequestSwap (else by the first step)
};

TEST(HotSwap, RefusesEveryBrokenPluginKeepsTheOldOneAndChangesNothing) {
  TempDir dir;
  testing::WriteFile(dir / "not_a_library.so", "#!/bin/sh\necho this is no plugin\n");
  {  // the first half of a real plugin: what a reader sees while the linker is writing it
    const std::string whole = testing::ReadFile(VL_TF_C_ACCUMULATOR_V2_PLUGIN);
    testing::WriteFile(dir / "half_written.so", whole.substr(0, whole.size() / 2));
  }
  const std::vector<BadCase> cases = {
      {"missing file", (dir / "missing.so").string(), "no such file", true},
      {"not a shared library", (dir / "not_a_library.so").string(), "no ELF magic", true},
      {"half written", (dir / "half_written.so").string(), "still being written", true},
      {"directory", dir.path().string(), "not a regular file", true},
      {"no entry point", VL_TF_NO_ENTRY_LIBRARY, "does not export 'vl_tf_entry'", true},
      {"ABI mismatch", VL_TF_C_BAD_ABI_PLUGIN, "TF ABI version 99.0", true},
      {"port mismatch", VL_TF_WRONG_PORT_PLUGIN, "differ from those of the running plugin", true},
      {"create fails", VL_TF_C_ACCUMULATOR_CREATE_FAIL_PLUGIN, "create refused", true},
      {"load_state fails", VL_TF_C_ACCUMULATOR_OTHER_STATE_PLUGIN, "not a c_accumulator state",
       true},
      {"first step error", VL_TF_C_ACCUMULATOR_STEP_ERROR_PLUGIN, "step refused", false},
      {"first step SIGSEGV", VL_TF_C_ACCUMULATOR_SEGV_STEP_PLUGIN, "crashed with SIGSEGV", false},
      {"first step SIGFPE", VL_TF_C_ACCUMULATOR_FPE_STEP_PLUGIN, "crashed with SIGFPE", false},
  };
  const std::vector<Acc> ref = Reference(6);
  for (const BadCase& c : cases) {
    SCOPED_TRACE(c.what);
    Rig r;
    for (uint64_t k = 0; k < 2; ++k) r.Run(k);
    EXPECT_EQ(r.chain->RequestSwap({"acc", c.plugin, {}, "test"}, 2), !c.decided_at_request);
    EXPECT_EQ(r.chain->swaps().size(), c.decided_at_request ? 1u : 0u);
    for (uint64_t k = 2; k < 6; ++k) {
      const Acc got = r.Run(k);
      EXPECT_EQ(got.hash, ref[k].hash) << "window " << k;
      EXPECT_EQ(got.count, ref[k].count) << "window " << k;
    }
    ASSERT_EQ(r.chain->swaps().size(), 1u);
    const SwapRecord& s = r.chain->swaps()[0];
    EXPECT_FALSE(s.ok);
    EXPECT_EQ(s.window, 2u);
    EXPECT_HAS(s.reason, c.reason);
    if (!c.decided_at_request) {
      EXPECT_HAS(s.reason, "the old plugin keeps running");
    }
  }
}

// A paused run decides a swap at once (DecideSwapNow): a throwaway instance steps on the inputs of
// the last window run; the pending instance is applied at the paused window with the state of
// the old one as it was then, so the outputs equal those of a swap decided by its first step.
TEST(HotSwap, DecideSwapNowAcceptsAtThePausedWindowWithoutChangingWhatRuns) {
  const std::vector<Acc> ref = Reference(6);
  Rig r;
  std::vector<SwapRecord> heard;
  r.chain->set_swap_listener([&](const SwapRecord& s) { heard.push_back(s); });
  EXPECT_FALSE(r.chain->DecideSwapNow("acc", 1)) << "nothing pending";
  for (uint64_t k = 0; k < 3; ++k) r.Run(k);
  ASSERT_TRUE(r.chain->RequestSwap({"acc", VL_TF_C_ACCUMULATOR_V2_PLUGIN, {}, "test"}, 3));
  ASSERT_TRUE(r.chain->DecideSwapNow("acc", 1));
  ASSERT_EQ(heard.size(), 1u) << "not answered at once";
  EXPECT_TRUE(heard[0].ok) << heard[0].reason;
  EXPECT_EQ(heard[0].window, 3u);
  EXPECT_HAS(heard[0].reason, "trial step (on the inputs of window 2");
  EXPECT_FALSE(r.chain->DecideSwapNow("acc", 1)) << "decided twice";
  for (uint64_t k = 3; k < 6; ++k) {
    const Acc got = r.Run(k);
    EXPECT_EQ(got.hash, ref[k].hash) << "window " << k << ": the trial step changed the state";
    EXPECT_EQ(got.count, ref[k].count + 1000) << "window " << k << ": v2 is not running";
  }
  EXPECT_EQ(heard.size(), 1u) << "reported again after an accepted swap";
  ASSERT_EQ(r.chain->swaps().size(), 1u);
  EXPECT_TRUE(r.chain->swaps()[0].ok);
  EXPECT_GT(r.chain->swaps()[0].apply_ms, 0.0) << "the record was not completed in Run";
}

TEST(HotSwap, DecideSwapNowRefusesAFailingOrCrashingTrialStepAndChangesNothing) {
  const std::vector<Acc> ref = Reference(5);
  for (const char* plugin :
       {VL_TF_C_ACCUMULATOR_STEP_ERROR_PLUGIN, VL_TF_C_ACCUMULATOR_SEGV_STEP_PLUGIN}) {
    SCOPED_TRACE(plugin);
    Rig r;
    for (uint64_t k = 0; k < 2; ++k) r.Run(k);
    ASSERT_TRUE(r.chain->RequestSwap({"acc", plugin, {}, "test"}, 2));
    ASSERT_TRUE(r.chain->DecideSwapNow("acc", 1));
    ASSERT_EQ(r.chain->swaps().size(), 1u);
    EXPECT_FALSE(r.chain->swaps()[0].ok);
    EXPECT_EQ(r.chain->swaps()[0].window, 2u);
    EXPECT_HAS(r.chain->swaps()[0].reason, "the old plugin keeps running");
    for (uint64_t k = 2; k < 5; ++k) {
      const Acc got = r.Run(k);
      EXPECT_EQ(got.hash, ref[k].hash) << "window " << k;
      EXPECT_EQ(got.count, ref[k].count) << "window " << k;
    }
    EXPECT_EQ(r.chain->swaps().size(), 1u);
  }
}

TEST(HotSwap, RefusesAnUnknownTfAndASecondSwapWhileOneIsPending) {
  Rig r;
  r.Run(0);
  EXPECT_FALSE(r.chain->RequestSwap({"nope", VL_TF_C_ACCUMULATOR_V2_PLUGIN, {}, "test"}, 1));
  EXPECT_HAS(r.chain->swaps().back().reason, "no transfer function 'nope' (it has: acc)");
  EXPECT_TRUE(r.chain->RequestSwap({"acc", VL_TF_C_ACCUMULATOR_V2_PLUGIN, {}, "test"}, 1));
  EXPECT_FALSE(r.chain->RequestSwap({"acc", VL_TF_C_ACCUMULATOR_PLUGIN, {}, "test"}, 1));
  EXPECT_HAS(r.chain->swaps().back().reason, "already pending for window 1");
  EXPECT_EQ(r.Run(1).count, 2u + 1000u);
}

// A live run loads the plugin on a loader thread while the loop goes on (the control path):
// windows run between BeginSwap and AdoptSwap with the old plugin, the swap takes effect at the
// window it is adopted for, and a second swap of the TF is refused while the first is loading.
TEST(HotSwap, LoadsOnAnotherThreadWhileTheOldPluginRunsAndTakesEffectWhenAdopted) {
  const std::vector<Acc> ref = Reference(8);
  Rig r;
  for (uint64_t k = 0; k < 2; ++k) r.Run(k);
  std::optional<TfChain::SwapLoad> s =
      r.chain->BeginSwap({"acc", VL_TF_C_ACCUMULATOR_V2_PLUGIN, {}, "test"}, 2);
  ASSERT_TRUE(s.has_value()) << r.chain->swaps().back().reason;
  EXPECT_FALSE(r.chain->BeginSwap({"acc", VL_TF_C_ACCUMULATOR_PLUGIN, {}, "test"}, 2));
  EXPECT_HAS(r.chain->swaps().back().reason, "already loading");
  std::thread loader([&] { TfChain::Load(*s); });
  for (uint64_t k = 2; k < 4; ++k) EXPECT_EQ(r.Run(k).count, ref[k].count) << "window " << k;
  loader.join();
  EXPECT_TRUE(s->record.ok) << s->record.reason;
  EXPECT_GT(s->record.load_ms, 0.0);
  EXPECT_EQ(s->record.sha256, Sha256OfFile(VL_TF_C_ACCUMULATOR_V2_PLUGIN));
  ASSERT_TRUE(r.chain->AdoptSwap(std::move(*s), 4));
  for (uint64_t k = 4; k < 6; ++k) {
    const Acc got = r.Run(k);
    EXPECT_EQ(got.hash, ref[k].hash) << "window " << k << ": the state was not handed over";
    EXPECT_EQ(got.count, ref[k].count + 1000) << "window " << k << ": v2 is not running";
  }
  ASSERT_EQ(r.chain->swaps().size(), 2u);
  EXPECT_EQ(r.chain->swaps()[1].window, 4u) << "the window it was adopted for";
  EXPECT_TRUE(r.chain->swaps()[1].ok) << r.chain->swaps()[1].reason;
  // A load that failed on the loader thread is refused when adopted, with its reason.
  std::optional<TfChain::SwapLoad> bad =
      r.chain->BeginSwap({"acc", VL_TF_C_ACCUMULATOR_PLUGIN ".missing", {}, "test"}, 6);
  ASSERT_TRUE(bad.has_value());
  TfChain::Load(*bad);
  EXPECT_FALSE(r.chain->AdoptSwap(std::move(*bad), 6));
  EXPECT_HAS(r.chain->swaps().back().reason, "no such file");
  EXPECT_EQ(r.Run(6).count, ref[6].count + 1000) << "v2 keeps running";
}

TEST(HotSwap, WatchPluginsSwapsInARebuiltLibraryOnlyOnceItIsCompleteAndStable) {
  TempDir dir;
  const std::filesystem::path so = dir / "libacc.so";
  std::filesystem::copy_file(VL_TF_C_ACCUMULATOR_PLUGIN, so);
  const uint64_t n = 600;  // windows at most; a load takes a few of them (loader thread)
  const std::vector<Acc> ref = Reference(n);
  Rig r(so);
  std::ostringstream log;
  ControlOptions o;
  o.topic = false;  // no DDS: only the watcher
  o.watch_plugins = true;
  o.watch_period = std::chrono::milliseconds(0);  // poll before every window
  RunController control(*r.chain, o, log);
  uint64_t k = 0;
  const auto window = [&] {
    EXPECT_TRUE(control.BeforeWindow(k));
    const Acc got = r.Run(k);
    control.AfterWindow(k);
    return got;
  };
  // Windows (1 ms apart, like a fast run) until the chain has `swaps` records (a refusal: the
  // old plugin runs throughout).
  const auto until_swaps = [&](std::size_t swaps) {
    while (r.chain->swaps().size() < swaps && k < n) {
      const Acc got = window();
      const bool v2 = r.chain->swaps().size() == swaps && r.chain->swaps().back().ok;
      EXPECT_EQ(got.count, ref[k].count + (v2 ? 1000 : 0)) << "window " << k;
      ++k;
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    ASSERT_EQ(r.chain->swaps().size(), swaps) << "no swap decided within " << n << " windows";
    ASSERT_LT(k, n);
  };
  EXPECT_EQ(window().count, ref[k++].count);  // the first poll learns the file
  // A rebuild being written: half of v2. Seen changed once, then unchanged: tried and refused
  // (not an error of the run), never loaded.
  const std::string v2 = testing::ReadFile(VL_TF_C_ACCUMULATOR_V2_PLUGIN);
  testing::WriteFile(so, v2.substr(0, v2.size() / 2));
  EXPECT_EQ(window().count, ref[k++].count);  // changed: wait one poll
  until_swaps(1);
  EXPECT_FALSE(r.chain->swaps()[0].ok);
  EXPECT_HAS(r.chain->swaps()[0].reason, "still being written");
  for (int i = 0; i < 3; ++i) EXPECT_EQ(window().count, ref[k++].count);  // not retried
  EXPECT_EQ(r.chain->swaps().size(), 1u);
  testing::WriteFile(so, v2);                 // the rebuild finished
  EXPECT_EQ(window().count, ref[k++].count);  // changed: wait one poll
  const uint64_t stable = k;                  // the poll that finds it stable starts the load
  // Adopted for the window after its loading is done; then decided by its first step there.
  while (r.chain->swaps().size() < 2 && k < n) {
    const Acc got = window();
    const bool v2_ran = got.count == ref[k].count + 1000;
    EXPECT_EQ(r.chain->swaps().size() == 2, v2_ran) << "window " << k;
    if (!v2_ran) {
      EXPECT_EQ(got.count, ref[k].count) << "window " << k;
    }
    ++k;
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  ASSERT_EQ(r.chain->swaps().size(), 2u);
  const uint64_t at = k - 1;  // v2's first step
  EXPECT_GE(at, stable);
  EXPECT_EQ(window().count, ref[k++].count + 1000);  // and it stays
  EXPECT_TRUE(r.chain->swaps()[1].ok) << r.chain->swaps()[1].reason;
  EXPECT_EQ(r.chain->swaps()[1].window, at);
  EXPECT_GT(r.chain->swaps()[1].load_ms, 0.0);
  ASSERT_EQ(control.events().size(), 2u);
  EXPECT_EQ(control.events()[1].origin, "watch");
  EXPECT_EQ(control.events()[1].window, at);
  EXPECT_HAS(log.str(), "control: window " + std::to_string(at) + ": swap (watch) done");
}

TEST(HotSwap, CheckSharedObjectFileAcceptsARealPlugin) {
  EXPECT_EQ(CheckSharedObjectFile(VL_TF_C_ACCUMULATOR_PLUGIN), "");
}

TEST(HotSwap, RunGuardedReturnsZeroWhenNothingCrashesAndRestoresTheHandlers) {
  // The handler before the call is SIG_DFL, or a sanitizer's own (ASan installs one).
  struct sigaction before {};
  sigaction(SIGSEGV, nullptr, &before);
  int calls = 0;
  EXPECT_EQ(RunGuarded([](void* c) { ++*static_cast<int*>(c); }, &calls), 0);
  EXPECT_EQ(calls, 1);
  struct sigaction now {};
  sigaction(SIGSEGV, nullptr, &now);
  EXPECT_EQ(now.sa_handler, before.sa_handler);
}

}  // namespace
}  // namespace vorloop::orchestrator
