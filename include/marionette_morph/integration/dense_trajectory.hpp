// A vector-valued function of time stored as knots (t_k, y_k, ydot_k) and evaluated
// by piecewise cubic Hermite interpolation: the integrator's own steps, so fast
// transients keep their resolution. Knot times strictly increase.
#pragma once

#include <vector>

#include "marionette_morph/core/types.hpp"

namespace marionette_morph {

class DenseTrajectory {
 public:
  /// How values between knots are found: cubic Hermite (knot values and derivatives),
  /// or linear between knot values (a piecewise-linear function, represented exactly;
  /// the derivative is the segment's slope and the knot derivatives are ignored).
  enum class Interpolation { kHermite, kLinear };

  DenseTrajectory() = default;
  explicit DenseTrajectory(int dimension, Interpolation interpolation = Interpolation::kHermite)
      : dimension_(dimension), interpolation_(interpolation) {}

  int dimension() const { return dimension_; }
  int numKnots() const { return static_cast<int>(times_.size()); }
  bool empty() const { return times_.empty(); }
  double startTime() const { return times_.front(); }
  double endTime() const { return times_.back(); }
  const std::vector<double>& times() const { return times_; }

  void clear() { times_.clear(); values_.clear(); derivatives_.clear(); }
  /// Takes over knots built elsewhere (times strictly increasing; values and
  /// derivatives knot after knot; with linear interpolation the derivatives may be
  /// empty): no copy.
  void assign(std::vector<double>&& times, std::vector<double>&& values, std::vector<double>&& derivatives);
  /// Appends a knot; t must exceed the last knot time (a knot at the same time
  /// replaces the last one).
  void append(double t, const Eigen::Ref<const Vector>& y, const Eigen::Ref<const Vector>& ydot);

  /// y(t) and ydot(t); t is clamped to [start, end].
  void evaluate(double t, Eigen::Ref<Vector> y) const;
  void evaluate(double t, Eigen::Ref<Vector> y, Eigen::Ref<Vector> ydot) const;
  Vector operator()(double t) const;

  Eigen::Map<const Vector> knotValue(int k) const {
    return Eigen::Map<const Vector>(values_.data() + static_cast<size_t>(k) * dimension_, dimension_);
  }
  Eigen::Map<const Vector> knotDerivative(int k) const {
    return Eigen::Map<const Vector>(derivatives_.data() + static_cast<size_t>(k) * dimension_, dimension_);
  }

 private:
  int segment(double t) const;

  int dimension_ = 0;
  Interpolation interpolation_ = Interpolation::kHermite;
  std::vector<double> times_, values_, derivatives_;
  mutable int last_segment_ = 0;  // cache for monotone queries (not thread-shared)
};

/// The cubic Hermite through (y0, d0) at the start and (y1, d1) at the end of a segment
/// of length h, at the fraction s in [0, 1] of it.
template <class Out>
inline void cubicHermite(double s, double h, const Eigen::Ref<const Vector>& y0, const Eigen::Ref<const Vector>& d0,
                         const Eigen::Ref<const Vector>& y1, const Eigen::Ref<const Vector>& d1, Out&& out) {
  const double s2 = s * s, s3 = s2 * s;
  const double h00 = 2 * s3 - 3 * s2 + 1, h10 = s3 - 2 * s2 + s, h01 = -2 * s3 + 3 * s2, h11 = s3 - s2;
  out = h00 * y0 + (h10 * h) * d0 + h01 * y1 + (h11 * h) * d1;
}

/// Reverses the order of consecutive blocks of `block` values (knots recorded, knot
/// after knot, by a backward pass).
void reverseBlocks(std::vector<double>& values, size_t block);

/// Index k of the segment [times[k], times[k+1]] containing t (clamped), starting the
/// search from a hint.
int findSegment(const std::vector<double>& times, double t, int hint);

}  // namespace marionette_morph
