// The closed loop (RunWindows) over fake participants: the order of the calls in a window, the
// one-window latency of the TFs, how a failure stops the run, and a run resumed at window k.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <csignal>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "orchestrator/closed_loop.h"
#include "orchestrator/participants.h"
#include "orchestrator/tf_chain.h"
#include "tests/orchestrator/fake_link.h"

namespace vorloop::orchestrator {
namespace {

using testing::CallLog;
using testing::FakeLink;
using testing::LogObserver;

constexpr const char* kNoneType = "vorloop::test::None";

void QuietLog(int32_t, std::string_view, std::string_view) {}

/// Links, TFs and observers of one test run.
struct Loop {
  std::shared_ptr<CallLog> log = std::make_shared<CallLog>();
  std::vector<FakeLink*> fakes;
  std::unique_ptr<LinkSet> links;
  std::unique_ptr<TfChain> tfs;
  std::vector<std::unique_ptr<RunObserver>> observers;
  std::vector<LogObserver*> obs;
  LoopTimings timings;
  int64_t next_window{-1};

  /// `names[0]` publishes and reads kBytesType (the TF loops through it); the others publish a
  /// type no TF reads and accept nothing.
  explicit Loop(const std::vector<std::string>& names, const char* plugin = VL_TF_C_ECHO_PLUGIN,
                int n_observers = 2) {
    std::vector<std::unique_ptr<Link>> v;
    for (std::size_t i = 0; i < names.size(); ++i) {
      FakeLink::Ports ports;
      if (i > 0) ports = {kNoneType, kNoneType, {}};
      auto l = std::make_unique<FakeLink>(names[i], "test", log, ports);
      fakes.push_back(l.get());
      v.push_back(std::move(l));
    }
    links = std::make_unique<LinkSet>(std::move(v));
    std::vector<PluginSpec> plugins;
    if (plugin != nullptr) plugins.push_back({"echo", plugin, "", "test.yaml:1", {}});
    tfs = std::make_unique<TfChain>(plugins, links->links(), QuietLog);
    for (int i = 0; i < n_observers; ++i) {
      auto o = std::make_unique<LogObserver>("o" + std::to_string(i + 1), log);
      obs.push_back(o.get());
      observers.push_back(std::move(o));
    }
  }

  void Run(uint64_t first, uint64_t last, int windows_per_trial,
           const std::function<void(int, uint64_t)>& at_trial_end = nullptr) {
    const auto end = [&](int trial, uint64_t next) {
      log->Add("at_trial_end " + std::to_string(trial) + " " + std::to_string(next));
      if (at_trial_end) at_trial_end(trial, next);
    };
    RunWindows(*links, *tfs, observers, /*run_id=*/7, first, last, windows_per_trial, 10'000'000,
               end, &timings, &next_window);
  }
};

/// What windows [first, last) of Loop({"a", "b", "c"}) with the echo TF on "a" must call, in
/// order. The observers' "after" of a window inside a trial comes during the next window's step
/// (after its "before", ahead of its links); at a trial's or the run's last window at once.
std::vector<std::string> ExpectedRun(uint64_t first, uint64_t last, int windows_per_trial,
                                     const std::vector<std::string>& names) {
  std::vector<std::string> w;
  const auto trial_end = [&](uint64_t k) {
    return (k + 1) % static_cast<uint64_t>(windows_per_trial) == 0;
  };
  for (uint64_t k = first; k < last; ++k) {
    const std::string ks = std::to_string(k);
    w.push_back("before o1 " + ks);
    w.push_back("before o2 " + ks);
    if (k > first && !trial_end(k - 1)) {
      w.push_back("after o1 " + std::to_string(k - 1));
      w.push_back("after o2 " + std::to_string(k - 1));
    }
    for (const std::string& n : names) w.push_back("step " + n + " " + ks);
    for (const char* c :
         {"tf:encode a", "tf:clear a", "tf:merge a vorloop::test::Bytes", "tf:finish a"})
      w.push_back(c);
    if (trial_end(k) || k + 1 == last) {
      w.push_back("after o1 " + ks);
      w.push_back("after o2 " + ks);
    }
    if (trial_end(k)) {
      const std::string t = std::to_string((k + 1) / static_cast<uint64_t>(windows_per_trial));
      w.push_back("trial o1 " + t);
      w.push_back("trial o2 " + t);
      w.push_back("at_trial_end " + t + " " + std::to_string(k + 1));
    }
  }
  return w;
}

TEST(RunWindows, CallsObserversLinksTfsThenTrialEndsInThisOrder) {
  Loop loop({"a", "b", "c"});
  loop.Run(0, 4, 2);
  EXPECT_EQ(loop.log->calls, ExpectedRun(0, 4, 2, {"a", "b", "c"}));
  EXPECT_EQ(loop.next_window, 4);
  EXPECT_EQ(loop.links->next_window(), 4u);
  EXPECT_EQ(loop.timings.round_trip.count(), 4u);
  EXPECT_EQ(loop.timings.tf.count(), 4u);
  // Every link simulated windows of the LinkSet's length (10 ms).
  for (FakeLink* f : loop.fakes) EXPECT_EQ(f->last_duration_ns(), 10'000'000u) << f->name();
}

TEST(RunWindows, WhatTheTfsWriteAfterWindowKIsWhatTheLinkSeesInWindowKPlusOne) {
  Loop loop({"a"});
  FakeLink* a = loop.fakes[0];
  // After window k's TFs the link holds window k's output and, as its next input, the TF's copy
  // of it (the echo TF writes its input through).
  int checked = 0;
  loop.obs[0]->after_window = [&](uint64_t k) {
    ASSERT_EQ(a->input().size(), 1u);
    EXPECT_EQ(a->input()[0].second, testing::U64Bytes(a->produced().at(k))) << "window " << k;
    ++checked;
  };
  loop.Run(0, 6, 3);
  EXPECT_EQ(checked, 6);
  ASSERT_EQ(a->seen_inputs().size(), 6u);
  EXPECT_EQ(a->seen_inputs().at(0), 0u) << "window 0 runs on empty inputs";
  for (uint64_t k = 0; k + 1 < 6; ++k)
    EXPECT_EQ(a->seen_inputs().at(k + 1), a->produced().at(k)) << "window " << k + 1;
  // output = input + 1 with a one-window delay: window k sees k.
  for (uint64_t k = 0; k < 6; ++k) EXPECT_EQ(a->seen_inputs().at(k), k);
}

TEST(RunWindows, AnEmptyTfChainStepsTheLinksOnEmptyInputs) {
  Loop loop({"a", "b"}, /*plugin=*/nullptr);
  EXPECT_EQ(loop.tfs->size(), 0u);
  EXPECT_TRUE(loop.tfs->DescribeBindings().empty());
  loop.Run(0, 3, 3);
  EXPECT_TRUE(loop.log->With("tf:").empty());
  EXPECT_EQ(loop.log->With("step ").size(), 6u);
  for (uint64_t k = 0; k < 3; ++k) EXPECT_EQ(loop.fakes[0]->seen_inputs().at(k), 0u);
  EXPECT_EQ(loop.log->With("at_trial_end"), std::vector<std::string>{"at_trial_end 1 3"});
}

TEST(RunWindows, AFailingLinkStopsTheRunAtThatWindowNamingItAndTheWindow) {
  Loop loop({"a", "b", "c"});
  loop.fakes[1]->FailAt(3);
  std::string message;
  try {
    loop.Run(0, 10, 2);
  } catch (const std::runtime_error& e) {
    message = e.what();
  }
  EXPECT_NE(message.find("participant 'b'"), std::string::npos) << message;
  EXPECT_NE(message.find("window 3"), std::string::npos) << message;
  EXPECT_NE(message.find("injected failure"), std::string::npos) << message;
  EXPECT_EQ(loop.next_window, 3) << "the window that failed";

  // Windows 0..2 complete (trial 1 ended at window 1) and observed (window 2 during window 3's
  // step); in window 3, 'a' (before 'b') ran, 'b' failed, 'c' was not stepped; no TF, observer or
  // trial end after that.
  std::vector<std::string> expected = ExpectedRun(0, 2, 2, {"a", "b", "c"});
  for (const char* c :
       {"before o1 2", "before o2 2", "step a 2", "step b 2", "step c 2", "tf:encode a",
        "tf:clear a", "tf:merge a vorloop::test::Bytes", "tf:finish a", "before o1 3",
        "before o2 3", "after o1 2", "after o2 2", "step a 3", "step b 3"})
    expected.push_back(c);
  EXPECT_EQ(loop.log->calls, expected);
  EXPECT_EQ(loop.fakes[2]->seen_inputs().size(), 3u);
  EXPECT_EQ(loop.log->With("at_trial_end"), std::vector<std::string>{"at_trial_end 1 2"});
}

TEST(RunWindows, AWindowThatFailsWhileTheObserversFailTooReportsBoth) {
  Loop loop({"a", "b"});
  loop.fakes[1]->FailAt(2);
  loop.obs[0]->after_window = [](uint64_t k) {
    if (k == 1) throw std::runtime_error("cycles.csv: No space left on device");
  };
  std::string message;
  try {
    loop.Run(0, 10, 10);
  } catch (const std::runtime_error& e) {
    message = e.what();
  }
  EXPECT_NE(message.find("participant 'b' failed window 2: injected failure"), std::string::npos)
      << message;
  EXPECT_NE(message.find("cycles.csv: No space left on device"), std::string::npos) << message;
  EXPECT_EQ(loop.next_window, 2);
}

TEST(RunWindows, LinkSetStepReportsTheFailedParticipant) {
  Loop loop({"a", "b"});
  loop.fakes[1]->FailAt(0);
  const LinkStepResult r = loop.links->Step(0);
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.participant, "b");
  EXPECT_EQ(r.detail, "participant 'b' failed window 0: injected failure");
  EXPECT_EQ(loop.links->next_window(), 0u) << "a failed window is not done";
  EXPECT_EQ(loop.links->Find("b"), loop.fakes[1]);
  EXPECT_EQ(loop.links->Find("x"), nullptr);
  EXPECT_EQ(loop.links->FindRole("test"), loop.fakes[0]);
  EXPECT_EQ(loop.links->TimingsJson(), "{}");
  EXPECT_EQ(loop.links->Stop("test"), "");
}

TEST(RunWindows, AFailingTfStopsTheRunNamingThePluginAndTheWindow) {
  Loop loop({"a", "b"}, VL_TF_C_ECHO_FAIL_PLUGIN);  // fails from window 2 on
  std::string message;
  try {
    loop.Run(0, 10, 5);
  } catch (const std::runtime_error& e) {
    message = e.what();
  }
  EXPECT_NE(message.find("transfer functions"), std::string::npos) << message;
  EXPECT_NE(message.find("'echo'"), std::string::npos) << message;
  EXPECT_NE(message.find("window 2"), std::string::npos) << message;
  EXPECT_EQ(loop.next_window, 2);
  EXPECT_TRUE(loop.log->With("after o1 2").empty());
  // Window 1, whose observers were to run during window 2, was observed before the loop ended.
  EXPECT_EQ(loop.log->With("after o1 1").size(), 1u);
  EXPECT_EQ(loop.log->With("step a").size(), 3u);
}

TEST(RunWindows, AStopRequestedMidTrialEndsTheLoopWithEveryFinishedWindowObserved) {
  Loop loop({"a"});
  std::atomic<int> stop{0};
  // Set while window 3 is computed (window 2's observers run then): window 3 completes, and
  // the loop ends before window 4 with window 3 observed.
  loop.obs[0]->after_window = [&](uint64_t k) {
    if (k == 2) stop = SIGINT;
  };
  try {
    RunWindows(*loop.links, *loop.tfs, loop.observers, 7, 0, 10, 10, 10'000'000, nullptr,
               &loop.timings, &loop.next_window, &stop);
    FAIL() << "no exception";
  } catch (const RunInterrupted& e) {
    EXPECT_EQ(e.signal(), SIGINT);
    EXPECT_NE(std::string(e.what()).find("before window 4"), std::string::npos) << e.what();
  }
  EXPECT_EQ(loop.next_window, 4);
  EXPECT_EQ(loop.log->With("step a").size(), 4u);
  for (uint64_t k = 0; k < 4; ++k) {
    EXPECT_EQ(loop.log->With("after o1 " + std::to_string(k)).size(), 1u) << k;
    EXPECT_EQ(loop.log->With("after o2 " + std::to_string(k)).size(), 1u) << k;
  }
}

TEST(RunWindows, AnObserverFailingWhileTheNextWindowIsComputedEndsTheRunAfterThatWindow) {
  Loop loop({"a", "b"});
  loop.obs[1]->after_window = [](uint64_t k) {
    if (k == 1) throw std::runtime_error("cycles.csv: No space left on device");
  };
  try {
    loop.Run(0, 10, 10);
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_EQ(std::string(e.what()), "cycles.csv: No space left on device");
  }
  // Window 1's observers ran during window 2's step, which was completed (every link stepped)
  // before the failure left the loop; window 2's transfer functions did not run.
  EXPECT_EQ(loop.next_window, 2);
  EXPECT_EQ(loop.links->next_window(), 3u);
  EXPECT_EQ(loop.log->With("step b").size(), 3u);
  EXPECT_EQ(loop.log->With("tf:finish").size(), 2u);
}

TEST(RunWindows, AnEncodeFailureNamesTheParticipantAndTheWindow) {
  Loop loop({"a"});
  loop.fakes[0]->FailEncode(true);
  try {
    loop.Run(0, 2, 2);
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("window 0"), std::string::npos) << m;
    EXPECT_NE(m.find("participant 'a'"), std::string::npos) << m;
  }
  EXPECT_EQ(loop.next_window, 0);
}

TEST(RunWindows, RunsFromANonZeroFirstWindowAfterResumeAtLikeTheUninterruptedRun) {
  constexpr int kPerTrial = 5;
  Loop reference({"a", "b"});
  reference.Run(0, 10, kPerTrial);

  // The first half, with the links' states and next inputs saved at the end of trial 1.
  std::vector<std::vector<uint8_t>> states, inputs;
  {
    Loop first({"a", "b"});
    first.Run(0, 5, kPerTrial, [&](int trial, uint64_t next) {
      EXPECT_EQ(trial, 1);
      for (Link* l : first.links->links()) {
        states.push_back(l->SaveState(next));
        std::vector<uint8_t> cdr;
        std::string why;
        ASSERT_TRUE(l->EncodeInput(&cdr, &why)) << why;
        inputs.push_back(cdr);
      }
    });
    ASSERT_EQ(first.next_window, 5);
  }
  ASSERT_EQ(states.size(), 2u);

  // New participants, loaded from it.
  Loop second({"a", "b"});
  for (std::size_t i = 0; i < 2; ++i) {
    Link* l = second.links->links()[i];
    l->LoadState(5, states[i]);
    std::string why;
    ASSERT_TRUE(l->DecodeInput(inputs[i], &why)) << why;
  }
  second.links->ResumeAt(5);
  EXPECT_EQ(second.links->next_window(), 5u);
  second.Run(5, 10, kPerTrial);

  EXPECT_EQ(second.next_window, 10);
  EXPECT_EQ(second.links->next_window(), 10u);
  // The same calls as the reference's second trial, and the same values.
  const auto& ref = reference.log->calls;
  const auto from = std::find(ref.begin(), ref.end(), "before o1 5");
  ASSERT_NE(from, ref.end());
  EXPECT_EQ(second.log->calls, std::vector<std::string>(from, ref.end()));
  EXPECT_EQ(second.log->With("at_trial_end"), std::vector<std::string>{"at_trial_end 2 10"});
  for (uint64_t k = 5; k < 10; ++k) {
    EXPECT_EQ(second.fakes[0]->seen_inputs().at(k), reference.fakes[0]->seen_inputs().at(k));
    EXPECT_EQ(second.fakes[0]->produced().at(k), reference.fakes[0]->produced().at(k));
  }
  EXPECT_EQ(second.fakes[0]->seen_inputs().count(4), 0u) << "window 4 was not simulated again";
}

TEST(RunWindows, AResumedRunEndsTrialsByTheAbsoluteWindow) {
  // Resumed mid-trial (window 7 of trials of 5): the first trial end is window 9, trial 2.
  Loop loop({"a"}, nullptr, 1);
  for (FakeLink* f : loop.fakes) {
    state::StateWriter w;
    w.Begin("fake_link", 1);
    w.Put("next_window", uint64_t{7});
    w.PutBytes("output", testing::U64Bytes(0));
    f->LoadState(7, w.bytes());
  }
  loop.links->ResumeAt(7);
  loop.Run(7, 12, 5);
  EXPECT_EQ(loop.log->With("before"),
            (std::vector<std::string>{"before o1 7", "before o1 8", "before o1 9", "before o1 10",
                                      "before o1 11"}));
  EXPECT_EQ(loop.log->With("trial"), std::vector<std::string>{"trial o1 2"});
  EXPECT_EQ(loop.log->With("at_trial_end"), std::vector<std::string>{"at_trial_end 2 10"});
}

}  // namespace
}  // namespace vorloop::orchestrator
