#include "marionette_morph/mapping/smoothing.hpp"

#include <algorithm>
#include <cmath>
#include <string>

namespace marionette_morph {

Matrix smoothSamples(const std::vector<double>& times, const Matrix& values, double cutoff_hz) {
  if (!(cutoff_hz > 0.0) || !std::isfinite(cutoff_hz))
    throw MorphError("smoothing: the cutoff frequency must be a positive number of Hz (got " + std::to_string(cutoff_hz) + ")");
  const int n = static_cast<int>(times.size());
  if (values.rows() != n) throw MorphError("smoothing: one row of values per sample time is needed");
  const double sigma = 0.1325 / cutoff_hz, reach = 3.0 * sigma;
  Matrix out(values.rows(), values.cols());
  int first = 0, last = 0;  // the window [first, last) around sample i
  for (int i = 0; i < n; ++i) {
    while (times[first] < times[i] - reach) ++first;
    while (last < n && times[last] <= times[i] + reach) ++last;
    // Weighted least squares of value ~ c0 + c1 (t - t_i): c0 is the smoothed value.
    double s0 = 0, s1 = 0, s2 = 0;
    Eigen::RowVectorXd m0 = Eigen::RowVectorXd::Zero(values.cols()), m1 = m0;
    for (int j = first; j < last; ++j) {
      const double d = times[j] - times[i], w = std::exp(-0.5 * d * d / (sigma * sigma));
      s0 += w;
      s1 += w * d;
      s2 += w * d * d;
      m0 += w * values.row(j);
      m1 += (w * d) * values.row(j);
    }
    const double det = s0 * s2 - s1 * s1;
    out.row(i) = det > 1e-12 * s0 * s2 ? ((s2 * m0 - s1 * m1) / det).eval() : (m0 / s0).eval();
  }
  return out;
}

SourceMotion smoothSourceMotion(const SourceMotion& motion, double cutoff_hz) {
  SourceMotion smoothed = motion;
  smoothed.positions = smoothSamples(motion.times, motion.positions, cutoff_hz);
  return smoothed;
}

std::vector<double> unroundedSampleTimes(const std::vector<double>& times) {
  const size_t n = times.size();
  if (n < 3) return times;
  const double t0 = times.front(), spacing = (times.back() - t0) / static_cast<double>(n - 1);
  if (!(spacing > 0.0)) return times;
  std::vector<double> uniform(n);
  double worst = 0.0;
  for (size_t k = 0; k < n; ++k) {
    uniform[k] = k + 1 == n ? times.back() : t0 + static_cast<double>(k) * spacing;
    worst = std::max(worst, std::abs(times[k] - uniform[k]));
    if (!(worst <= 1e-3 * spacing)) return times;
  }
  return worst <= 1e-9 * spacing ? times : uniform;  // uniform to round-off already: as given
}

}  // namespace marionette_morph
