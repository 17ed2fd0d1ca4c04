#include "common/transport/histogram.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdio>

namespace vorloop::transport {

int LogHistogram::BucketOf(uint64_t ns) {
  constexpr uint64_t kLinear = uint64_t{1} << kSubBits;
  if (ns < kLinear) return static_cast<int>(ns);
  const int e = std::bit_width(ns) - 1;  // floor(log2(ns)) >= kSubBits
  if (e > kMaxLog2) return kBuckets - 1;
  const int shift = e - kSubBits;
  const int sub = static_cast<int>((ns >> shift) - kLinear);  // 0 .. 2^kSubBits - 1
  return ((e - kSubBits + 1) << kSubBits) + sub;
}

uint64_t LogHistogram::BucketLow(int bucket) {
  constexpr int kLinear = 1 << kSubBits;
  if (bucket < kLinear) return static_cast<uint64_t>(bucket);
  const int group = bucket >> kSubBits;  // >= 1
  const int shift = group - 1;           // = e - kSubBits
  const uint64_t sub = static_cast<uint64_t>(bucket & (kLinear - 1));
  return (kLinear + sub) << shift;
}

uint64_t LogHistogram::BucketHigh(int bucket) {
  constexpr int kLinear = 1 << kSubBits;
  if (bucket < kLinear) return static_cast<uint64_t>(bucket);
  const int shift = (bucket >> kSubBits) - 1;
  return BucketLow(bucket) + (uint64_t{1} << shift) - 1;
}

void LogHistogram::Record(std::chrono::nanoseconds d) {
  const uint64_t ns = d.count() > 0 ? static_cast<uint64_t>(d.count()) : 0;
  ++counts_[static_cast<size_t>(BucketOf(ns))];
  ++count_;
  min_ns_ = std::min(min_ns_, ns);
  max_ns_ = std::max(max_ns_, ns);
  sum_ns_ += static_cast<long double>(ns);
}

std::chrono::nanoseconds LogHistogram::mean() const {
  if (count_ == 0) return std::chrono::nanoseconds(0);
  return std::chrono::nanoseconds(static_cast<int64_t>(std::llround(sum_ns_ / count_)));
}

std::chrono::nanoseconds LogHistogram::Quantile(double q) const {
  if (count_ == 0) return std::chrono::nanoseconds(0);
  q = std::clamp(q, 0.0, 1.0);
  // Rank of the quantile sample, 1-based: the smallest rank r with r >= q * count.
  const uint64_t rank =
      std::max<uint64_t>(1, static_cast<uint64_t>(std::ceil(q * static_cast<double>(count_))));
  uint64_t seen = 0;
  for (int b = 0; b < kBuckets; ++b) {
    seen += counts_[static_cast<size_t>(b)];
    if (seen >= rank) {
      const uint64_t mid = BucketLow(b) + (BucketHigh(b) - BucketLow(b)) / 2;
      return std::chrono::nanoseconds(static_cast<int64_t>(std::clamp(mid, min_ns_, max_ns_)));
    }
  }
  return std::chrono::nanoseconds(static_cast<int64_t>(max_ns_));
}

std::string LogHistogram::ToJson() const {
  const auto us = [](std::chrono::nanoseconds d) { return static_cast<double>(d.count()) / 1e3; };
  char buf[256];
  std::snprintf(buf, sizeof buf,
                "{\"count\":%llu,\"min_us\":%.1f,\"median_us\":%.1f,\"p99_us\":%.1f,"
                "\"max_us\":%.1f,\"mean_us\":%.1f}",
                static_cast<unsigned long long>(count_), us(min()), us(median()), us(p99()),
                us(max()), us(mean()));
  return buf;
}

}  // namespace vorloop::transport
