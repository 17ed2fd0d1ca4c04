// Seeded random streams of the brain (docs/model.md §1.4, 6.5).
//
// Every purpose gets its own documented stream derived from the master seed:
//   StreamSeed(master, purpose, id) = SplitMix64 finaliser applied to master, purpose and id in
//   turn.
// Purposes: kConnectivity (one stream per projection, id = projection index: weights then delays
// drawn per synapse in CSR order) and kPoisson (one stream per Poisson source, id = device index
// * 2^32 + channel). Each stream is a xoshiro256++ engine seeded from SplitMix64 as its authors
// recommend. Streams never depend on thread count or evaluation order. A stream's whole state is
// its four 64-bit words (state() / SetState()), which is what a checkpoint saves.
#pragma once

#include <cmath>
#include <cstdint>
#include <span>

namespace vorloop::brain {

/// kIndegree: the pre-neuron draws of a fixed_indegree projection (its own stream, so that the
/// weight and delay draws of kConnectivity are those of the same topology built by another rule).
enum class StreamPurpose : uint64_t { kConnectivity = 1, kPoisson = 2, kIndegree = 3 };

/// SplitMix64 step (Steele, Lea, Flood 2014): advances *state and returns the next output.
inline uint64_t SplitMix64(uint64_t* state) {
  uint64_t z = (*state += 0x9e3779b97f4a7c15ULL);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

/// Seed of one stream; distinct (purpose, id) pairs give unrelated seeds.
inline uint64_t StreamSeed(uint64_t master_seed, StreamPurpose purpose, uint64_t id) {
  uint64_t s = master_seed;
  uint64_t a = SplitMix64(&s);
  s = a ^ static_cast<uint64_t>(purpose);
  a = SplitMix64(&s);
  s = a ^ id;
  return SplitMix64(&s);
}

/// One xoshiro256++ step on the state words s0..s3, which advance; *result is the output word.
/// U is uint64_t, or a GCC vector of uint64_t holding independent streams lane by lane
/// (PoissonStreams): the same operations, so each lane is exactly the scalar stream. Everything
/// by reference: clang refuses 512-bit vectors as arguments or results in clones without AVX-512.
template <class U>
[[gnu::always_inline]] inline void XoshiroStep(U& s0, U& s1, U& s2, U& s3, U& result) {
  const U sum = s0 + s3;
  result = ((sum << 23) | (sum >> 41)) + s0;
  const U t = s1 << 17;
  s2 ^= s0;
  s3 ^= s1;
  s1 ^= s2;
  s0 ^= s3;
  s2 ^= t;
  s3 = (s3 << 45) | (s3 >> 19);
}

/// xoshiro256++ (Blackman, Vigna 2019): 256-bit state, period 2^256 - 1.
class Xoshiro256pp {
 public:
  explicit Xoshiro256pp(uint64_t seed = 0) { Seed(seed); }
  void Seed(uint64_t seed) {
    uint64_t sm = seed;
    for (uint64_t& w : s_) w = SplitMix64(&sm);
  }
  uint64_t Next() {
    uint64_t result;
    XoshiroStep(s_[0], s_[1], s_[2], s_[3], result);
    return result;
  }
  /// Uniform on [0, 1) with 53 random bits.
  double Uniform() { return UniformOf(Next()); }
  /// The uniform on [0, 1) that Uniform() makes of the output word x: its top 53 bits, exactly.
  static double UniformOf(uint64_t x) { return static_cast<double>(x >> 11) * 0x1.0p-53; }
  /// Uniform on [lo, hi).
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform(); }
  /// Uniform integer in [0, n), n >= 1, exactly uniform (Lemire 2019: multiply-shift with
  /// rejection of the biased low products).
  uint64_t Below(uint64_t n) {
    unsigned __int128 m = static_cast<unsigned __int128>(Next()) * n;
    if (static_cast<uint64_t>(m) < n) {
      const uint64_t threshold = (0 - n) % n;
      while (static_cast<uint64_t>(m) < threshold) {
        m = static_cast<unsigned __int128>(Next()) * n;
      }
    }
    return static_cast<uint64_t>(m >> 64);
  }
  static constexpr int kStateWords = 4;
  /// The engine state s_0..s_3 (kStateWords words): a stream continues exactly from it.
  const uint64_t* state() const { return s_; }
  /// Continues from a state returned by state(). The all-zero state is not a valid xoshiro state
  /// (it stays zero forever); callers restoring saved words refuse it first.
  void SetState(std::span<const uint64_t, kStateWords> words) {
    for (int i = 0; i < kStateWords; ++i) s_[i] = words[static_cast<size_t>(i)];
  }

 private:
  uint64_t s_[4];
};

/// Poisson count with mean mu = exp(-log_p0) given p0 = exp(-mu), by sequential inversion of one
/// uniform (exact; expected mu + 1 iterations, fine for the mu <= 1 of this model). The count is
/// capped at 65535 (16-bit multiplicity).
inline int PoissonCount(double mu, double p0, double u) {
  int n = 0;
  double p = p0;
  double cdf = p0;
  while (u >= cdf && n < 65535) {
    ++n;
    p *= mu / n;
    const double next = cdf + p;
    if (next == cdf) break;  // the remaining tail is below double resolution
    cdf = next;
  }
  return n;
}

}  // namespace vorloop::brain
