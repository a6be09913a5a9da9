#include "marionette_morph/core/kinematics.hpp"

#include "residual.hpp"

namespace marionette_morph {

void computeBodyFrames(const Model& model, const Vector& q, BodyFrames& frames) {
  detail::BodyKinematics<double> k;
  detail::forwardKinematics<double>(model, q, q, q, k, false);
  frames.rotation = std::move(k.rotation);
  frames.origin = std::move(k.origin);
  frames.axis = std::move(k.axis);
}

std::vector<int> jointChain(const Model& model, int body) {
  std::vector<int> chain;
  for (int b = body; b >= 0; b = model.description().bodies[b].parent)
    if (model.bodyVariable(b) >= 0) chain.insert(chain.begin(), b);
  return chain;
}

Vector3 attachedVector(const BodyFrames& frames, int body, const Vector3& offset, Attachment kind) {
  const Vector3 turned = frames.rotation[body] * offset;
  return kind == Attachment::kPoint ? Vector3(frames.origin[body] + turned) : turned;
}

namespace {
bool revolute(const Model& model, int body) {
  return model.description().bodies[body].joint_type == JointType::kRevolute;
}
/// The lever of joint i on v: p - o_i for a point, d itself for a direction.
Vector3 lever(const BodyFrames& frames, int i, const Vector3& v, Attachment kind) {
  return kind == Attachment::kPoint ? Vector3(v - frames.origin[i]) : v;
}
}  // namespace

void attachedJacobianColumns(const Model& model, const BodyFrames& frames, const std::vector<int>& chain,
                             const Vector3& v, Attachment kind, Vector3* columns) {
  for (size_t k = 0; k < chain.size(); ++k) {
    const int i = chain[k];
    if (revolute(model, i)) columns[k] = frames.axis[i].cross(lever(frames, i, v, kind));
    else if (kind == Attachment::kPoint) columns[k] = frames.axis[i];
    else columns[k].setZero();
  }
}

void attachedJacobian(const Model& model, const BodyFrames& frames, const std::vector<int>& chain, const Vector3& v,
                      Attachment kind, Eigen::Ref<Matrix> jacobian) {
  jacobian.setZero();
  std::vector<Vector3> columns(chain.size());
  attachedJacobianColumns(model, frames, chain, v, kind, columns.data());
  for (size_t k = 0; k < chain.size(); ++k) {
    const int var = model.bodyVariable(chain[k]);
    for (int r = 0; r < 3; ++r) jacobian(r, var) = columns[k][r];  // (a 3-vector into a column by entries: no packet read past it)
  }
}

void addAttachedHessian(const Model& model, const BodyFrames& frames, const std::vector<int>& chain, const Vector3& v,
                        Attachment kind, const Vector3& lambda, double scale, Eigen::Ref<Matrix> hessian) {
  // Pairs (i, j) with i at or above j in the chain (chain order is root first).
  for (size_t a = 0; a < chain.size(); ++a) {
    const int i = chain[a];
    if (!revolute(model, i)) continue;  // a translation turns nothing: its rows are zero
    const Vector3& axis_i = frames.axis[i];
    for (size_t c = a; c < chain.size(); ++c) {
      const int j = chain[c];
      Vector3 second;
      if (revolute(model, j)) second = axis_i.cross(frames.axis[j].cross(lever(frames, j, v, kind)));
      else if (kind == Attachment::kPoint) second = axis_i.cross(frames.axis[j]);
      else continue;
      const double value = scale * lambda.dot(second);
      const int vi = model.bodyVariable(i), vj = model.bodyVariable(j);
      hessian(vi, vj) += value;
      if (vi != vj) hessian(vj, vi) += value;
    }
  }
}

}  // namespace marionette_morph
