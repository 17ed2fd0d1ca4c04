#include "brain_server/poisson_streams.h"

#include <cstring>

// The vector helpers take GCC vectors by value; they are internal and always inlined, so no call
// with a vector argument crosses an ABI boundary (-Wpsabi does not apply).
#pragma GCC diagnostic ignored "-Wpsabi"

namespace vorloop::brain {

namespace {

constexpr int kLanes = 8;
typedef uint64_t VU __attribute__((vector_size(8 * kLanes)));
typedef int64_t VI __attribute__((vector_size(8 * kLanes)));
typedef double VD __attribute__((vector_size(8 * kLanes)));

[[gnu::always_inline]] inline VU Rotl(VU x, int k) { return (x << k) | (x >> (64 - k)); }

template <class V, class T>
[[gnu::always_inline]] inline V Load(const T* p) {
  V v;
  std::memcpy(&v, p, sizeof v);
  return v;
}

template <class V, class T>
[[gnu::always_inline]] inline void Store(T* p, V v) {
  std::memcpy(p, &v, sizeof v);
}

}  // namespace

void PoissonStreams::Resize(size_t n) {
  for (auto& w : s_) w.assign(n, 0);
}

void PoissonStreams::Seed(size_t i, uint64_t seed) {
  const Xoshiro256pp x(seed);
  SetState(i, std::span<const uint64_t, kWords>(x.state(), kWords));
}

void PoissonStreams::State(size_t i, uint64_t out[kWords]) const {
  for (int w = 0; w < kWords; ++w) out[w] = s_[w][i];
}

void PoissonStreams::SetState(size_t i, std::span<const uint64_t, kWords> words) {
  for (int w = 0; w < kWords; ++w) s_[w][i] = words[static_cast<size_t>(w)];
}

// Eight sources per iteration: xoshiro256++ on the four word vectors, the 53-bit uniform, and the
// count. A count is 0 unless u >= p0 (for the model's mu of at most about 0.3 that is true in a
// few per cent of the draws); those lanes run the scalar inversion with the same u. Lanes with
// mu <= 0 keep their stream and their slot unchanged. Integer operations, one exact conversion
// (a 53-bit integer to double) and one exact scaling by 2^-53: every clone gives the same bits.
// (A free function: clang, which builds the fuzz targets, refuses some multiversioned members.)
namespace {
__attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default"))) void DrawSources(
    size_t n, uint64_t* __restrict s0, uint64_t* __restrict s1, uint64_t* __restrict s2,
    uint64_t* __restrict s3, const double* mu, const double* p0, double* slot) {
  size_t i = 0;
  for (; i + kLanes <= n; i += kLanes) {
    const VD m = Load<VD>(mu + i);
    const VU active = reinterpret_cast<VU>(m > 0.0);  // all ones where mu > 0
    if (!(active[0] | active[1] | active[2] | active[3] | active[4] | active[5] | active[6] |
          active[7])) {
      continue;
    }
    VU a = Load<VU>(s0 + i), b = Load<VU>(s1 + i), c = Load<VU>(s2 + i), d = Load<VU>(s3 + i);
    const VU result = Rotl(a + d, 23) + a;
    const VU t = b << 17;
    VU c2 = c ^ a, d2 = d ^ b;
    const VU b2 = b ^ c2, a2 = a ^ d2;
    c2 ^= t;
    d2 = Rotl(d2, 45);
    Store(s0 + i, (a2 & active) | (a & ~active));
    Store(s1 + i, (b2 & active) | (b & ~active));
    Store(s2 + i, (c2 & active) | (c & ~active));
    Store(s3 + i, (d2 & active) | (d & ~active));
    const VD u = __builtin_convertvector(result >> 11, VD) * 0x1.0p-53;
    const VD q = Load<VD>(p0 + i);
    const VU some = reinterpret_cast<VU>(u >= q) & active;
    if (!(some[0] | some[1] | some[2] | some[3] | some[4] | some[5] | some[6] | some[7])) continue;
    for (int l = 0; l < kLanes; ++l) {
      if (some[l] != 0) slot[i + static_cast<size_t>(l)] += PoissonCount(m[l], q[l], u[l]);
    }
  }
  // The last n % 8 sources: the same steps on scalars (Xoshiro256pp::Next, Uniform).
  for (; i < n; ++i) {
    if (mu[i] <= 0.0) continue;
    const uint64_t a = s0[i], b = s1[i], c = s2[i], d = s3[i];
    const uint64_t result = ((a + d) << 23 | (a + d) >> 41) + a;
    const uint64_t c2 = c ^ a, d2 = d ^ b;
    s0[i] = a ^ d2;
    s1[i] = b ^ c2;
    s2[i] = c2 ^ (b << 17);
    s3[i] = d2 << 45 | d2 >> 19;
    const double u = static_cast<double>(result >> 11) * 0x1.0p-53;
    if (u >= p0[i]) slot[i] += PoissonCount(mu[i], p0[i], u);
  }
}
}  // namespace

void PoissonStreams::Draw(const double* mu, const double* p0, double* slot) {
  DrawSources(size(), s_[0].data(), s_[1].data(), s_[2].data(), s_[3].data(), mu, p0, slot);
}

}  // namespace vorloop::brain
