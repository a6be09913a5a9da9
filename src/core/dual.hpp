// Private: forward-mode dual numbers with N derivative directions, for the exact
// Jacobian of the inverse-dynamics residual (residual.hpp is written for any scalar).
//
// A lean value type: the value and a fixed-size array of directional derivatives,
// combined eagerly in inlined loops. Eigen's AutoDiffScalar builds nested derivative
// expressions that GCC did not inline: with it the arm's Jacobian took 5.2 us, with this
// 3.1 us (bench_model). Only what the residual uses.
#pragma once

#include <Eigen/Core>
#include <cmath>

// Inlined always: small value-type arithmetic that GCC otherwise calls out of line.
#define MM_DUAL_INLINE inline __attribute__((always_inline))

namespace marionette_morph {
namespace detail {

template <int N>
struct Dual {
  double value = 0.0;
  double d[N] = {};  ///< derivatives along the N seeded directions

  Dual() = default;
  MM_DUAL_INLINE Dual(double v) : value(v) {}  // NOLINT: constants mix freely, as doubles do

  /// value a.value * sa + b.value * sb, derivatives a.d * sa + b.d * sb (the common form).
  static MM_DUAL_INLINE Dual combine(double v, const Dual& a, double sa, const Dual& b, double sb) {
    Dual r(v);
    for (int i = 0; i < N; ++i) r.d[i] = a.d[i] * sa + b.d[i] * sb;
    return r;
  }
  static MM_DUAL_INLINE Dual scaled(double v, const Dual& a, double sa) {
    Dual r(v);
    for (int i = 0; i < N; ++i) r.d[i] = a.d[i] * sa;
    return r;
  }

  MM_DUAL_INLINE Dual& operator+=(const Dual& o) {
    value += o.value;
    for (int i = 0; i < N; ++i) d[i] += o.d[i];
    return *this;
  }
  MM_DUAL_INLINE Dual& operator-=(const Dual& o) {
    value -= o.value;
    for (int i = 0; i < N; ++i) d[i] -= o.d[i];
    return *this;
  }
  MM_DUAL_INLINE Dual& operator*=(const Dual& o) { return *this = *this * o; }
  MM_DUAL_INLINE Dual& operator/=(const Dual& o) { return *this = *this / o; }

  friend MM_DUAL_INLINE Dual operator-(const Dual& a) { return scaled(-a.value, a, -1.0); }
  friend MM_DUAL_INLINE Dual operator+(const Dual& a, const Dual& b) { return combine(a.value + b.value, a, 1.0, b, 1.0); }
  friend MM_DUAL_INLINE Dual operator-(const Dual& a, const Dual& b) { return combine(a.value - b.value, a, 1.0, b, -1.0); }
  friend MM_DUAL_INLINE Dual operator*(const Dual& a, const Dual& b) {
    return combine(a.value * b.value, a, b.value, b, a.value);
  }
  friend MM_DUAL_INLINE Dual operator/(const Dual& a, const Dual& b) {
    const double inv = 1.0 / b.value, q = a.value * inv;
    return combine(q, a, inv, b, -q * inv);
  }
  friend MM_DUAL_INLINE Dual operator+(const Dual& a, double b) { return scaled(a.value + b, a, 1.0); }
  friend MM_DUAL_INLINE Dual operator+(double a, const Dual& b) { return scaled(a + b.value, b, 1.0); }
  friend MM_DUAL_INLINE Dual operator-(const Dual& a, double b) { return scaled(a.value - b, a, 1.0); }
  friend MM_DUAL_INLINE Dual operator-(double a, const Dual& b) { return scaled(a - b.value, b, -1.0); }
  friend MM_DUAL_INLINE Dual operator*(const Dual& a, double b) { return scaled(a.value * b, a, b); }
  friend MM_DUAL_INLINE Dual operator*(double a, const Dual& b) { return scaled(a * b.value, b, a); }
  friend MM_DUAL_INLINE Dual operator/(const Dual& a, double b) { return scaled(a.value / b, a, 1.0 / b); }

  friend MM_DUAL_INLINE bool operator<(const Dual& a, const Dual& b) { return a.value < b.value; }
  friend MM_DUAL_INLINE bool operator>(const Dual& a, const Dual& b) { return a.value > b.value; }
  friend MM_DUAL_INLINE bool operator==(const Dual& a, const Dual& b) { return a.value == b.value; }
  friend MM_DUAL_INLINE bool operator!=(const Dual& a, const Dual& b) { return a.value != b.value; }

  friend MM_DUAL_INLINE Dual sin(const Dual& a) { return scaled(std::sin(a.value), a, std::cos(a.value)); }
  friend MM_DUAL_INLINE Dual cos(const Dual& a) { return scaled(std::cos(a.value), a, -std::sin(a.value)); }
  friend MM_DUAL_INLINE Dual sqrt(const Dual& a) {
    const double r = std::sqrt(a.value);
    return scaled(r, a, 0.5 / r);
  }
  friend MM_DUAL_INLINE Dual abs(const Dual& a) { return a.value < 0.0 ? -a : a; }
};

}  // namespace detail
}  // namespace marionette_morph

namespace Eigen {
template <int N>
struct NumTraits<marionette_morph::detail::Dual<N>> : NumTraits<double> {
  using Real = marionette_morph::detail::Dual<N>;
  using NonInteger = marionette_morph::detail::Dual<N>;
  using Nested = marionette_morph::detail::Dual<N>;
  using Literal = marionette_morph::detail::Dual<N>;
  enum { IsComplex = 0, IsInteger = 0, IsSigned = 1, RequireInitialization = 1, ReadCost = 1, AddCost = N, MulCost = 2 * N };
};
// Dual-double products and sums (constant model data times dual kinematics) without
// lifting the constants to duals.
template <int N, typename BinaryOp>
struct ScalarBinaryOpTraits<marionette_morph::detail::Dual<N>, double, BinaryOp> {
  using ReturnType = marionette_morph::detail::Dual<N>;
};
template <int N, typename BinaryOp>
struct ScalarBinaryOpTraits<double, marionette_morph::detail::Dual<N>, BinaryOp> {
  using ReturnType = marionette_morph::detail::Dual<N>;
};
}  // namespace Eigen
