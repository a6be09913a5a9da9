// Source motions and the map from a source's configuration space to a marionette's.
//
// The map (as in Johnson & Murphey): target joint variables are taken over from
// source joints (with an optional scale and offset); target joints that no source
// joint drives keep their rest value; then every string's control point is put
// directly above (along the constant anchor axis) its hook at the mapped pose and its
// length closes the loop there. Desired velocities and inputs follow by differentiating
// the interpolated result (see DesiredTrajectory).
#pragma once

#include <string>
#include <vector>

#include "marionette_morph/core/model.hpp"

namespace marionette_morph {

/// A timed table of source joint values (rad), validated: strictly increasing times,
/// at least two samples, finite values.
struct SourceMotion {
  std::string origin;                ///< where it came from (file name), for messages
  std::vector<std::string> joints;
  std::vector<double> times;         ///< s
  Matrix positions;                  ///< samples x joints
  int jointIndex(const std::string& name) const;  ///< -1 if absent
  double duration() const { return times.back() - times.front(); }
};

/// Throws MorphError naming the sample and joint at fault.
void validateSourceMotion(const SourceMotion& motion);

/// `one` played `times` times back to back (the last sample of each copy is the first
/// of the next: for a motion that ends where it starts, such as the waving one).
SourceMotion repeatedMotion(const SourceMotion& one, int times);

struct JointMapEntry {
  std::string target;   ///< configuration variable of the marionette
  std::string source;   ///< joint of the source motion
  double scale = 1.0, offset = 0.0;  ///< target = scale * source + offset
};

struct SourceMapDescription {
  std::string name;
  std::vector<JointMapEntry> joints;
};

/// Checks the map against a model and a motion (unknown or repeated names).
void validateMap(const Model& model, const SourceMapDescription& map, const SourceMotion& motion);

/// Throws MorphError if the motion has a joint that the map does not use (naming it
/// and the joints the map reads): for callers that want every source joint accounted for.
void checkAllSourceJointsUsed(const SourceMapDescription& map, const SourceMotion& motion);

/// The mapped marionette configuration at each source sample (samples x nq).
Matrix mapConfigurations(const Model& model, const SourceMapDescription& map, const SourceMotion& motion);

/// An entrance: a marionette starts at rest, and a source seldom starts there. Over the
/// first `lead_in` seconds the configurations (rows, at `times`) ease from the rest
/// configuration into their own: the dynamic variables rest + w(t) (q - rest) with
/// w = 3 s^2 - 2 s^3, s = (t - t0) / lead_in (C1, from 0 with zero rate), the strings
/// then put above their hooks again. Later rows are unchanged.
void enterFromRest(const Model& model, const std::vector<double>& times, double lead_in, Matrix& configurations);


}  // namespace marionette_morph
