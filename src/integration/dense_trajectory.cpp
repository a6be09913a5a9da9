#include "marionette_morph/integration/dense_trajectory.hpp"

#include <algorithm>

namespace marionette_morph {

int findSegment(const std::vector<double>& times, double t, int hint) {
  const int n = static_cast<int>(times.size());
  if (n < 2) return 0;
  int k = std::clamp(hint, 0, n - 2);
  if (t >= times[k] && t <= times[k + 1]) return k;
  // Integrators step through in order, a few knots at a time: a short walk from the
  // hint, then bisection.
  constexpr int kWalk = 8;
  if (t > times[k + 1]) {
    for (int j = k + 1; j <= std::min(k + kWalk, n - 2); ++j)
      if (t <= times[j + 1]) return j;
  } else {
    for (int j = k - 1; j >= std::max(k - kWalk, 0); --j)
      if (t >= times[j]) return j;
  }
  const auto it = std::upper_bound(times.begin(), times.end(), t);
  return std::clamp(static_cast<int>(it - times.begin()) - 1, 0, n - 2);
}

void reverseBlocks(std::vector<double>& values, size_t block) {
  const size_t count = block == 0 ? 0 : values.size() / block;
  for (size_t i = 0, j = count - 1; count > 1 && i < j; ++i, --j)
    std::swap_ranges(values.begin() + i * block, values.begin() + (i + 1) * block, values.begin() + j * block);
}

void DenseTrajectory::assign(std::vector<double>&& times, std::vector<double>&& values,
                             std::vector<double>&& derivatives) {
  const size_t n = static_cast<size_t>(dimension_);
  const bool derivatives_needed = interpolation_ == Interpolation::kHermite || !derivatives.empty();
  if (values.size() != times.size() * n || (derivatives_needed && derivatives.size() != times.size() * n))
    throw MorphError("DenseTrajectory: one value (and, for Hermite interpolation, one derivative) per knot and "
                     "dimension are needed");
  for (size_t k = 1; k < times.size(); ++k)
    if (!(times[k] > times[k - 1])) throw MorphError("DenseTrajectory: knot times must increase");
  times_ = std::move(times);
  values_ = std::move(values);
  derivatives_ = std::move(derivatives);
  last_segment_ = 0;
}

void DenseTrajectory::append(double t, const Eigen::Ref<const Vector>& y, const Eigen::Ref<const Vector>& ydot) {
  if (!times_.empty() && t <= times_.back()) {
    if (t < times_.back()) throw MorphError("DenseTrajectory: knot times must increase");
    times_.pop_back();
    values_.resize(values_.size() - dimension_);
    derivatives_.resize(derivatives_.size() - dimension_);
  }
  times_.push_back(t);
  values_.insert(values_.end(), y.data(), y.data() + dimension_);
  derivatives_.insert(derivatives_.end(), ydot.data(), ydot.data() + dimension_);
}

int DenseTrajectory::segment(double t) const {
  last_segment_ = findSegment(times_, t, last_segment_);
  return last_segment_;
}

void DenseTrajectory::evaluate(double t, Eigen::Ref<Vector> y) const {
  if (times_.size() == 1) { y = knotValue(0); return; }
  const int k = segment(t);
  const double t0 = times_[k], h = times_[k + 1] - t0;
  const double s = std::clamp((t - t0) / h, 0.0, 1.0);
  if (interpolation_ == Interpolation::kLinear) {
    y = (1.0 - s) * knotValue(k) + s * knotValue(k + 1);
    return;
  }
  cubicHermite(s, h, knotValue(k), knotDerivative(k), knotValue(k + 1), knotDerivative(k + 1), y);
}

void DenseTrajectory::evaluate(double t, Eigen::Ref<Vector> y, Eigen::Ref<Vector> ydot) const {
  if (times_.size() == 1) { y = knotValue(0); ydot = knotDerivative(0); return; }
  evaluate(t, y);
  const int k = last_segment_;
  const double t0 = times_[k], h = times_[k + 1] - t0;
  if (interpolation_ == Interpolation::kLinear) {
    ydot = (knotValue(k + 1) - knotValue(k)) / h;
    return;
  }
  const double s = std::clamp((t - t0) / h, 0.0, 1.0);
  const double s2 = s * s;
  const double d00 = (6 * s2 - 6 * s) / h, d10 = 3 * s2 - 4 * s + 1, d01 = (-6 * s2 + 6 * s) / h, d11 = 3 * s2 - 2 * s;
  ydot = d00 * knotValue(k) + d10 * knotDerivative(k) + d01 * knotValue(k + 1) + d11 * knotDerivative(k + 1);
}

Vector DenseTrajectory::operator()(double t) const {
  Vector y(dimension_);
  evaluate(t, y);
  return y;
}

}  // namespace marionette_morph
