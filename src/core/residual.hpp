// Private: the inverse-dynamics residual of the constrained marionette, written once
// for any scalar type (double, or forward-mode dual numbers for the derivatives).
//
//   r_dyn = M q_dyn_ddot + h + b q_dyn_dot - J_dyn' lambda        (one per dynamic variable)
//   r_str = phi_ddot + 2 beta phi_dot + beta^2 phi                 (one per string)
//
// computed by a recursive Newton-Euler pass in world coordinates: forward for body
// velocities and accelerations, backward for joint forces, with each string's force
// lambda_s n_s applied at its hook (n_s: unit vector from anchor to hook).
#pragma once

#include <Eigen/Geometry>
#include <vector>

#include "marionette_morph/core/model.hpp"

namespace marionette_morph {
namespace detail {

template <class S>
using Vec3 = Eigen::Matrix<S, 3, 1>;
template <class S>
using Mat3 = Eigen::Matrix<S, 3, 3>;
template <class S>
using VecX = Eigen::Matrix<S, Eigen::Dynamic, 1>;

template <class S>
Mat3<S> axisRotation(const Vector3& axis, const S& angle) {
  using std::cos;
  using std::sin;
  const S c = cos(angle), s = sin(angle);
  const S one_c = S(1.0) - c;
  const double x = axis.x(), y = axis.y(), z = axis.z();
  Mat3<S> r;
  r << c + x * x * one_c, x * y * one_c - z * s, x * z * one_c + y * s,
      y * x * one_c + z * s, c + y * y * one_c, y * z * one_c - x * s,
      z * x * one_c - y * s, z * y * one_c + x * s, c + z * z * one_c;
  return r;
}

/// Kinematic state of every body: rotation, joint-origin position, angular and linear
/// velocity and acceleration (world frame), and the world joint axis.
template <class S>
struct BodyKinematics {
  std::vector<Mat3<S>> rotation;
  std::vector<Vec3<S>> origin, omega, velocity, alpha, acceleration, axis;
};

/// Forward pass. qdd holds the full configuration acceleration (dynamic then
/// kinematic); only the dynamic part enters the bodies. With `rates` false only the
/// positions (rotation, origin, axis) are computed and qd, qdd are not read.
template <class S>
void forwardKinematics(const Model& model, const VecX<S>& q, const VecX<S>& qd,
                       const VecX<S>& qdd, BodyKinematics<S>& k, bool rates = true) {
  const int nb = model.numBodies();
  k.rotation.resize(nb);
  k.origin.resize(nb);
  k.axis.resize(nb);
  if (rates) {
    k.omega.resize(nb);
    k.velocity.resize(nb);
    k.alpha.resize(nb);
    k.acceleration.resize(nb);
  }
  for (int i = 0; i < nb; ++i) {
    const BodyDescription& b = model.description().bodies[i];
    const bool root = b.parent < 0;
    // Constant model data enters as double (a dual times a double costs a third of a
    // dual times a dual).
    const Mat3<S> r_joint = root ? Mat3<S>(b.joint_rotation.cast<S>())
                                 : Mat3<S>(k.rotation[b.parent] * b.joint_rotation);
    const Vec3<S> axis = r_joint * b.joint_axis;
    const Vec3<S> rel_fixed = root ? Vec3<S>(b.joint_origin.cast<S>())
                                   : Vec3<S>(k.rotation[b.parent] * b.joint_origin);
    const int var = model.bodyVariable(i);
    const S qi = var >= 0 ? q[var] : S(0.0);
    // rel: joint origin relative to the parent's origin (world frame).
    Vec3<S> rel = rel_fixed;
    if (b.joint_type == JointType::kRevolute) {
      k.rotation[i].noalias() = r_joint * axisRotation<S>(b.joint_axis, qi);
    } else {
      k.rotation[i] = r_joint;
      if (b.joint_type == JointType::kPrismatic) rel += axis * qi;
    }
    k.origin[i] = root ? rel : Vec3<S>(k.origin[b.parent] + rel);
    k.axis[i] = axis;
    if (!rates) continue;
    const S qdi = var >= 0 ? qd[var] : S(0.0);
    const S qddi = var >= 0 ? qdd[var] : S(0.0);
    if (root) {
      k.omega[i].setZero();
      k.velocity[i].setZero();
      k.alpha[i].setZero();
      k.acceleration[i].setZero();
    } else {
      const Vec3<S>& w_p = k.omega[b.parent];
      const Vec3<S>& al_p = k.alpha[b.parent];
      k.omega[i] = w_p;
      k.alpha[i] = al_p;
      k.velocity[i] = k.velocity[b.parent] + w_p.cross(rel);
      k.acceleration[i] = k.acceleration[b.parent] + al_p.cross(rel) + w_p.cross(w_p.cross(rel));
    }
    if (b.joint_type == JointType::kRevolute) {
      if (!root) k.alpha[i] += k.omega[b.parent].cross(axis) * qdi;
      k.omega[i] += axis * qdi;
      k.alpha[i] += axis * qddi;
    } else if (b.joint_type == JointType::kPrismatic) {
      k.velocity[i] += axis * qdi;
      k.acceleration[i] += axis * qddi;
      if (!root) k.acceleration[i] += 2.0 * k.omega[b.parent].cross(axis) * qdi;
    }
  }
}

/// Hook and anchor of string s: positions, velocities, accelerations (world).
template <class S>
struct StringPoints {
  Vec3<S> hook, hook_vel, hook_acc, anchor, anchor_vel, anchor_acc;
  S length, length_vel, length_acc;
};

/// Hook (from the bodies' positions in k) and anchor of string s, world frame (m).
template <class S>
Vec3<S> hookPosition(const Model& model, int s, const BodyKinematics<S>& k) {
  const int b = model.stringBody(s);
  return k.origin[b] + k.rotation[b] * model.description().strings[s].hook_offset;
}
inline Vector3 anchorPosition(const Model& model, int s, const Vector& q) {
  Vector3 anchor = model.description().strings[s].anchor_constants;
  const std::array<int, 3>& idx = model.stringAnchorIndex(s);
  for (int a = 0; a < 3; ++a)
    if (idx[a] >= 0) anchor[a] = q[idx[a]];
  return anchor;
}

/// Needs the rates in k (forwardKinematics with rates).
template <class S>
StringPoints<S> stringPoints(const Model& model, int s, const BodyKinematics<S>& k,
                             const VecX<S>& q, const VecX<S>& qd, const VecX<S>& qdd) {
  const StringDescription& str = model.description().strings[s];
  const int b = model.stringBody(s);
  StringPoints<S> p;
  const Vec3<S> off = k.rotation[b] * str.hook_offset;
  p.hook = k.origin[b] + off;
  p.hook_vel = k.velocity[b] + k.omega[b].cross(off);
  p.hook_acc = k.acceleration[b] + k.alpha[b].cross(off) + k.omega[b].cross(k.omega[b].cross(off));
  const std::array<int, 3>& idx = model.stringAnchorIndex(s);
  for (int a = 0; a < 3; ++a) {
    if (idx[a] >= 0) {
      p.anchor[a] = q[idx[a]];
      p.anchor_vel[a] = qd[idx[a]];
      p.anchor_acc[a] = qdd[idx[a]];
    } else {
      p.anchor[a] = S(str.anchor_constants[a]);
      p.anchor_vel[a] = S(0.0);
      p.anchor_acc[a] = S(0.0);
    }
  }
  const int li = model.stringLengthIndex(s);
  p.length = q[li];
  p.length_vel = qd[li];
  p.length_acc = qdd[li];
  return p;
}

/// The residual r (size nd + ns). qdd is the full configuration acceleration:
/// (q_dyn_ddot, u). lambda: string multipliers. Leaves the bodies' kinematics at
/// (q, qd, qdd) in k.
template <class S>
void inverseDynamicsResidual(const Model& model, const VecX<S>& q, const VecX<S>& qd,
                             const VecX<S>& qdd, const VecX<S>& lambda, VecX<S>& r, BodyKinematics<S>& k) {
  using std::sqrt;
  const int nb = model.numBodies(), nd = model.numDynamic(), ns = model.numStrings();
  const double beta = model.description().baumgarte_rate;
  // Per-thread scratch: no allocation once warm (this runs in every integrator step).
  thread_local std::vector<Vec3<S>> force, moment;
  forwardKinematics(model, q, qd, qdd, k);
  r.resize(nd + ns);
  force.assign(nb, Vec3<S>::Zero());
  moment.assign(nb, Vec3<S>::Zero());
  // String forces on the hooks, and the constraint rows.
  for (int s = 0; s < ns; ++s) {
    const StringPoints<S> p = stringPoints(model, s, k, q, qd, qdd);
    const Vec3<S> d = p.hook - p.anchor;
    const S dist = sqrt(d.squaredNorm());
    const Vec3<S> n = d / dist;
    const Vec3<S> w = p.hook_vel - p.anchor_vel;
    const S n_w = n.dot(w);
    const S phi = dist - p.length;
    const S phi_dot = n_w - p.length_vel;
    const S phi_ddot = n.dot(p.hook_acc - p.anchor_acc) + (w.squaredNorm() - n_w * n_w) / dist -
                       p.length_acc;
    r[nd + s] = phi_ddot + (2.0 * beta) * phi_dot + (beta * beta) * phi;
    const int b = model.stringBody(s);
    const Vec3<S> f = n * lambda[s];
    force[b] -= f;  // force[] accumulates what the joint must supply: m a - f_ext
    moment[b] -= (p.hook - k.origin[b]).cross(f);
  }
  const Vector3& gravity = model.description().gravity;
  for (int i = nb - 1; i >= 0; --i) {
    const BodyDescription& b = model.description().bodies[i];
    if (b.mass > 0.0) {
      const Vec3<S> sc = k.rotation[i] * b.com;
      const Vec3<S> acc_c = k.acceleration[i] + k.alpha[i].cross(sc) +
                            k.omega[i].cross(k.omega[i].cross(sc));
      const Vec3<S> f_c = b.mass * (acc_c - gravity);
      // I_world w = R (I (R' w)): three matrix-vector products, not R I R'.
      const Mat3<S>& rot = k.rotation[i];
      const Vec3<S> i_alpha = rot * (b.inertia * (rot.transpose() * k.alpha[i]));
      const Vec3<S> i_omega = rot * (b.inertia * (rot.transpose() * k.omega[i]));
      const Vec3<S> n_c = i_alpha + k.omega[i].cross(i_omega);
      force[i] += f_c;
      moment[i] += n_c + sc.cross(f_c);
    }
    const int var = model.bodyVariable(i);
    if (var >= 0) {
      const S tau = b.joint_type == JointType::kRevolute ? k.axis[i].dot(moment[i])
                                                         : k.axis[i].dot(force[i]);
      r[var] = tau + b.damping * qd[var];
    }
    if (b.parent >= 0) {
      force[b.parent] += force[i];
      moment[b.parent] += moment[i] + (k.origin[i] - k.origin[b.parent]).cross(force[i]);
    }
  }
}

template <class S>
void inverseDynamicsResidual(const Model& model, const VecX<S>& q, const VecX<S>& qd,
                             const VecX<S>& qdd, const VecX<S>& lambda, VecX<S>& r) {
  thread_local BodyKinematics<S> k;
  inverseDynamicsResidual(model, q, qd, qdd, lambda, r, k);
}

/// The dynamic-dynamic block of the mass matrix (nd x nd, into `mass`) from the bodies'
/// positions in `k` (any forwardKinematics pass at q).
void dynamicMassMatrix(const Model& model, const BodyKinematics<double>& k, Eigen::Ref<Matrix> mass);

/// The constraint Jacobian d phi / d q (strings x nq, into jac) from the bodies'
/// positions in `k` at q (see constraintJacobian(model, q)).
void constraintJacobian(const Model& model, const Vector& q, const BodyKinematics<double>& k, Matrix& jac);

/// Solves the KKT system for (q_dyn_ddot, lambda) at (x, u) into data.acc_mult,
/// leaving the factorized KKT matrix in data (defined in model.cpp).
void solveAccelerations(const Model& model, ModelData& data, const Vector& x, const Vector& u);

}  // namespace detail
}  // namespace marionette_morph
