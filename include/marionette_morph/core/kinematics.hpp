// Body-fixed points and directions of a marionette in the world frame, with their
// first and second derivatives in the configuration, in closed form for a tree of
// one-degree-of-freedom joints (what the cost terms on body positions and limb
// orientations differentiate). ROS-free.
//
// For a point p on body b, with world joint axes a_i and joint origins o_i of the
// joints that move b (its chain):
//   dp/dq_i        = a_i x (p - o_i)            (revolute i)     a_i   (prismatic i)
//   d2p/dq_i dq_j  = a_i x (a_j x (p - o_j))    (i, j revolute, i at or above j)
//                  = a_i x a_j                  (i revolute above a prismatic j)
//                  = 0                          (i prismatic)
// and for a direction d fixed in b (a column of its rotation) the same with p - o
// replaced by d and every prismatic term zero. Units: m, rad; world frame.
#pragma once

#include <vector>

#include "marionette_morph/core/model.hpp"

namespace marionette_morph {

/// World rotation, joint origin and world joint axis of every body at q.
struct BodyFrames {
  std::vector<Matrix3> rotation;
  std::vector<Vector3> origin, axis;
};
void computeBodyFrames(const Model& model, const Vector& q, BodyFrames& frames);

/// The bodies whose joint variables move `body` (its ancestors' and its own), root first.
std::vector<int> jointChain(const Model& model, int body);

/// What a body-fixed vector is: a point (moved by every joint of the chain) or a
/// direction (turned by the revolute joints only).
enum class Attachment { kPoint, kDirection };

/// The world vector of `offset` on body b: origin + R offset (point) or R offset (direction).
Vector3 attachedVector(const BodyFrames& frames, int body, const Vector3& offset, Attachment kind);

/// d v / d q of the world vector v = attachedVector(...) (3 x nq; zero outside `chain`,
/// which is jointChain(model, body)).
void attachedJacobian(const Model& model, const BodyFrames& frames, const std::vector<int>& chain, const Vector3& v,
                      Attachment kind, Eigen::Ref<Matrix> jacobian);

/// The same Jacobian by its nonzero columns: columns[k] = d v / d q_j for j =
/// model.bodyVariable(chain[k]) (`columns` holds chain.size() vectors).
void attachedJacobianColumns(const Model& model, const BodyFrames& frames, const std::vector<int>& chain,
                             const Vector3& v, Attachment kind, Vector3* columns);

/// hessian += scale * sum_k lambda_k d2 v_k / dq dq (nq x nq, symmetric).
void addAttachedHessian(const Model& model, const BodyFrames& frames, const std::vector<int>& chain, const Vector3& v,
                        Attachment kind, const Vector3& lambda, double scale, Eigen::Ref<Matrix> hessian);

}  // namespace marionette_morph
