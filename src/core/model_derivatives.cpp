// First and second derivatives of the marionette dynamics.
//
// f's only nonlinear rows are the dynamic accelerations y = (q_dyn_ddot, lambda),
// defined implicitly by r(y, z) = 0 with z = (q, qdot, u) and r linear in y:
//   dy/dz = -K^-1 dr/dz,   K = dr/dy (the KKT matrix).
#include "marionette_morph/core/model.hpp"

#include <unsupported/Eigen/AutoDiff>

#include "residual.hpp"

namespace marionette_morph {

namespace {
/// dr/dq into the first nq columns of data.residual_jacobian, `Chunk` directions per
/// dual-number pass (4 for small models, 8 otherwise: no idle derivative lanes).
template <int Chunk>
void residualConfigurationJacobian(const Model& model, ModelData& data, const Vector& q, const Vector& qd,
                                   const Vector& qdd, const Vector& lambda) {
  using Dual = Eigen::AutoDiffScalar<Eigen::Matrix<double, Chunk, 1>>;
  using DualVector = Eigen::Matrix<Dual, Eigen::Dynamic, 1>;
  auto constant = [](const Vector& v) {
    DualVector d(v.size());
    for (int i = 0; i < v.size(); ++i) d[i] = Dual(v[i], Eigen::Matrix<double, Chunk, 1>::Zero());
    return d;
  };
  const int nq = static_cast<int>(q.size()), ny = static_cast<int>(data.residual_jacobian.rows());
  DualVector q_ad = constant(q);
  const DualVector qd_ad = constant(qd), qdd_ad = constant(qdd), lambda_ad = constant(lambda);
  DualVector r;
  for (int first = 0; first < nq; first += Chunk) {
    const int count = std::min(Chunk, nq - first);
    for (int c = 0; c < count; ++c) q_ad[first + c].derivatives()[c] = 1.0;
    detail::inverseDynamicsResidual<Dual>(model, q_ad, qd_ad, qdd_ad, lambda_ad, r);
    for (int row = 0; row < ny; ++row)
      data.residual_jacobian.block(row, first, 1, count) = r[row].derivatives().head(count).transpose();
    for (int c = 0; c < count; ++c) q_ad[first + c].derivatives()[c] = 0.0;
  }
}
}  // namespace

// dr/dz column blocks:
//  - q: forward-mode dual numbers, kChunk directions per pass (r is transcendental in q);
//  - qdot: central differences with unit steps, exact because r is a quadratic
//    polynomial in qdot (velocity-product and damping terms);
//  - u: one-sided differences, exact because r is affine in u.
void computeDynamicsDerivatives(const Model& model, ModelData& data, const Vector& x, const Vector& u) {
  const int nq = model.numConfiguration(), nd = model.numDynamic();
  const int nx = model.numState(), nu = model.numInput();
  computeDynamics(model, data, x, u);  // also factorizes K and solves y
  const Vector q = x.head(nq), lambda = data.multipliers;
  Vector qd = x.tail(nq), qdd(nq);
  qdd << data.acc_mult.head(nd), u;
  // q directions.
  if (nq <= 4) residualConfigurationJacobian<4>(model, data, q, qd, qdd, lambda);
  else residualConfigurationJacobian<8>(model, data, q, qd, qdd, lambda);
  Vector r_plus, r_minus;
  for (int j = 0; j < nq; ++j) {
    const double saved = qd[j];
    qd[j] = saved + 1.0;
    detail::inverseDynamicsResidual<double>(model, q, qd, qdd, lambda, r_plus);
    qd[j] = saved - 1.0;
    detail::inverseDynamicsResidual<double>(model, q, qd, qdd, lambda, r_minus);
    qd[j] = saved;
    data.residual_jacobian.col(nq + j) = 0.5 * (r_plus - r_minus);
  }
  detail::inverseDynamicsResidual<double>(model, q, qd, qdd, lambda, r_minus);
  for (int j = 0; j < nu; ++j) {
    qdd[nd + j] += 1.0;
    detail::inverseDynamicsResidual<double>(model, q, qd, qdd, lambda, r_plus);
    qdd[nd + j] -= 1.0;
    data.residual_jacobian.col(nx + j) = r_plus - r_minus;
  }
  const Matrix dy_dz = -data.kkt_lu.solve(data.residual_jacobian);
  data.A.setZero();
  data.B.setZero();
  data.A.topRightCorner(nq, nq).setIdentity();
  data.A.block(nq, 0, nd, nx) = dy_dz.topLeftCorner(nd, nx);
  data.B.block(nq, 0, nd, nu) = dy_dz.block(0, nx, nd, nu);
  data.B.bottomRows(nu).setIdentity();
}

void computeDynamicsSecondDerivatives(const Model& model, ModelData& data, const Vector& x,
                                      const Vector& u, const Vector& costate) {
  const int nq = model.numConfiguration(), nd = model.numDynamic();
  const int nx = model.numState();
  // Gradient of costate' f: only the q_dyn_ddot rows of f are nonlinear. Its
  // derivatives by forward differences of the exact (dual-number) first derivatives:
  // the step sqrt(eps) balances truncation and round-off to ~1e-8 relative.
  const Vector p_acc = costate.segment(nq, nd);
  computeDynamicsDerivatives(model, data, x, u);
  const Vector gx = data.A.middleRows(nq, nd).transpose() * p_acc;
  const Vector gu = data.B.middleRows(nq, nd).transpose() * p_acc;
  const Matrix a_at_x = data.A, b_at_x = data.B;  // restored below: data stays at (x, u)
  Vector xp = x;
  for (int j = 0; j < nx; ++j) {
    const double h = 1.5e-8 * (1.0 + std::abs(x[j]));
    xp[j] = x[j] + h;
    computeDynamicsDerivatives(model, data, xp, u);
    data.hess_xx.col(j) = (data.A.middleRows(nq, nd).transpose() * p_acc - gx) / h;
    data.hess_xu.row(j) = ((data.B.middleRows(nq, nd).transpose() * p_acc - gu) / h).transpose();
    xp[j] = x[j];
  }
  data.hess_xx = 0.5 * (data.hess_xx + data.hess_xx.transpose()).eval();
  data.hess_uu.setZero();  // f is affine in u
  computeDynamics(model, data, x, u);  // leave data consistent with (x, u)
  data.A = a_at_x;
  data.B = b_at_x;
}

}  // namespace marionette_morph
