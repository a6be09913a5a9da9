// The cost terms of cost.hpp: residuals, their Jacobians and curvature.
#include <Eigen/Geometry>
#include <cmath>

#include "marionette_morph/pronto/cost.hpp"

namespace marionette_morph {

namespace {
// ---------------------------------------------------------------------------
/// (v - v_d)' diag(w) (v - v_d) for the state (x) or the input (u).
class Tracking : public CostTerm {
 public:
  enum class Of { kState, kInput };
  Tracking(std::string name, Of of, Vector weights, double weight, double terminal_weight)
      : CostTerm(std::move(name), weight, terminal_weight), of_(of), weights_(std::move(weights)) {}

  double value(CostData& data) const override {
    return of_ == Of::kState ? (data.x() - data.desiredState()).cwiseAbs2().dot(weights_)
                             : (data.u() - data.desiredInput()).cwiseAbs2().dot(weights_);
  }
  void addDerivatives(CostData& data, double scale, const Hessian* hessian, CostDerivatives& out) const override {
    if (of_ == Of::kState) out.lx += (2.0 * scale) * weights_.cwiseProduct(data.x() - data.desiredState());
    else out.lu += (2.0 * scale) * weights_.cwiseProduct(data.u() - data.desiredInput());
    if (!hessian) return;
    Matrix& h = of_ == Of::kState ? out.lxx : out.luu;
    h.diagonal() += (2.0 * scale) * weights_;
  }
  bool addConstantDiagonalHessian(Vector& state, Vector& input) const override {
    (of_ == Of::kState ? state : input) += 2.0 * weights_;
    return true;
  }
  bool dependsOnInput() const override { return of_ == Of::kInput; }

 private:
  Of of_;
  Vector weights_;
};

// ---------------------------------------------------------------------------
/// Residuals that depend on the configuration only, through body-fixed vectors: the
/// common part of the orientation and position terms. Each tracked item contributes
/// weight_k |v_k(q) - v_k(q_d)|^2 for its vectors v_k (a point, or a body's three axes).
struct AttachedVector {
  int body;
  Vector3 offset;
  Attachment kind;
  double weight;
  std::vector<int> chain;
};

class AttachedVectorsTerm : public CostTerm {
 public:
  AttachedVectorsTerm(std::string name, std::vector<AttachedVector> vectors, double weight, double terminal_weight)
      : CostTerm(std::move(name), weight, terminal_weight), vectors_(std::move(vectors)) {}

  double value(CostData& data) const override {
    const BodyFrames& at = data.frames();
    const BodyFrames& desired = data.desiredFrames();
    double sum = 0.0;
    for (const AttachedVector& v : vectors_)
      sum += v.weight * (attachedVector(at, v.body, v.offset, v.kind) - attachedVector(desired, v.body, v.offset, v.kind))
                            .squaredNorm();
    return sum;
  }

  void addDerivatives(CostData& data, double scale, const Hessian* hessian, CostDerivatives& out) const override {
    const Model& model = data.model();
    const int nq = model.numConfiguration();
    const BodyFrames& at = data.frames();
    const BodyFrames& desired = data.desiredFrames();
    // Only the chain's entries are nonzero: the Jacobian by its chain columns (the
    // gradient is evaluated at every time the LQ solves ask for).
    thread_local std::vector<Vector3> columns;
    for (const AttachedVector& v : vectors_) {
      const Vector3 now = attachedVector(at, v.body, v.offset, v.kind);
      const Vector3 residual = now - attachedVector(desired, v.body, v.offset, v.kind);
      const int n = static_cast<int>(v.chain.size());
      columns.resize(n);
      attachedJacobianColumns(model, at, v.chain, now, v.kind, columns.data());
      const double s = 2.0 * scale * v.weight;
      for (int k = 0; k < n; ++k) out.lx[model.bodyVariable(v.chain[k])] += s * columns[k].dot(residual);
      if (!hessian) continue;
      for (int k = 0; k < n; ++k) {
        const int vk = model.bodyVariable(v.chain[k]);
        for (int l = 0; l < n; ++l) out.lxx(vk, model.bodyVariable(v.chain[l])) += s * columns[k].dot(columns[l]);
      }
      if (*hessian == Hessian::kFull)
        addAttachedHessian(model, at, v.chain, now, v.kind, residual, s, out.lxx.topLeftCorner(nq, nq));
    }
  }

 protected:
  std::vector<AttachedVector> vectors_;
};

int requireBody(const Model& model, const std::string& body, const std::string& term) {
  const int b = model.bodyIndex(body);
  if (b < 0) {
    std::string known;
    for (const BodyDescription& d : model.description().bodies) known += (known.empty() ? "" : ", ") + d.name;
    throw MorphError("cost term '" + term + "': model '" + model.name() + "' has no body '" + body +
                     "' (its bodies: " + known + ")");
  }
  if (jointChain(model, b).empty())
    throw MorphError("cost term '" + term + "': body '" + body + "' is not moved by any joint");
  return b;
}

void checkWeight(double w, const std::string& what) {
  if (!std::isfinite(w) || w < 0) throw MorphError(what + ": the weight must be finite and >= 0");
}

/// sum_j ((c0 - cos^2 q_j) / c0)^3 over cos^2 q_j < c0 (makeSingularityGuard).
class SingularityGuard : public CostTerm {
 public:
  SingularityGuard(std::string name, std::vector<int> joints, double c0, double weight)
      : CostTerm(std::move(name), weight, 0.0), joints_(std::move(joints)), c0_(c0) {}
  double value(CostData& data) const override {
    double sum = 0.0;
    for (const int j : joints_) {
      const double c = std::cos(data.x()[j]);
      const double gap = (c0_ - c * c) / c0_;
      if (gap > 0.0) sum += gap * gap * gap;
    }
    return sum;
  }
  void addDerivatives(CostData& data, double scale, const Hessian* hessian, CostDerivatives& out) const override {
    for (const int j : joints_) {
      const double b = data.x()[j], c = std::cos(b), s = std::sin(b);
      const double gap = (c0_ - c * c) / c0_;
      if (gap <= 0.0) continue;
      // p(r) = ((c0 - r) / c0)^3 of r = cos^2 b: p' = -3 gap^2 / c0, p'' = 6 gap / c0^2;
      // r' = -2 c s = -sin 2b, r'' = -2 cos 2b.
      const double p1 = -3.0 * gap * gap / c0_, p2 = 6.0 * gap / (c0_ * c0_);
      const double r1 = -2.0 * c * s, r2 = -2.0 * (c * c - s * s);
      out.lx[j] += scale * p1 * r1;
      if (!hessian) continue;
      out.lxx(j, j) += scale * (p2 * r1 * r1 + (*hessian == Hessian::kFull ? p1 * r2 : 0.0));
    }
  }

 private:
  std::vector<int> joints_;
  double c0_;
};

/// sum_s (tension_s / scale)^2 (makeTensionEffort): Gauss-Newton Hessians here, the
/// tensions' curvature through addTensionGradient (CostTerm::dependsOnTensions).
class TensionEffort : public CostTerm {
 public:
  TensionEffort(std::string name, double scale, double weight)
      : CostTerm(std::move(name), weight, 0.0), inverse_(1.0 / scale) {}
  double value(CostData& data) const override { return (inverse_ * data.tension()).squaredNorm(); }
  void addDerivatives(CostData& data, double scale, const Hessian* hessian, CostDerivatives& out) const override {
    const Matrix& jacobian = data.tensionJacobian();
    const Vector& tension = data.tension();
    const int nx = data.model().numState(), nu = data.model().numInput();
    const double s = 2.0 * scale * inverse_ * inverse_;
    out.lx.noalias() += s * jacobian.leftCols(nx).transpose() * tension;
    out.lu.noalias() += s * jacobian.rightCols(nu).transpose() * tension;
    if (!hessian) return;
    out.lxx.noalias() += s * jacobian.leftCols(nx).transpose() * jacobian.leftCols(nx);
    out.lxu.noalias() += s * jacobian.leftCols(nx).transpose() * jacobian.rightCols(nu);
    out.luu.noalias() += s * jacobian.rightCols(nu).transpose() * jacobian.rightCols(nu);
  }
  void addTensionGradient(CostData& data, double scale, Vector& c) const override {
    c += (2.0 * scale * inverse_ * inverse_) * data.tension();
  }
  bool dependsOnInput() const override { return true; }
  bool dependsOnTensions() const override { return true; }

 private:
  double inverse_;
};

/// What a term built by makeBodyOrientation tracks, whichever its metric (the report's
/// orientation errors: trackedBodies).
struct TracksBodies {
  std::vector<TrackedBody> bodies_;
};
/// A tracked body resolved on the model: its index, weight and joint chain.
struct ResolvedBody {
  int body;
  double weight;
  std::vector<int> chain;
};
/// Marks a term built by makeBodyOrientation / makeBodyPosition with what it tracks.
class BodyOrientationTerm : public AttachedVectorsTerm, public TracksBodies {
 public:
  BodyOrientationTerm(std::string name, std::vector<AttachedVector> v, std::vector<TrackedBody> bodies, double w, double tw)
      : AttachedVectorsTerm(std::move(name), std::move(v), w, tw), TracksBodies{std::move(bodies)} {}
};
/// sum_b weight_b theta_b^2 with theta_b = |log(R_b(q) R_b(q_d)')| (rad), the angle of
/// the rotation between the body and its desired orientation (makeBodyOrientation,
/// OrientationMetric::kGeodesic). With phi = theta axis (world frame) and the body's
/// world angular Jacobian J (columns: the chain's revolute axes a_i), a rotation
/// delta of the body moves phi by Jl^-1(phi) delta, Jl the left Jacobian of SO(3), and
/// Jl^-1(phi)' phi = phi, so
///   gradient   2 w J' phi,
///   Hessian    2 w (J' Jl^-1(phi) J + T),  T_ji = phi . (a_i x a_j) for i above j,
///   Gauss-Newton  2 w (Jl^-1 J)' (Jl^-1 J).
/// Unlike |R - R_d|_F^2 = 4 (1 - cos theta), convex in theta up to theta = pi: its
/// slope does not vanish on a half-turn error (where the Frobenius form is at its
/// maximum and concave), so a limb a half turn off is still pulled round.
class GeodesicOrientationTerm : public CostTerm, public TracksBodies {
 public:
  GeodesicOrientationTerm(std::string name, std::vector<ResolvedBody> tracked, std::vector<TrackedBody> bodies, double w,
                          double tw)
      : CostTerm(std::move(name), w, tw), TracksBodies{std::move(bodies)}, tracked_(std::move(tracked)) {}

  double value(CostData& data) const override {
    const BodyFrames& at = data.frames();
    const BodyFrames& desired = data.desiredFrames();
    double sum = 0.0;
    for (const ResolvedBody& b : tracked_) {
      const double theta = rotationError(at, desired, b.body).norm();
      sum += b.weight * theta * theta;
    }
    return sum;
  }

  void addDerivatives(CostData& data, double scale, const Hessian* hessian, CostDerivatives& out) const override {
    const Model& model = data.model();
    const BodyFrames& at = data.frames();
    const BodyFrames& desired = data.desiredFrames();
    const auto& descriptions = model.description().bodies;
    for (const ResolvedBody& b : tracked_) {
      const Vector3 phi = rotationError(at, desired, b.body);
      const double s = 2.0 * scale * b.weight;
      // The chain's angular Jacobian columns (prismatic joints: none).
      const int n = static_cast<int>(b.chain.size());
      // Per-thread buffers: no allocation per evaluation once sized (the terms are
      // shared by the solver's threads).
      thread_local Eigen::Matrix<double, 3, Eigen::Dynamic> jac, jl_inv_jac;
      thread_local Matrix h;
      jac.resize(3, n);
      for (int k = 0; k < n; ++k) {
        const int i = b.chain[k];
        jac.col(k) = descriptions[i].joint_type == JointType::kRevolute ? at.axis[i] : Vector3::Zero();
        out.lx[model.bodyVariable(i)] += s * jac.col(k).dot(phi);
      }
      if (!hessian) continue;
      const Matrix3 jl_inv = inverseLeftJacobian(phi);
      h.resize(n, n);
      jl_inv_jac.noalias() = jl_inv * jac;
      if (*hessian == Hessian::kGaussNewton) {
        h.noalias() = jl_inv_jac.transpose() * jl_inv_jac;
      } else {
        h.noalias() = jac.transpose() * jl_inv_jac;
        for (int k = 1; k < n; ++k)  // T: the axes below turn with the joints above
          for (int l = 0; l < k; ++l) h(k, l) += phi.dot(jac.col(l).cross(jac.col(k)));
        for (int k = 1; k < n; ++k)  // symmetric but for round-off
          for (int l = 0; l < k; ++l) h(k, l) = h(l, k) = 0.5 * (h(k, l) + h(l, k));
      }
      for (int k = 0; k < n; ++k)
        for (int l = 0; l < n; ++l)
          out.lxx(model.bodyVariable(b.chain[k]), model.bodyVariable(b.chain[l])) += s * h(k, l);
    }
  }

 private:
  /// phi = theta axis of R R_d' (world frame), theta in [0, pi].
  static Vector3 rotationError(const BodyFrames& at, const BodyFrames& desired, int body) {
    const Eigen::AngleAxisd error(Matrix3(at.rotation[body] * desired.rotation[body].transpose()));
    return error.angle() * error.axis();
  }
  /// Jl^-1(phi) = I - phi^ / 2 + (1 / theta^2 - cot(theta / 2) / (2 theta)) phi^2.
  static Matrix3 inverseLeftJacobian(const Vector3& phi) {
    const double theta = phi.norm();
    Matrix3 hat;
    hat << 0, -phi.z(), phi.y(), phi.z(), 0, -phi.x(), -phi.y(), phi.x(), 0;
    const double c = theta < 1e-4 ? 1.0 / 12.0 + theta * theta / 720.0
                                  : 1.0 / (theta * theta) - std::cos(0.5 * theta) / (2.0 * theta * std::sin(0.5 * theta));
    return Matrix3::Identity() - 0.5 * hat + c * hat * hat;
  }
  std::vector<ResolvedBody> tracked_;
};
class BodyPositionTerm : public AttachedVectorsTerm {
 public:
  BodyPositionTerm(std::string name, std::vector<AttachedVector> v, std::vector<TrackedPoint> points, double w, double tw)
      : AttachedVectorsTerm(std::move(name), std::move(v), w, tw), points_(std::move(points)) {}
  std::vector<TrackedPoint> points_;
};
}  // namespace

std::shared_ptr<const CostTerm> makeStateTracking(std::string name, Vector weights, double weight,
                                                  double terminal_weight) {
  if (!weights.allFinite() || (weights.array() < 0).any())
    throw MorphError("cost term '" + name + "': state weights must be finite and >= 0");
  return std::make_shared<Tracking>(std::move(name), Tracking::Of::kState, std::move(weights), weight, terminal_weight);
}

std::shared_ptr<const CostTerm> makeInputTracking(std::string name, Vector weights, double weight) {
  if (!weights.allFinite() || (weights.array() < 0).any())
    throw MorphError("cost term '" + name + "': input weights must be finite and >= 0");
  return std::make_shared<Tracking>(std::move(name), Tracking::Of::kInput, std::move(weights), weight, 0.0);
}

std::shared_ptr<const CostTerm> makeBodyOrientation(const Model& model, std::string name,
                                                    std::vector<TrackedBody> bodies, double weight,
                                                    double terminal_weight, OrientationMetric metric) {
  std::vector<ResolvedBody> tracked;  // each body checked once, whichever the metric
  for (const TrackedBody& b : bodies) {
    checkWeight(b.weight, "cost term '" + name + "': body '" + b.body + "'");
    const int index = requireBody(model, b.body, name);
    tracked.push_back({index, b.weight, jointChain(model, index)});
  }
  if (metric == OrientationMetric::kGeodesic)
    return std::make_shared<GeodesicOrientationTerm>(std::move(name), std::move(tracked), std::move(bodies), weight,
                                                     terminal_weight);
  std::vector<AttachedVector> vectors;
  for (const ResolvedBody& b : tracked)
    for (int axis = 0; axis < 3; ++axis)  // |R - R_d|_F^2: the three columns
      vectors.push_back({b.body, Vector3::Unit(axis), Attachment::kDirection, b.weight, b.chain});
  return std::make_shared<BodyOrientationTerm>(std::move(name), std::move(vectors), std::move(bodies), weight,
                                               terminal_weight);
}

std::shared_ptr<const CostTerm> makeBodyPosition(const Model& model, std::string name,
                                                 std::vector<TrackedPoint> points, double weight,
                                                 double terminal_weight) {
  std::vector<AttachedVector> vectors;
  for (const TrackedPoint& p : points) {
    checkWeight(p.weight, "cost term '" + name + "': point '" + p.name + "'");
    if (!p.offset.allFinite()) throw MorphError("cost term '" + name + "': point '" + p.name + "': offset is not finite");
    const int index = requireBody(model, p.body, name);
    vectors.push_back({index, p.offset, Attachment::kPoint, p.weight, jointChain(model, index)});
  }
  return std::make_shared<BodyPositionTerm>(std::move(name), std::move(vectors), std::move(points), weight,
                                            terminal_weight);
}

std::shared_ptr<const CostTerm> makeSingularityGuard(const Model& model, std::string name,
                                                     std::vector<std::string> middle_joints, double margin_rad,
                                                     double weight) {
  if (!(margin_rad > 0.0 && margin_rad < M_PI / 2))
    throw MorphError("cost term '" + name + "': the margin must be between 0 and 90 degrees");
  std::vector<int> joints;
  for (const std::string& j : middle_joints) {
    const int i = model.configurationIndex(j);
    if (i < 0 || i >= model.numDynamic())
      throw MorphError("cost term '" + name + "': '" + j + "' is not a joint variable of model '" + model.name() + "'");
    joints.push_back(i);
  }
  const double s = std::sin(margin_rad);
  return std::make_shared<SingularityGuard>(std::move(name), std::move(joints), s * s, weight);
}

std::shared_ptr<const CostTerm> makeTensionEffort(const Model& model, std::string name, double scale, double weight) {
  if (model.numStrings() == 0) throw MorphError("cost term '" + name + "': model '" + model.name() + "' has no strings");
  if (!(scale > 0.0)) throw MorphError("cost term '" + name + "': the tension scale must be > 0 (N)");
  return std::make_shared<TensionEffort>(std::move(name), scale, weight);
}

std::vector<TrackedBody> trackedBodies(const CostModel& cost) {
  std::vector<TrackedBody> out;
  for (const auto& term : cost.terms)
    if (const auto* t = dynamic_cast<const TracksBodies*>(term.get()))
      out.insert(out.end(), t->bodies_.begin(), t->bodies_.end());
  return out;
}

std::vector<TrackedPoint> trackedPoints(const CostModel& cost) {
  std::vector<TrackedPoint> out;
  for (const auto& term : cost.terms)
    if (const auto* t = dynamic_cast<const BodyPositionTerm*>(term.get()))
      out.insert(out.end(), t->points_.begin(), t->points_.end());
  return out;
}

}  // namespace marionette_morph
