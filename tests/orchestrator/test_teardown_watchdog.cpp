// TeardownWatchdog (orchestrator/teardown_watchdog.h): the action runs only when the teardown
// outlasts its limit, with the run's exit status and a message that says what happened.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <mutex>
#include <string>
#include <thread>

#include "orchestrator/teardown_watchdog.h"

namespace vorloop::orchestrator {
namespace {

using namespace std::chrono_literals;

struct Recorded {
  std::mutex mu;
  int calls = 0;
  int code = -1;
  std::string message;
};

TeardownWatchdog::Action RecordInto(Recorded* r) {
  return [r](int code, const std::string& message) {
    std::lock_guard<std::mutex> lock(r->mu);
    ++r->calls;
    r->code = code;
    r->message = message;
  };
}

TEST(TeardownWatchdog, ATeardownThatOutlastsTheLimitEndsWithTheRunsStatus) {
  Recorded r;
  {
    TeardownWatchdog w(RecordInto(&r));
    w.Arm(50ms, 130, "/x/summary.json");
    std::this_thread::sleep_for(400ms);  // a teardown that hangs
    std::lock_guard<std::mutex> lock(r.mu);
    EXPECT_EQ(r.calls, 1);
    EXPECT_EQ(r.code, 130);
    EXPECT_NE(r.message.find("/x/summary.json"), std::string::npos) << r.message;
    EXPECT_NE(r.message.find("did not finish within 50 ms"), std::string::npos) << r.message;
    EXPECT_NE(r.message.find("exiting with status 130"), std::string::npos) << r.message;
  }
}

TEST(TeardownWatchdog, ATeardownThatFinishesInTimeEndsNothing) {
  Recorded r;
  const auto t0 = std::chrono::steady_clock::now();
  {
    TeardownWatchdog w(RecordInto(&r));
    w.Arm(10s, 0, "summary.json");
    std::this_thread::sleep_for(20ms);
    w.Disarm();
  }  // joins at once: Disarm wakes the watchdog
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 2s);
  EXPECT_EQ(r.calls, 0);
}

TEST(TeardownWatchdog, NeverArmedOrDisarmedFirstDoesNothing) {
  Recorded r;
  { TeardownWatchdog w(RecordInto(&r)); }
  {
    TeardownWatchdog w(RecordInto(&r));
    w.Disarm();
    w.Arm(1ms, 1, "summary.json");  // a run that was already torn down
    std::this_thread::sleep_for(50ms);
  }
  EXPECT_EQ(r.calls, 0);
}

}  // namespace
}  // namespace vorloop::orchestrator
