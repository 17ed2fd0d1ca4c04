// Fixed-bucket logarithmic histogram of durations (HDR-like): 32 linear sub-buckets per power of
// two, so a reported quantile is within 1/32 (3.1 %) of the true value. Values in nanoseconds,
// 1 ns .. 2^40 ns (about 18 minutes); larger values land in the last bucket. Record() is O(1),
// allocates nothing and takes no lock: the hot path of the barrier calls it every window.
#pragma once

#include <array>
#include <chrono>
#include <cstdint>
#include <string>

namespace vorloop::transport {

class LogHistogram {
 public:
  void Record(std::chrono::nanoseconds d);
  uint64_t count() const { return count_; }
  std::chrono::nanoseconds min() const { return std::chrono::nanoseconds(count_ ? min_ns_ : 0); }
  std::chrono::nanoseconds max() const { return std::chrono::nanoseconds(max_ns_); }
  std::chrono::nanoseconds mean() const;
  /// The q-quantile (0 <= q <= 1): midpoint of the bucket that holds it, clamped to [min, max].
  std::chrono::nanoseconds Quantile(double q) const;
  std::chrono::nanoseconds median() const { return Quantile(0.5); }
  std::chrono::nanoseconds p99() const { return Quantile(0.99); }
  void Clear() { *this = LogHistogram(); }
  /// {"count":..,"min_us":..,"median_us":..,"p99_us":..,"max_us":..,"mean_us":..}
  std::string ToJson() const;

  static constexpr int kSubBits = 5;  // 32 sub-buckets per octave
  static constexpr int kMaxLog2 = 40;
  static constexpr int kBuckets = (kMaxLog2 - kSubBits + 2) << kSubBits;
  static int BucketOf(uint64_t ns);
  static uint64_t BucketLow(int bucket);   // smallest value in the bucket
  static uint64_t BucketHigh(int bucket);  // largest value in the bucket

 private:
  std::array<uint64_t, kBuckets> counts_{};
  uint64_t count_{0};
  uint64_t min_ns_{UINT64_MAX};
  uint64_t max_ns_{0};
  long double sum_ns_{0};
};

}  // namespace vorloop::transport
