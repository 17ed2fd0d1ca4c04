#include <algorithm>
#include <cstdint>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "common/transport/histogram.h"

namespace vt = vorloop::transport;
using std::chrono::nanoseconds;

namespace {

TEST(LogHistogram, BucketsTileTheValueRangeWithoutGaps) {
  EXPECT_EQ(vt::LogHistogram::BucketOf(0), 0);
  EXPECT_EQ(vt::LogHistogram::BucketOf(31), 31);
  for (int b = 0; b + 1 < vt::LogHistogram::kBuckets; ++b) {
    ASSERT_EQ(vt::LogHistogram::BucketHigh(b) + 1, vt::LogHistogram::BucketLow(b + 1)) << b;
    ASSERT_EQ(vt::LogHistogram::BucketOf(vt::LogHistogram::BucketLow(b)), b);
    ASSERT_EQ(vt::LogHistogram::BucketOf(vt::LogHistogram::BucketHigh(b)), b);
  }
  // Relative bucket width stays within 1/32 above the linear range.
  for (int b = 32; b < vt::LogHistogram::kBuckets; ++b) {
    const double w =
        static_cast<double>(vt::LogHistogram::BucketHigh(b) - vt::LogHistogram::BucketLow(b) + 1);
    ASSERT_LE(w / static_cast<double>(vt::LogHistogram::BucketLow(b)), 1.0 / 32 + 1e-12);
  }
  EXPECT_EQ(vt::LogHistogram::BucketOf(UINT64_MAX), vt::LogHistogram::kBuckets - 1);
}

TEST(LogHistogram, QuantilesMatchSortedSamplesWithinBucketResolution) {
  std::mt19937_64 rng(12345);
  std::lognormal_distribution<double> dist(11.5, 0.6);  // ~100 us, long right tail
  std::vector<int64_t> xs(20000);
  vt::LogHistogram h;
  for (auto& x : xs) {
    x = static_cast<int64_t>(dist(rng));
    h.Record(nanoseconds(x));
  }
  std::sort(xs.begin(), xs.end());
  ASSERT_EQ(h.count(), xs.size());
  EXPECT_EQ(h.min().count(), xs.front());
  EXPECT_EQ(h.max().count(), xs.back());
  for (double q : {0.01, 0.25, 0.5, 0.9, 0.99, 0.999}) {
    const auto rank = static_cast<size_t>(std::ceil(q * static_cast<double>(xs.size()))) - 1;
    const double exact = static_cast<double>(xs[rank]);
    const double got = static_cast<double>(h.Quantile(q).count());
    EXPECT_NEAR(got, exact, exact / 32 + 1) << "q=" << q;
  }
}

TEST(LogHistogram, EmptyAndSingleValue) {
  vt::LogHistogram h;
  EXPECT_EQ(h.median().count(), 0);
  EXPECT_EQ(h.count(), 0u);
  h.Record(nanoseconds(123456));
  EXPECT_EQ(h.median().count(), 123456);  // clamped to [min, max]
  EXPECT_EQ(h.p99().count(), 123456);
  EXPECT_EQ(h.mean().count(), 123456);
  h.Record(nanoseconds(-5));  // negative durations count as 0
  EXPECT_EQ(h.min().count(), 0);
  EXPECT_NE(h.ToJson().find("\"count\":2"), std::string::npos) << h.ToJson();
}

}  // namespace
