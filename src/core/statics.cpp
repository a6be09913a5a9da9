#include "marionette_morph/core/statics.hpp"

#include <Eigen/Eigenvalues>
#include <Eigen/QR>
#include <cmath>

#include "residual.hpp"

namespace marionette_morph {

double potentialEnergy(const Model& model, const Vector& q) {
  detail::BodyKinematics<double> k;
  detail::forwardKinematics<double>(model, q, q, q, k, false);
  const Vector3& g = model.description().gravity;
  double v = 0.0;
  for (int i = 0; i < model.numBodies(); ++i) {
    const BodyDescription& b = model.description().bodies[i];
    if (b.mass > 0.0) v -= b.mass * g.dot(k.origin[i] + k.rotation[i] * b.com);
  }
  return v;
}

Vector gravityForces(const Model& model, const Vector& q) {
  const Vector zero = Vector::Zero(q.size());
  const Vector no_tension = Vector::Zero(model.numStrings());
  Vector r;
  detail::inverseDynamicsResidual<double>(model, q, zero, zero, no_tension, r);
  return r.head(model.numDynamic());
}

namespace {
/// Gradient of the Lagrangian V - lambda' phi over the dynamic variables at fixed lambda.
Vector lagrangianGradient(const Model& model, const Vector& q, const Vector& lambda) {
  const int nd = model.numDynamic();
  Vector g = gravityForces(model, q);
  if (model.numStrings() > 0) g -= constraintJacobian(model, q).leftCols(nd).transpose() * lambda;
  return g;
}

bool projectConfiguration(const Model& model, Vector& q) {
  Vector x = Vector::Zero(model.numState());
  x.head(model.numConfiguration()) = q;
  if (!projectOntoConstraints(model, x, 1e-13, 30)) return false;
  q = x.head(model.numConfiguration());
  return true;
}
}  // namespace

RestPoseResult findRestPose(const Model& model, const Vector& nominal, double tolerance, int max_iterations) {
  const int nq = model.numConfiguration(), nd = model.numDynamic(), ns = model.numStrings();
  if (nominal.size() != nq) throw MorphError("findRestPose: the nominal pose needs " + std::to_string(nq) + " values");
  RestPoseResult result;
  Vector q = nominal;
  if (!projectConfiguration(model, q))
    throw MorphError("rest pose of " + model.name() + ": the nominal pose cannot be put on the string constraints");
  double v = potentialEnergy(model, q);
  for (int it = 0; it <= max_iterations; ++it) {
    // Null space of the constraint Jacobian (the directions the strings allow).
    Matrix n_basis = Matrix::Identity(nd, nd);
    Vector lambda = Vector::Zero(ns);
    const Vector g = gravityForces(model, q);
    if (ns > 0) {
      const Matrix jd = constraintJacobian(model, q).leftCols(nd);
      Eigen::ColPivHouseholderQR<Matrix> qr(jd.transpose());
      if (qr.rank() < ns) throw MorphError("rest pose of " + model.name() + ": the string constraints are singular");
      const Matrix qfull = qr.householderQ() * Matrix::Identity(nd, nd);
      n_basis = qfull.rightCols(nd - ns);
      lambda = (jd * jd.transpose()).ldlt().solve(jd * g);
    }
    // N' (g - J' lambda) = N' g: the basis spans the Jacobian's null space.
    const Vector reduced_gradient = n_basis.transpose() * g;
    // Reduced Hessian of the Lagrangian by central differences of its exact gradient.
    Matrix h(nd, nd);
    const double step = 1e-6;
    for (int j = 0; j < nd; ++j) {
      Vector qp = q, qm = q;
      qp[j] += step;
      qm[j] -= step;
      h.col(j) = (lagrangianGradient(model, qp, lambda) - lagrangianGradient(model, qm, lambda)) / (2 * step);
    }
    const Matrix hr = n_basis.transpose() * (0.5 * (h + h.transpose())) * n_basis;
    Eigen::SelfAdjointEigenSolver<Matrix> eig(hr);
    result.configuration = q;
    result.iterations = it;
    result.gradient_norm = reduced_gradient.lpNorm<Eigen::Infinity>();
    result.min_stiffness = eig.eigenvalues().size() ? eig.eigenvalues().minCoeff() : 0.0;
    if (result.gradient_norm <= tolerance) {
      if (result.min_stiffness <= 0.0)
        throw MorphError("rest pose of " + model.name() + ": the equilibrium found is not stable (stiffness " +
                         std::to_string(result.min_stiffness) + ")");
      return result;
    }
    // Newton step with the Hessian's eigenvalues made positive (a descent direction).
    const Vector scale = eig.eigenvalues().cwiseAbs().cwiseMax(1e-8 * std::max(1.0, eig.eigenvalues().cwiseAbs().maxCoeff()));
    const Vector reduced_step = -eig.eigenvectors() * (eig.eigenvectors().transpose() * reduced_gradient).cwiseQuotient(scale);
    Vector direction = Vector::Zero(nq);
    direction.head(nd) = n_basis * reduced_step;
    const double slope = reduced_gradient.dot(reduced_step);
    double gamma = 1.0;
    bool accepted = false;
    for (int trial = 0; trial < 40; ++trial, gamma *= 0.5) {
      Vector trial_q = q + gamma * direction;
      if (!projectConfiguration(model, trial_q)) continue;
      const double trial_v = potentialEnergy(model, trial_q);
      if (trial_v <= v + 1e-4 * gamma * slope || std::abs(trial_v - v) <= 1e-15 * std::max(1.0, std::abs(v))) {
        q = trial_q;
        v = trial_v;
        accepted = true;
        break;
      }
    }
    if (!accepted) break;
  }
  throw MorphError("rest pose of " + model.name() + ": no stable equilibrium found (|dV| " +
                   std::to_string(result.gradient_norm) + " after " + std::to_string(result.iterations) + " iterations)");
}

}  // namespace marionette_morph
