// exp(x) for the membrane propagator, written so that the compiler can vectorise loops calling it
// (no branches; in the FMA clones no libm call). Accuracy: a few ulp for x in [-708, 0] (checked
// against std::exp in tests/brain/neurons_test.cpp). Deterministic: the same IEEE operations in
// scalar and SIMD code, so results do not depend on the instruction set chosen at run time.
#pragma once

#include <bit>
#include <cstdint>
#include <type_traits>

namespace vorloop::brain {

// Fma and ExpNonPositiveT are always inlined: with a vector T no call passing a vector is made, so
// the ABI note g++ gives for vector arguments (-Wpsabi) does not apply.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wpsabi"

/// a * b + c with one rounding (IEEE fused multiply-add), for double or a GCC vector of doubles
/// (lane by lane). Written out, never left to the compiler (the project builds with
/// -ffp-contract=off): the x86-64-v3/v4 clones of the kernels use the FMA instruction, the
/// default clone glibc's correctly rounded fma(), slower but with the same bits, so results do
/// not depend on the CPU.
template <class T>
[[gnu::always_inline]] inline T Fma(T a, T b, T c) {
  if constexpr (std::is_same_v<T, double>) {
    return __builtin_fma(a, b, c);
  } else {
    T r;
    for (int l = 0; l < static_cast<int>(sizeof(T) / sizeof(double)); ++l)
      r[l] = __builtin_fma(a[l], b[l], c[l]);
    return r;
  }
}

/// e^x for x <= 0 (x is clamped to [-708, 0]), for T = double or a GCC vector of doubles (then
/// lane by lane; `U` is the unsigned 64-bit integer of the same shape). One source for both, so a
/// lane of a vector computes exactly what the scalar call computes.
template <class T, class U>
[[gnu::always_inline]] inline T ExpNonPositiveT(T x) {
  const T lo = T{} - 708.0, zero = T{};
  x = x < lo ? lo : x;
  x = x > zero ? zero : x;
  // x = k ln2 + r, |r| <= ln2 / 2, k = nearest integer to x / ln2 (round-to-nearest via the
  // 1.5 * 2^52 shift, which also leaves k in the low mantissa bits).
  constexpr double kLog2e = 1.4426950408889634074;
  constexpr double kLn2Hi = 6.93147180369123816490e-01;
  constexpr double kLn2Lo = 1.90821492927058770002e-10;
  constexpr double kShift = 0x1.8p52;
  const T t = x * kLog2e + kShift;
  const T kd = t - kShift;
  const T r = (x - kd * kLn2Hi) - kd * kLn2Lo;
  // Taylor polynomial of degree 13: truncation error < 5e-18 for |r| <= 0.347.
  // Horner's scheme in fused multiply-adds.
  T p = zero + 1.0 / 6227020800.0;
  p = Fma(p, r, zero + 1.0 / 479001600.0);
  p = Fma(p, r, zero + 1.0 / 39916800.0);
  p = Fma(p, r, zero + 1.0 / 3628800.0);
  p = Fma(p, r, zero + 1.0 / 362880.0);
  p = Fma(p, r, zero + 1.0 / 40320.0);
  p = Fma(p, r, zero + 1.0 / 5040.0);
  p = Fma(p, r, zero + 1.0 / 720.0);
  p = Fma(p, r, zero + 1.0 / 120.0);
  p = Fma(p, r, zero + 1.0 / 24.0);
  p = Fma(p, r, zero + 1.0 / 6.0);
  p = Fma(p, r, zero + 0.5);
  p = Fma(p, r, zero + 1.0);
  p = Fma(p, r, zero + 1.0);
  // 2^k from the low bits of t (k in [-1022, 0]).
  const U k_bits = std::bit_cast<U>(t) + 1023u;
  const T scale = std::bit_cast<T>(k_bits << 52);
  return p * scale;
}
#pragma GCC diagnostic pop

/// e^x for x <= 0 (x is clamped to [-708, 0]).
inline double ExpNonPositive(double x) { return ExpNonPositiveT<double, uint64_t>(x); }

}  // namespace vorloop::brain
