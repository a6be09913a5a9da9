// Stick figures over time, for drawing a source motion beside the marionette (the
// paper's Fig. 4): named points, segments between them, and the points' positions
// (m, in the model's world frame) at each time.
#pragma once

#include <string>
#include <utility>
#include <vector>

#include "marionette_morph/core/model.hpp"

namespace marionette_morph {

struct Skeleton {
  std::vector<std::string> point_names;
  std::vector<std::pair<int, int>> segments;  ///< indices into point_names
  std::vector<double> times;                  ///< s
  std::vector<std::vector<Vector3>> frames;   ///< per time, per point (m)
};

/// The model's bodies drawn at the configurations in the rows of `configurations`
/// (samples x nq): one point per body (its joint origin) and per string hook, a
/// segment from each body to its parent and from each hook to its body.
Skeleton bodySkeleton(const Model& model, const std::vector<double>& times, const Matrix& configurations);

}  // namespace marionette_morph
