// Statics of a marionette: potential energy, generalized gravity forces, and the rest
// pose (the stable static equilibrium under the loop closures with the string
// variables held).
#pragma once

#include "marionette_morph/core/model.hpp"

namespace marionette_morph {

/// Gravitational potential energy V(q) = -sum_i m_i g . c_i (J), c_i the world centre
/// of mass of body i.
double potentialEnergy(const Model& model, const Vector& q);

/// dV/dq_dyn (N m for revolute, N for prismatic variables): the joint efforts that
/// hold the bodies still against gravity, strings not counted.
Vector gravityForces(const Model& model, const Vector& q);

struct RestPoseResult {
  Vector configuration;          ///< on the constraint manifold, string variables held
  int iterations = 0;
  double gradient_norm = 0.0;    ///< |projected dV/dq|_inf at the result
  double min_stiffness = 0.0;    ///< smallest eigenvalue of the reduced Hessian (> 0: stable)
};

/// The stable static equilibrium nearest `nominal` (nq values: the dynamic part is the
/// start, the string variables are held): minimizes V over the dynamic variables on
/// the constraint manifold (projected Newton with eigenvalue-modified Hessian and an
/// Armijo search on V). Throws MorphError if it finds no minimum within
/// `max_iterations` (e.g. an unstable or singular configuration).
RestPoseResult findRestPose(const Model& model, const Vector& nominal, double tolerance = 1e-10,
                            int max_iterations = 200);

}  // namespace marionette_morph
