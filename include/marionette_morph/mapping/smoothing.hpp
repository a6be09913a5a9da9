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

}  // namespace marionette_morph
