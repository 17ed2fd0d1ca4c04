#include "brain_server/poisson_streams.h"

#include <cstring>

// The vectors are loaded and stored with memcpy and passed to no function by value: clang, which
// builds the fuzz targets, refuses 512-bit vector arguments in the clones without AVX-512.

namespace vorloop::brain {

namespace {

constexpr int kLanes = 8;
typedef uint64_t VU __attribute__((vector_size(8 * kLanes)));
typedef double VD __attribute__((vector_size(8 * kLanes)));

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
    VD m, q;
    std::memcpy(&m, mu + i, sizeof m);
    const VU active = reinterpret_cast<VU>(m > 0.0);  // all ones where mu > 0
    if (!(active[0] | active[1] | active[2] | active[3] | active[4] | active[5] | active[6] |
          active[7])) {
      continue;
    }
    VU a, b, c, d;
    std::memcpy(&a, s0 + i, sizeof a);
    std::memcpy(&b, s1 + i, sizeof b);
    std::memcpy(&c, s2 + i, sizeof c);
    std::memcpy(&d, s3 + i, sizeof d);
    VU a2 = a, b2 = b, c2 = c, d2 = d, result;
    XoshiroStep(a2, b2, c2, d2, result);
    a = (a2 & active) | (a & ~active);
    b = (b2 & active) | (b & ~active);
    c = (c2 & active) | (c & ~active);
    d = (d2 & active) | (d & ~active);
    std::memcpy(s0 + i, &a, sizeof a);
    std::memcpy(s1 + i, &b, sizeof b);
    std::memcpy(s2 + i, &c, sizeof c);
    std::memcpy(s3 + i, &d, sizeof d);
    const VD u = __builtin_convertvector(result >> 11, VD) * 0x1.0p-53;
    std::memcpy(&q, p0 + i, sizeof q);
    const VU some = reinterpret_cast<VU>(u >= q) & active;
    if (!(some[0] | some[1] | some[2] | some[3] | some[4] | some[5] | some[6] | some[7])) continue;
    for (int l = 0; l < kLanes; ++l) {
      if (some[l] != 0) slot[i + static_cast<size_t>(l)] += PoissonCount(m[l], q[l], u[l]);
    }
  }
  // The last n % 8 sources: the same step on scalars.
  for (; i < n; ++i) {
    if (mu[i] <= 0.0) continue;
    uint64_t result;
    XoshiroStep(s0[i], s1[i], s2[i], s3[i], result);
    const double u = Xoshiro256pp::UniformOf(result);
    if (u >= p0[i]) slot[i] += PoissonCount(mu[i], p0[i], u);
  }
}
}  // namespace

void PoissonStreams::Draw(const double* mu, const double* p0, double* slot) {
  DrawSources(size(), s_[0].data(), s_[1].data(), s_[2].data(), s_[3].data(), mu, p0, slot);
}

}  // namespace vorloop::brain
