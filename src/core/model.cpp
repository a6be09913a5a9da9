#include "marionette_morph/core/model.hpp"

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <set>

#include "residual.hpp"

namespace marionette_morph {

namespace {
int findIndex(const std::vector<std::string>& names, const std::string& name) {
  const auto it = std::find(names.begin(), names.end(), name);
  return it == names.end() ? -1 : static_cast<int>(it - names.begin());
}
}  // namespace

Model::Model(ModelDescription description) : description_(std::move(description)) {
  const std::string where = "model '" + description_.name + "': ";
  std::set<std::string> seen;
  auto addName = [&](const std::string& name, const std::string& what) {
    if (name.empty()) throw MorphError(where + what + " has an empty variable name");
    if (!seen.insert(name).second) throw MorphError(where + "variable '" + name + "' is defined twice");
    configuration_names_.push_back(name);
  };
  std::vector<std::string> body_names;
  for (size_t i = 0; i < description_.bodies.size(); ++i) {
    const BodyDescription& b = description_.bodies[i];
    if (b.parent >= static_cast<int>(i) || b.parent < -1)
      throw MorphError(where + "body '" + b.name + "' must come after its parent");
    if (!(b.mass >= 0.0) || !std::isfinite(b.mass))
      throw MorphError(where + "body '" + b.name + "': mass must be a finite number >= 0 kg");
    if (!b.inertia.allFinite() || !b.com.allFinite() || !b.joint_origin.allFinite() ||
        !b.joint_rotation.allFinite() || !b.joint_axis.allFinite() || !std::isfinite(b.damping))
      throw MorphError(where + "body '" + b.name + "': a non-finite value in its joint, inertia or centre of mass");
    if (b.joint_type != JointType::kFixed && std::abs(b.joint_axis.norm() - 1.0) > 1e-9)
      throw MorphError(where + "joint axis of body '" + b.name + "' is not a unit vector");
    body_names.push_back(b.name);
    if (b.joint_type == JointType::kFixed) {
      body_variable_.push_back(-1);
    } else {
      body_variable_.push_back(num_dynamic_++);
      addName(b.variable, "joint of body '" + b.name + "'");
    }
  }
  for (const std::string& k : description_.kinematic_variables) addName(k, "kinematic variable");
  for (const std::string& k : description_.kinematic_variables) input_names_.push_back(k + "_ddot");
  for (const StringDescription& s : description_.strings) {
    string_names_.push_back(s.name);
    const int body = findIndex(body_names, s.body);
    if (body < 0) throw MorphError(where + "string '" + s.name + "' hangs from unknown body '" + s.body + "'");
    string_body_.push_back(body);
    std::array<int, 3> anchor{-1, -1, -1};
    for (int a = 0; a < 3; ++a) {
      if (s.anchor_variables[a].empty()) continue;
      const int k = findIndex(description_.kinematic_variables, s.anchor_variables[a]);
      if (k < 0)
        throw MorphError(where + "string '" + s.name + "': anchor variable '" + s.anchor_variables[a] +
                         "' is not a kinematic variable");
      anchor[a] = num_dynamic_ + k;
    }
    string_anchor_index_.push_back(anchor);
    const int li = findIndex(description_.kinematic_variables, s.length_variable);
    if (li < 0)
      throw MorphError(where + "string '" + s.name + "': length variable '" + s.length_variable +
                       "' is not a kinematic variable");
    string_length_index_.push_back(num_dynamic_ + li);
    if (!std::isfinite(s.min_tension) || s.min_tension < 0)
      throw MorphError(where + "string '" + s.name + "': min_tension must be a finite tension >= 0 N");
  }
  for (const RigLimit& limit : description_.rig_limits) {
    if (findIndex(description_.kinematic_variables, limit.variable) < 0)
      throw MorphError(where + "rig limit on '" + limit.variable + "': not a kinematic variable");
    if (std::isnan(limit.lower) || std::isnan(limit.upper) || !(limit.lower < limit.upper) ||
        limit.lower == std::numeric_limits<double>::infinity() || limit.upper == -std::numeric_limits<double>::infinity())
      throw MorphError(where + "rig limit on '" + limit.variable + "': needs lower < upper (m)");
  }
  if (description_.rest_configuration.size() != 0 &&
      description_.rest_configuration.size() != numConfiguration())
    throw MorphError(where + "rest configuration has the wrong size");
}

int Model::bodyIndex(const std::string& name) const {
  for (int i = 0; i < numBodies(); ++i)
    if (description_.bodies[i].name == name) return i;
  return -1;
}

int Model::configurationIndex(const std::string& name) const {
  return findIndex(configuration_names_, name);
}

Vector Model::restState() const {
  if (description_.rest_configuration.size() == 0)
    throw MorphError("model '" + name() + "' has no rest configuration");
  Vector x = Vector::Zero(numState());
  x.head(numConfiguration()) = description_.rest_configuration;
  return x;
}

ModelData::ModelData(const Model& model) {
  const int nx = model.numState(), nu = model.numInput(), ny = model.numDynamic() + model.numStrings();
  xdot = Vector::Zero(nx);
  multipliers = Vector::Zero(model.numStrings());
  tension = Vector::Zero(model.numStrings());
  A = Matrix::Zero(nx, nx);
  B = Matrix::Zero(nx, nu);
  hess_xx = Matrix::Zero(nx, nx);
  hess_xu = Matrix::Zero(nx, nu);
  hess_uu = Matrix::Zero(nu, nu);
  kkt = Matrix::Zero(ny, ny);
  acc_mult = Vector::Zero(ny);
  constraint_jacobian = Matrix::Zero(model.numStrings(), model.numConfiguration());
  residual_jacobian = Matrix::Zero(ny, nx + nu);
  tension_jacobian = Matrix::Zero(model.numStrings(), nx + nu);
}

namespace detail {
void dynamicMassMatrix(const Model& model, const BodyKinematics<double>& k, Eigen::Ref<Matrix> mass) {
  // M = sum over bodies of m Jv' Jv + Jw' I Jw (world frame), with the columns of the
  // body's dynamic ancestor joints k: Jv_k = axis_k x (c - origin_k), Jw_k = axis_k
  // (revolute) or Jv_k = axis_k, Jw_k = 0 (prismatic).
  const int nd = model.numDynamic();
  const auto& bodies = model.description().bodies;
  thread_local std::vector<int> chain;
  thread_local std::vector<Vector3> jv, jw, inertia_jw;
  mass.setZero();
  for (int b = 0; b < model.numBodies(); ++b) {
    if (bodies[b].mass <= 0.0 && bodies[b].inertia.isZero()) continue;
    const Vector3 c = k.origin[b] + k.rotation[b] * bodies[b].com;
    const Matrix3 inertia = k.rotation[b] * bodies[b].inertia * k.rotation[b].transpose();
    chain.clear();
    jv.clear();
    jw.clear();
    for (int i = b; i >= 0; i = bodies[i].parent) {
      const int var = model.bodyVariable(i);
      if (var < 0 || var >= nd) continue;
      chain.push_back(var);
      if (bodies[i].joint_type == JointType::kRevolute) {
        jv.push_back(k.axis[i].cross(c - k.origin[i]));
        jw.push_back(k.axis[i]);
      } else {
        jv.push_back(k.axis[i]);
        jw.push_back(Vector3::Zero());
      }
    }
    inertia_jw.resize(chain.size());
    for (size_t e = 0; e < chain.size(); ++e) inertia_jw[e] = inertia * jw[e];
    for (size_t a = 0; a < chain.size(); ++a)
      for (size_t e = a; e < chain.size(); ++e) {  // symmetric
        const double entry = bodies[b].mass * jv[a].dot(jv[e]) + jw[a].dot(inertia_jw[e]);
        mass(chain[a], chain[e]) += entry;
        if (e != a) mass(chain[e], chain[a]) += entry;
      }
  }
}

void solveAccelerations(const Model& model, ModelData& data, const Vector& x, const Vector& u) {
  const int nq = model.numConfiguration(), nd = model.numDynamic(), ns = model.numStrings();
  thread_local Vector q, qd, qdd, lambda, r0;
  thread_local BodyKinematics<double> k;
  Matrix& jac = data.constraint_jacobian;
  q = x.head(nq);
  qd = x.tail(nq);
  qdd.resize(nq);
  qdd.head(nd).setZero();
  qdd.tail(nq - nd) = u;
  lambda.setZero(ns);
  inverseDynamicsResidual<double>(model, q, qd, qdd, lambda, r0, k);
  // The residual is K (q_dyn_ddot, lambda) + r0 with K = [M_dd, -J_d'; J_d, 0]: the
  // dynamic block of the mass matrix and the constraint Jacobian's dynamic columns, both
  // from the bodies' positions of the same kinematics pass.
  dynamicMassMatrix(model, k, data.kkt.topLeftCorner(nd, nd));
  if (ns > 0) {
    constraintJacobian(model, q, k, jac);
    data.kkt.topRightCorner(nd, ns) = -jac.leftCols(nd).transpose();
    data.kkt.bottomLeftCorner(ns, nd) = jac.leftCols(nd);
    data.kkt.bottomRightCorner(ns, ns).setZero();
  }
  const bool factorized = data.kkt_lu.compute(data.kkt);
  const auto pivots = data.kkt_lu.matrixLU().diagonal().cwiseAbs();
  // Singular: a vanishing pivot, or (only estimated when the pivots are uneven, as the
  // estimate costs as much as the factorization) a vanishing reciprocal condition.
  const double pivot_ratio = factorized ? pivots.minCoeff() / pivots.maxCoeff() : 0.0;
  if (!(pivot_ratio > 1e-12) || (pivot_ratio < 1e-6 && !(Eigen::PartialPivLU<Matrix>(data.kkt).rcond() > 1e-13))) {
    throw MorphError("model '" + model.name() +
                     "': the dynamics' equations are singular at this configuration: the string constraints (a "
                     "string that cannot act on the joints, e.g. a straight arm under a vertical string), or masses "
                     "and inertias of scales too far apart for double precision");
  }
  data.acc_mult = -r0;
  data.kkt_lu.solveInPlace(data.acc_mult);
}
}  // namespace detail

void computeDynamics(const Model& model, ModelData& data, const Vector& x, const Vector& u) {
  const int nq = model.numConfiguration(), nd = model.numDynamic();
  detail::solveAccelerations(model, data, x, u);
  data.xdot.head(nq) = x.tail(nq);
  data.xdot.segment(nq, nd) = data.acc_mult.head(nd);
  data.xdot.tail(nq - nd) = u;
  data.multipliers = data.acc_mult.tail(model.numStrings());
  data.tension = -data.multipliers;
}

namespace {
/// phi and phi_dot of every string at (q, qdot), and d phi / d q, from one kinematics
/// pass; any output may be null (qdot is read only for phi_dot: callers that want
/// positions only pass q again).
void stringResiduals(const Model& model, const Vector& q, const Vector& qdot, Vector* phi, Vector* phi_dot,
                     Matrix* jac = nullptr) {
  thread_local Vector zero;
  thread_local detail::BodyKinematics<double> k;
  zero.setZero(q.size());
  detail::forwardKinematics<double>(model, q, qdot, zero, k, phi_dot != nullptr);
  if (phi) phi->resize(model.numStrings());
  if (phi_dot) phi_dot->resize(model.numStrings());
  for (int s = 0; s < model.numStrings(); ++s) {
    const Vector3 d = detail::hookPosition(model, s, k) - detail::anchorPosition(model, s, q);
    if (phi) (*phi)[s] = d.norm() - q[model.stringLengthIndex(s)];
    if (phi_dot) {
      const auto p = detail::stringPoints<double>(model, s, k, q, qdot, zero);
      (*phi_dot)[s] = d.normalized().dot(p.hook_vel - p.anchor_vel) - p.length_vel;
    }
  }
  if (jac) detail::constraintJacobian(model, q, k, *jac);
}
}  // namespace

Vector constraintResidual(const Model& model, const Vector& q) {
  Vector phi;
  stringResiduals(model, q, q, &phi, nullptr);
  return phi;
}

Vector constraintVelocityResidual(const Model& model, const Vector& q, const Vector& qdot) {
  Vector phi_dot;
  stringResiduals(model, q, qdot, nullptr, &phi_dot);
  return phi_dot;
}

Matrix constraintJacobian(const Model& model, const Vector& q) {
  Matrix jac;
  stringResiduals(model, q, q, nullptr, nullptr, &jac);
  return jac;
}

namespace detail {
void constraintJacobian(const Model& model, const Vector& q, const BodyKinematics<double>& k, Matrix& jac) {
  // Per string the chain from its hook's body to the root:
  // d hook / d q_j = axis_j x (hook - origin_j) (revolute) or axis_j (prismatic), and
  // phi = |hook - anchor| - length has d phi = n . (d hook - d anchor) - d length.
  jac.setZero(model.numStrings(), model.numConfiguration());
  const auto& bodies = model.description().bodies;
  for (int s = 0; s < model.numStrings(); ++s) {
    const Vector3 hook = hookPosition(model, s, k);
    const Vector3 n = (hook - anchorPosition(model, s, q)).normalized();
    for (int i = model.stringBody(s); i >= 0; i = bodies[i].parent) {
      const int var = model.bodyVariable(i);
      if (var < 0) continue;
      if (bodies[i].joint_type == JointType::kRevolute) jac(s, var) += n.dot(k.axis[i].cross(hook - k.origin[i]));
      else if (bodies[i].joint_type == JointType::kPrismatic) jac(s, var) += n.dot(k.axis[i]);
    }
    const std::array<int, 3>& anchor = model.stringAnchorIndex(s);
    for (int a = 0; a < 3; ++a)
      if (anchor[a] >= 0) jac(s, anchor[a]) -= n[a];
    jac(s, model.stringLengthIndex(s)) -= 1.0;
  }
}
}  // namespace detail

bool projectOntoConstraints(const Model& model, Vector& x, double tolerance, int max_iterations) {
  const int nq = model.numConfiguration(), nd = model.numDynamic();
  if (model.numStrings() == 0) return true;
  // Per-thread workspace: this runs at every integrator step.
  thread_local Vector q, phi, phi_dot, multiplier, step;
  thread_local Matrix jac, normal;
  const int ns = model.numStrings();
  // `normal` holds the Cholesky factor L of J_d J_d' (the present `jac`) when factorized:
  // a few strings, so plain loops (Eigen's LDLT cost more than the rest of a call). A
  // string no dynamic variable moves (a zero pivot) gets no correction, as LDLT's solve
  // gives a zero pivot's component.
  bool factorized = false;
  auto correction = [&](const Vector& residual) -> const Vector& {  // J_d' (J_d J_d')^-1 residual
    if (!factorized) {
      normal.resize(ns, ns);  // J_d J_d' (lower triangle), in plain loops like the rest
      for (int j = 0; j < ns; ++j)
        for (int i = j; i < ns; ++i) {
          double sum = 0.0;
          for (int c = 0; c < nd; ++c) sum += jac(i, c) * jac(j, c);
          normal(i, j) = sum;
        }
      const double floor = 1e-14 * std::max(normal.diagonal().maxCoeff(), 1e-300);
      for (int j = 0; j < ns; ++j) {
        double pivot = normal(j, j);
        for (int k = 0; k < j; ++k) pivot -= normal(j, k) * normal(j, k);
        const bool dropped = !(pivot > floor);
        normal(j, j) = dropped ? 0.0 : std::sqrt(pivot);
        for (int i = j + 1; i < ns; ++i) {
          double sum = normal(i, j);
          for (int k = 0; k < j; ++k) sum -= normal(i, k) * normal(j, k);
          normal(i, j) = dropped ? 0.0 : sum / normal(j, j);
        }
      }
      factorized = true;
    }
    multiplier = residual;
    for (int i = 0; i < ns; ++i) {  // L y = r
      for (int k = 0; k < i; ++k) multiplier[i] -= normal(i, k) * multiplier[k];
      multiplier[i] = normal(i, i) > 0.0 ? multiplier[i] / normal(i, i) : 0.0;
    }
    for (int i = ns - 1; i >= 0; --i) {  // L' m = y
      for (int k = i + 1; k < ns; ++k) multiplier[i] -= normal(k, i) * multiplier[k];
      multiplier[i] = normal(i, i) > 0.0 ? multiplier[i] / normal(i, i) : 0.0;
    }
    step.setZero(nd);
    for (int i = 0; i < ns; ++i)
      for (int c = 0; c < nd; ++c) step[c] += jac(i, c) * multiplier[i];
    return step;
  };
  q = x.head(nq);
  // Gauss-Newton with the Jacobian at every iterate: the pass that checks a corrected q
  // also gives the Jacobian the velocity projection needs there (a simplified iteration
  // with the first Jacobian took a third kinematics pass for it: inside an integration
  // one correction nearly always suffices).
  stringResiduals(model, q, q, &phi, nullptr, &jac);
  bool converged = false;
  for (int it = 0; it < max_iterations; ++it) {
    if (phi.lpNorm<Eigen::Infinity>() <= tolerance) {
      converged = true;
      break;
    }
    q.head(nd) -= correction(phi);
    stringResiduals(model, q, q, &phi, nullptr, &jac);
    factorized = false;
  }
  if (!converged && phi.lpNorm<Eigen::Infinity>() > tolerance) return false;
  x.head(nq) = q;
  auto qd = x.tail(nq);
  phi_dot.noalias() = jac * qd;
  qd.head(nd) -= correction(phi_dot);
  return true;
}

void bodyPoses(const Model& model, const Vector& q, std::vector<Matrix3>& rotations, std::vector<Vector3>& origins) {
  detail::BodyKinematics<double> k;
  detail::forwardKinematics<double>(model, q, q, q, k, false);
  rotations = k.rotation;
  origins = k.origin;
}

std::vector<Vector3> drawingPoints(const Model& model, const Vector& q) {
  detail::BodyKinematics<double> k;
  detail::forwardKinematics<double>(model, q, q, q, k, false);
  std::vector<Vector3> points(k.origin.begin(), k.origin.end());
  for (int s = 0; s < model.numStrings(); ++s) {
    points.push_back(detail::hookPosition(model, s, k));
    points.push_back(detail::anchorPosition(model, s, q));
  }
  return points;
}

void placeStringsAboveHooks(const Model& model, Vector& q) {
  const int nb = model.numBodies();
  const std::vector<Vector3> points = drawingPoints(model, q);
  for (int s = 0; s < model.numStrings(); ++s) {
    const Vector3& hook = points[nb + 2 * s];
    Vector3 anchor = model.description().strings[s].anchor_constants;
    const std::array<int, 3>& idx = model.stringAnchorIndex(s);
    for (int a = 0; a < 3; ++a)
      if (idx[a] >= 0) {
        q[idx[a]] = hook[a];
        anchor[a] = hook[a];
      }
    q[model.stringLengthIndex(s)] = (hook - anchor).norm();
  }
}

void finiteDifferenceDerivatives(const Model& model, const Vector& x, const Vector& u, Matrix& A,
                                 Matrix& B, double step) {
  ModelData data(model);
  const int nx = model.numState(), nu = model.numInput();
  A.resize(nx, nx);
  B.resize(nx, nu);
  Vector xp = x, up = u;
  for (int j = 0; j < nx + nu; ++j) {
    double& v = j < nx ? xp[j] : up[j - nx];
    const double saved = v, h = step * (1.0 + std::abs(saved));
    v = saved + h;
    computeDynamics(model, data, xp, up);
    const Vector fp = data.xdot;
    v = saved - h;
    computeDynamics(model, data, xp, up);
    const Vector col = (fp - data.xdot) / (2.0 * h);
    v = saved;
    if (j < nx) A.col(j) = col; else B.col(j - nx) = col;
  }
}

}  // namespace marionette_morph
