#include "marionette_morph/mapping/skeleton.hpp"

namespace marionette_morph {

Skeleton bodySkeleton(const Model& model, const std::vector<double>& times, const Matrix& configurations) {
  if (configurations.rows() != static_cast<long>(times.size()) || configurations.cols() != model.numConfiguration())
    throw MorphError("bodySkeleton: configurations must be samples x " + std::to_string(model.numConfiguration()));
  const int nb = model.numBodies(), ns = model.numStrings();
  Skeleton skeleton;
  for (int b = 0; b < nb; ++b) {
    skeleton.point_names.push_back(model.description().bodies[b].name);
    const int parent = model.description().bodies[b].parent;
    if (parent >= 0) skeleton.segments.emplace_back(parent, b);
  }
  for (int s = 0; s < ns; ++s) {
    skeleton.point_names.push_back(model.stringNames()[s] + "_hook");
    skeleton.segments.emplace_back(model.stringBody(s), nb + s);
  }
  skeleton.times = times;
  skeleton.frames.reserve(times.size());
  for (long k = 0; k < configurations.rows(); ++k) {
    const std::vector<Vector3> points = drawingPoints(model, configurations.row(k).transpose());
    std::vector<Vector3> frame(points.begin(), points.begin() + nb);
    for (int s = 0; s < ns; ++s) frame.push_back(points[nb + 2 * s]);
    skeleton.frames.push_back(std::move(frame));
  }
  return skeleton;
}

}  // namespace marionette_morph
