// Zero-phase low-pass smoothing of sampled motion (motion capture differentiated twice
// for the desired string inputs turns sensor noise into tens of m/s^2). ROS-free.
#pragma once

#include <vector>

#include "marionette_morph/mapping/source_map.hpp"

namespace marionette_morph {

/// Gaussian-weighted local-linear regression of each column of `values` (samples x
/// channels) at every sample time: zero phase, any (increasing) sample times, and no
/// bias at the ends for motion that is locally linear. The kernel's width is set from
/// `cutoff_hz` (the -3 dB frequency of the Gaussian: sigma = 0.1325 / cutoff_hz s);
/// it reaches 3 sigma either side. Throws MorphError unless cutoff_hz > 0.
Matrix smoothSamples(const std::vector<double>& times, const Matrix& values, double cutoff_hz);

/// The motion with every joint smoothed (see smoothSamples).
SourceMotion smoothSourceMotion(const SourceMotion& motion, double cutoff_hz);

/// Sample times of a uniformly sampled source whose timestamps were rounded (a CSV's
/// microseconds, say): t0 + k (tN - t0) / N when every sample lies within 1e-3 of the
/// spacing of that, else the times unchanged (truly irregular sampling, or uniform to
/// 1e-9 of the spacing already). Why: the
/// desired inputs are the spline's second derivative, which turns rounding error e at
/// spacing h into accelerations of order e q' / h^2 (a 120 Hz file at 1 us: about 1e-3
/// of the desired string accelerations, which doubled the integrators' steps).
std::vector<double> unroundedSampleTimes(const std::vector<double>& times);

}  // namespace marionette_morph
