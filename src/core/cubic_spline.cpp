#include "marionette_morph/core/cubic_spline.hpp"

#include <Eigen/SparseLU>
#include <algorithm>
#include <numeric>

#include "marionette_morph/integration/dense_trajectory.hpp"

namespace marionette_morph {

CubicSpline::CubicSpline(std::vector<double> times, Matrix values)
    : times_(std::move(times)), values_(std::move(values)) {
  const int n = static_cast<int>(times_.size());
  if (n < 2 || values_.cols() != n) throw MorphError("CubicSpline: needs at least two samples, one column each");
  for (int i = 1; i < n; ++i)
    if (!(times_[i] > times_[i - 1])) throw MorphError("CubicSpline: sample times must strictly increase");
  second_ = Matrix::Zero(values_.rows(), n);
  if (n == 2) return;
  std::vector<double> h(n - 1);
  for (int i = 0; i + 1 < n; ++i) h[i] = times_[i + 1] - times_[i];
  std::vector<Eigen::Triplet<double>> entries;
  Matrix rhs = Matrix::Zero(n, values_.rows());
  for (int i = 1; i + 1 < n; ++i) {
    entries.emplace_back(i, i - 1, h[i - 1]);
    entries.emplace_back(i, i, 2.0 * (h[i - 1] + h[i]));
    entries.emplace_back(i, i + 1, h[i]);
    rhs.row(i) = 6.0 * ((values_.col(i + 1) - values_.col(i)) / h[i] - (values_.col(i) - values_.col(i - 1)) / h[i - 1]).transpose();
  }
  if (n == 3) {  // natural ends
    entries.emplace_back(0, 0, 1.0);
    entries.emplace_back(n - 1, n - 1, 1.0);
  } else {  // not-a-knot: the third derivative is continuous at the second and last-but-one samples
    entries.emplace_back(0, 0, h[1]);
    entries.emplace_back(0, 1, -(h[0] + h[1]));
    entries.emplace_back(0, 2, h[0]);
    entries.emplace_back(n - 1, n - 3, h[n - 2]);
    entries.emplace_back(n - 1, n - 2, -(h[n - 3] + h[n - 2]));
    entries.emplace_back(n - 1, n - 1, h[n - 3]);
  }
  Eigen::SparseMatrix<double> a(n, n);
  a.setFromTriplets(entries.begin(), entries.end());
  Eigen::SparseLU<Eigen::SparseMatrix<double>> lu;
  lu.compute(a);
  if (lu.info() != Eigen::Success) throw MorphError("CubicSpline: the spline system is singular");
  second_ = Matrix(lu.solve(rhs)).transpose();
}

void CubicSpline::evaluate(double t, Eigen::Ref<Vector> value) const {
  const int i = hint_ = findSegment(times_, t, hint_);
  const double h = times_[i + 1] - times_[i];
  const double tc = std::clamp(t, times_.front(), times_.back());
  const double a = (times_[i + 1] - tc) / h, b = 1.0 - a;
  const double ca = (a * a * a - a) * (h * h / 6.0), cb = (b * b * b - b) * (h * h / 6.0);
  value.noalias() = a * values_.col(i) + b * values_.col(i + 1);
  value.noalias() += ca * second_.col(i) + cb * second_.col(i + 1);
}

void CubicSpline::evaluate(double t, Vector* value, Vector* first, Vector* second) const {
  const int i = hint_ = findSegment(times_, t, hint_);
  const double h = times_[i + 1] - times_[i];
  const double tc = std::clamp(t, times_.front(), times_.back());
  const double a = (times_[i + 1] - tc) / h, b = 1.0 - a;
  const auto y0 = values_.col(i), y1 = values_.col(i + 1), m0 = second_.col(i), m1 = second_.col(i + 1);
  if (value) *value = a * y0 + b * y1 + ((a * a * a - a) * m0 + (b * b * b - b) * m1) * (h * h / 6.0);
  if (first) *first = (y1 - y0) / h - (3.0 * a * a - 1.0) / 6.0 * h * m0 + (3.0 * b * b - 1.0) / 6.0 * h * m1;
  if (second) *second = a * m0 + b * m1;
}

Vector CubicSpline::operator()(double t) const {
  Vector v(dimension());
  evaluate(t, v);
  return v;
}

void SplineBuilder::add(double t, const Eigen::Ref<const Vector>& value) {
  times_.push_back(t);
  values_.insert(values_.end(), value.data(), value.data() + dimension_);
}

CubicSpline SplineBuilder::build() const {
  const int n = static_cast<int>(times_.size());
  std::vector<int> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](int a, int b) { return times_[a] < times_[b]; });
  std::vector<double> times(n);
  Matrix values(dimension_, n);
  for (int k = 0; k < n; ++k) {
    times[k] = times_[order[k]];
    values.col(k) = Eigen::Map<const Vector>(values_.data() + static_cast<size_t>(order[k]) * dimension_, dimension_);
  }
  return CubicSpline(std::move(times), std::move(values));
}

}  // namespace marionette_morph
