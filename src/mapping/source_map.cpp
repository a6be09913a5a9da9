#include <cmath>
#include <set>

#include "marionette_morph/mapping/source_map.hpp"

namespace marionette_morph {

int SourceMotion::jointIndex(const std::string& name) const {
  for (size_t i = 0; i < joints.size(); ++i)
    if (joints[i] == name) return static_cast<int>(i);
  return -1;
}

SourceMotion repeatedMotion(const SourceMotion& one, int times) {
  SourceMotion m;
  m.origin = one.origin + " x" + std::to_string(times);
  m.joints = one.joints;
  const int n = static_cast<int>(one.times.size());
  m.positions.resize((n - 1) * times + 1, one.joints.size());
  for (int r = 0; r < times; ++r)
    for (int k = (r == 0 ? 0 : 1); k < n; ++k) {
      m.positions.row(static_cast<int>(m.times.size())) = one.positions.row(k);
      m.times.push_back(r * one.duration() + one.times[k]);
    }
  return m;
}

void validateSourceMotion(const SourceMotion& m) {
  const std::string where = m.origin.empty() ? "source motion" : m.origin;
  if (m.joints.empty()) throw MorphError(where + ": no joints");
  std::set<std::string> seen;
  for (const std::string& j : m.joints) {
    if (j.empty()) throw MorphError(where + ": a joint has an empty name");
    if (!seen.insert(j).second) throw MorphError(where + ": joint '" + j + "' appears twice");
  }
  if (m.times.size() < 2) throw MorphError(where + ": needs at least two samples, has " + std::to_string(m.times.size()));
  if (m.positions.rows() != static_cast<long>(m.times.size()) || m.positions.cols() != static_cast<long>(m.joints.size()))
    throw MorphError(where + ": the positions table does not match the times and joints");
  for (size_t k = 0; k < m.times.size(); ++k) {
    if (!std::isfinite(m.times[k])) throw MorphError(where + ": sample " + std::to_string(k) + ": time is not finite");
    if (k > 0 && !(m.times[k] > m.times[k - 1]))
      throw MorphError(where + ": sample " + std::to_string(k) + ": time " + std::to_string(m.times[k]) +
                       " does not increase (previous " + std::to_string(m.times[k - 1]) + ")");
    for (size_t j = 0; j < m.joints.size(); ++j)
      if (!std::isfinite(m.positions(k, j)))
        throw MorphError(where + ": sample " + std::to_string(k) + ": joint '" + m.joints[j] + "' is not finite");
  }
}

void validateMap(const Model& model, const SourceMapDescription& map, const SourceMotion& motion) {
  std::set<std::string> targets;
  for (const JointMapEntry& e : map.joints) {
    const int idx = model.configurationIndex(e.target);
    if (idx < 0 || idx >= model.numDynamic())
      throw MorphError("map '" + map.name + "': '" + e.target + "' is not a joint of model '" + model.name() + "'");
    if (!targets.insert(e.target).second) throw MorphError("map '" + map.name + "': joint '" + e.target + "' is mapped twice");
    if (motion.jointIndex(e.source) < 0)
      throw MorphError((motion.origin.empty() ? "source motion" : motion.origin) + ": missing joint '" + e.source +
                       "' (needed by map '" + map.name + "' for '" + e.target + "')");
    if (!std::isfinite(e.scale) || !std::isfinite(e.offset))
      throw MorphError("map '" + map.name + "': scale/offset of '" + e.target + "' is not finite");
  }
}

void checkAllSourceJointsUsed(const SourceMapDescription& map, const SourceMotion& motion) {
  std::string used;
  for (const JointMapEntry& e : map.joints) used += (used.empty() ? "" : ", ") + e.source;
  for (const std::string& joint : motion.joints) {
    bool found = false;
    for (const JointMapEntry& e : map.joints) found |= e.source == joint;
    if (!found)
      throw MorphError((motion.origin.empty() ? "source motion" : motion.origin) + ": unknown joint '" + joint +
                       "' (map '" + map.name + "' reads: " + used + ")");
  }
}


void enterFromRest(const Model& model, const std::vector<double>& times, double lead_in, Matrix& configurations) {
  if (!(lead_in > 0.0) || times.empty()) return;
  const Vector rest = model.restState().head(model.numConfiguration());
  const int nd = model.numDynamic();
  for (size_t k = 0; k < times.size(); ++k) {
    const double s = (times[k] - times.front()) / lead_in;
    if (s >= 1.0) break;
    const double w = s * s * (3.0 - 2.0 * s);
    Vector q = configurations.row(k).transpose();
    q.head(nd) = rest.head(nd) + w * (q.head(nd) - rest.head(nd));
    placeStringsAboveHooks(model, q);
    configurations.row(k) = q.transpose();
  }
}

Matrix mapConfigurations(const Model& model, const SourceMapDescription& map, const SourceMotion& motion) {
  validateSourceMotion(motion);
  validateMap(model, map, motion);
  const Vector rest = model.restState().head(model.numConfiguration());
  Matrix out(motion.times.size(), model.numConfiguration());
  for (size_t k = 0; k < motion.times.size(); ++k) {
    Vector q = rest;
    for (const JointMapEntry& e : map.joints)
      q[model.configurationIndex(e.target)] = e.scale * motion.positions(k, motion.jointIndex(e.source)) + e.offset;
    placeStringsAboveHooks(model, q);
    out.row(k) = q.transpose();
  }
  return out;
}

}  // namespace marionette_morph
