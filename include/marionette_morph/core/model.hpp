// The mechanical model of a marionette: a tree of rigid bodies with one-degree-of-
// freedom joints (the dynamic configuration variables), massless kinematic variables
// (string control-point coordinates and string lengths, driven by their second
// derivatives, the inputs), and one holonomic distance constraint per string.
//
// Units: SI (m, kg, s, rad, N). World frame: fixed, gravity given by the model.
//
// State layout: x = (q, qdot), q = (q_dyn, q_kin): the dynamic variables in body
// order, then the kinematic ones. Input u = q_kin_ddot.
//
// Equations (mixed dynamic-kinematic, see doc/method.md):
//   M(q_dyn) q_dyn_ddot + h(q_dyn, q_dyn_dot) + b q_dyn_dot - J_dyn' lambda = 0
//   phi_ddot(q, qdot, q_dyn_ddot, u) + 2 beta phi_dot + beta^2 phi = 0
// with phi_s = |hook_s - anchor_s| - length_s for each string s. A string's tension
// (pulling, N) is -lambda_s; a negative tension means the string would have to push.
//
// Style: the Model is immutable once built; all scratch memory lives in ModelData;
// algorithms are free functions f(model, data, ...).
#pragma once

#include <array>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "marionette_morph/core/small_lu.hpp"
#include "marionette_morph/core/types.hpp"

namespace marionette_morph {

enum class JointType { kRevolute, kPrismatic, kFixed };

/// One rigid body and the joint that attaches it to its parent.
struct BodyDescription {
  std::string name;
  std::string variable;    ///< configuration variable of the joint ("" for fixed)
  int parent = -1;         ///< index of the parent body, -1 for the world; < own index
  JointType joint_type = JointType::kRevolute;
  Vector3 joint_origin = Vector3::Zero();       ///< joint position in the parent frame (m)
  Matrix3 joint_rotation = Matrix3::Identity();  ///< joint frame orientation in the parent frame
  Vector3 joint_axis = Vector3::UnitZ();        ///< unit axis in the joint frame
  double damping = 0.0;    ///< viscous joint damping (N m s/rad or N s/m)
  double mass = 0.0;       ///< kg
  Vector3 com = Vector3::Zero();          ///< centre of mass in the body frame (m)
  Matrix3 inertia = Matrix3::Zero();      ///< rotational inertia about the com, body frame
};

/// A string: a distance constraint between a hook on a body and a control point whose
/// world coordinates are kinematic variables or constants.
struct StringDescription {
  std::string name;
  std::string body;                   ///< body carrying the hook
  Vector3 hook_offset = Vector3::Zero();  ///< hook position in that body's frame (m)
  std::array<std::string, 3> anchor_variables;  ///< kinematic variable per world axis, "" = constant
  Vector3 anchor_constants = Vector3::Zero();   ///< value of the constant axes (m)
  std::string length_variable;        ///< kinematic variable of the string length
  /// The least tension the string may carry (N) when the morph keeps strings taut: a
  /// real string goes slack at zero, and a margin keeps it from flapping.
  double min_tension = 0.1;
};

/// The rig's reach on one kinematic variable (a control-point coordinate or a string
/// length, m): lower <= value <= upper; an infinite bound is none.
struct RigLimit {
  std::string variable;
  double lower = -std::numeric_limits<double>::infinity();
  double upper = std::numeric_limits<double>::infinity();
};

struct ModelDescription {
  std::string name;
  Vector3 gravity = Vector3(0, 0, -9.81);  ///< m/s^2, world frame
  std::vector<BodyDescription> bodies;
  std::vector<std::string> kinematic_variables;
  std::vector<StringDescription> strings;
  /// Optional limits of the rig (kept by the optimizer as constraints).
  std::vector<RigLimit> rig_limits;
  /// Baumgarte rate beta (1/s) of the constraint stabilization; it only acts off the
  /// constraint manifold.
  double baumgarte_rate = 10.0;
  /// A configuration on the constraint manifold at which the model hangs at rest
  /// (an equilibrium with zero inputs). Empty: not known.
  Vector rest_configuration;
};

/// Immutable model built (and validated) from a description.
class Model {
 public:
  explicit Model(ModelDescription description);

  const ModelDescription& description() const { return description_; }
  const std::string& name() const { return description_.name; }

  int numDynamic() const { return num_dynamic_; }
  int numKinematic() const { return static_cast<int>(description_.kinematic_variables.size()); }
  int numConfiguration() const { return numDynamic() + numKinematic(); }
  int numState() const { return 2 * numConfiguration(); }
  int numInput() const { return numKinematic(); }
  int numStrings() const { return static_cast<int>(description_.strings.size()); }
  int numBodies() const { return static_cast<int>(description_.bodies.size()); }

  /// Names of the configuration variables in state order.
  const std::vector<std::string>& configurationNames() const { return configuration_names_; }
  /// Input names: "<kinematic variable>_ddot".
  const std::vector<std::string>& inputNames() const { return input_names_; }
  const std::vector<std::string>& stringNames() const { return string_names_; }
  /// Index of a configuration variable by name, -1 if there is none.
  int configurationIndex(const std::string& name) const;
  /// Index of a body by name, -1 if there is none.
  int bodyIndex(const std::string& name) const;

  // Resolved topology, used by the algorithms.
  int bodyVariable(int body) const { return body_variable_[body]; }     ///< -1 if fixed
  int stringBody(int s) const { return string_body_[s]; }
  /// Configuration index of each anchor axis (-1 = constant) and of the length.
  const std::array<int, 3>& stringAnchorIndex(int s) const { return string_anchor_index_[s]; }
  int stringLengthIndex(int s) const { return string_length_index_[s]; }

  /// Rest state (configuration, zero velocities); throws if the model has none.
  Vector restState() const;

 private:
  ModelDescription description_;
  int num_dynamic_ = 0;
  std::vector<std::string> configuration_names_, input_names_, string_names_;
  std::vector<int> body_variable_, string_body_, string_length_index_;
  std::vector<std::array<int, 3>> string_anchor_index_;
};

/// Scratch memory and results of the model algorithms, sized for one model.
struct ModelData {
  explicit ModelData(const Model& model);

  Vector xdot;            ///< f(x, u)
  Vector multipliers;     ///< lambda, one per string (N)
  Vector tension;         ///< -lambda (N, pulling positive)
  Matrix A, B;            ///< f_x (nx x nx), f_u (nx x nu)
  /// d tension / d(x, u) (strings x (nx + nu)), with A and B: the multiplier rows of the
  /// same implicit differentiation (tension = -lambda).
  Matrix tension_jacobian;
  Matrix hess_xx, hess_xu, hess_uu;  ///< Hessians of costate' f (second derivatives)

  // Workspace (not results).
  Matrix kkt;                         ///< [M, -J_dyn'; J_dyn, 0]
  SmallLu kkt_lu;
  Vector acc_mult;                    ///< (q_dyn_ddot, lambda)
  Matrix constraint_jacobian;         ///< d phi / d q at the last x (strings x nq)
  Matrix residual_jacobian;           ///< dr/d(q, qdot, u)
};

/// xdot = f(x, u); also the string multipliers and tensions. Throws MorphError if
/// the constraint Jacobian is singular at x (e.g. a straight arm under its string).
void computeDynamics(const Model& model, ModelData& data, const Vector& x, const Vector& u);

/// f, its Jacobians A = f_x and B = f_u (exact: the inverse-dynamics residual's
/// derivatives, by forward-mode automatic differentiation in the dynamic variables and
/// in closed form in the kinematic ones, then implicit differentiation).
void computeDynamicsDerivatives(const Model& model, ModelData& data, const Vector& x,
                                const Vector& u);

/// The Hessians of the scalar costate' f(x, u) with respect to (x, u), for the Newton
/// model (hess_xx, hess_xu, hess_uu). Forward differences (step sqrt(eps) relative) of
/// the exact gradient costate' [A B] in the state's directions (hess_xx symmetrized),
/// each gradient through one transposed KKT solve, -(dr/dz)' K^-T (costate_acc, 0); f
/// is affine in u, so hess_uu is zero. With `tension_weights` c (one per string), the
/// Hessians are those of costate' f + c' tension(x, u) (the tension rows of the same
/// solve: a cost on tensions' curvature). Leaves data at (x, u), A and B included.
void computeDynamicsSecondDerivatives(const Model& model, ModelData& data, const Vector& x,
                                      const Vector& u, const Vector& costate,
                                      const Vector* tension_weights = nullptr);

/// phi(q): one residual per string (m); zero on the constraint manifold.
Vector constraintResidual(const Model& model, const Vector& q);
/// phi_dot(q, qdot) (m/s).
Vector constraintVelocityResidual(const Model& model, const Vector& q, const Vector& qdot);
/// d phi / d q (nstrings x nq).
Matrix constraintJacobian(const Model& model, const Vector& q);

/// Moves the dynamic variables of x onto the constraint manifold (phi = 0, phi_dot =
/// 0) by minimum-norm Gauss-Newton corrections; kinematic variables are kept.
/// Returns false if it did not converge below `tolerance` (m).
bool projectOntoConstraints(const Model& model, Vector& x, double tolerance = 1e-13,
                            int max_iterations = 10);

/// World positions used for drawing: per body its joint origin (m), then per string
/// its hook and its anchor. Layout: [bodies..., hook_0, anchor_0, hook_1, ...].
std::vector<Vector3> drawingPoints(const Model& model, const Vector& q);

/// World rotation and joint-origin position of every body at configuration q.
void bodyPoses(const Model& model, const Vector& q, std::vector<Matrix3>& rotations, std::vector<Vector3>& origins);

/// Sets every string's anchor variables to its hook's coordinates and its length to
/// the hook-anchor distance, at the dynamic configuration in q (in place).
void placeStringsAboveHooks(const Model& model, Vector& q);
/// Finite-difference Jacobians of f (central differences), the test oracle.
void finiteDifferenceDerivatives(const Model& model, const Vector& x, const Vector& u,
                                 Matrix& A, Matrix& B, double step = 1e-6);

}  // namespace marionette_morph
