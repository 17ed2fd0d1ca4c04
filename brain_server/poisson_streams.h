// The Poisson sources of one device: one xoshiro256++ stream per source, stored by state word
// (structure of arrays) so that a step's draws of 8 sources run as one vector operation.
//
// Per source the draw is exactly the scalar one: if mu > 0, u = Xoshiro256pp::Uniform() of the
// source's stream and the count is PoissonCount(mu, p0, u), added to the source's input slot; a
// source with mu = 0 draws nothing and its stream does not advance. So the counts, and the
// streams' states, are those of an array of Xoshiro256pp (tested against it).
//
// Threads: one thread (the owner of the target population).
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "brain_server/random.h"

namespace vorloop::brain {

class PoissonStreams {
 public:
  static constexpr int kWords = Xoshiro256pp::kStateWords;

  void Resize(size_t n);
  size_t size() const { return s_[0].size(); }
  /// Source i's stream as Xoshiro256pp(seed) would start it.
  void Seed(size_t i, uint64_t seed);
  /// Source i's engine words s_0..s_3 (as Xoshiro256pp::state()).
  void State(size_t i, uint64_t out[kWords]) const;
  /// Continues source i from saved words (not all zero: callers refuse that first).
  void SetState(size_t i, std::span<const uint64_t, kWords> words);
  /// The draws of one step for sources [0, size()): slot[i] += PoissonCount(mu[i], p0[i], u_i)
  /// for every source with mu[i] > 0. Hot path: allocates nothing.
  void Draw(const double* mu, const double* p0, double* slot);

 private:
  std::vector<uint64_t> s_[kWords];  // s_[w][i]: word w of source i
};

}  // namespace vorloop::brain
