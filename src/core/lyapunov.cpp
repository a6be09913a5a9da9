#include "marionette_morph/core/lyapunov.hpp"

#include <Eigen/LU>
#include <cmath>

namespace marionette_morph {

namespace {

/// Solves a' z + z b = f for z (di x dj, di, dj in {1, 2}) in place, through its
/// Kronecker form: (I ⊗ a' + b' ⊗ I) vec z = vec f. False if singular to round-off.
bool solveSmallSylvester(const Eigen::Ref<const Matrix>& a, const Eigen::Ref<const Matrix>& b,
                         Eigen::Ref<Matrix> z) {
  const int di = static_cast<int>(a.rows()), dj = static_cast<int>(b.rows()), d = di * dj;
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 4, 4> k =
      Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 4, 4>::Zero(d, d);
  for (int s = 0; s < dj; ++s)
    for (int r = 0; r < di; ++r)
      for (int s2 = 0; s2 < dj; ++s2)
        for (int r2 = 0; r2 < di; ++r2)
          k(r + di * s, r2 + di * s2) = (s == s2 ? a(r2, r) : 0.0) + (r == r2 ? b(s2, s) : 0.0);
  Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 4, 1> f(d);
  for (int s = 0; s < dj; ++s)
    for (int r = 0; r < di; ++r) f[r + di * s] = z(r, s);
  const double scale = a.cwiseAbs().maxCoeff() + b.cwiseAbs().maxCoeff();
  if (d == 1) {
    if (!(std::abs(k(0, 0)) > 1e-14 * scale)) return false;
    z(0, 0) = f[0] / k(0, 0);
    return true;
  }
  Eigen::FullPivLU<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 4, 4>> lu(k);
  if (!lu.isInvertible()) return false;
  const Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 4, 1> x = lu.solve(f);
  for (int s = 0; s < dj; ++s)
    for (int r = 0; r < di; ++r) z(r, s) = x[r + di * s];
  return true;
}

}  // namespace

bool LyapunovNewtonSolver::factor(const Matrix& acl) {
  if (!acl.allFinite()) return false;
  schur_.compute(acl);
  if (schur_.info() != Eigen::Success) return false;
  u_ = schur_.matrixU();
  t_ = schur_.matrixT();
  const int n = static_cast<int>(acl.rows());
  blocks_.clear();
  for (int i = 0; i < n;) {
    blocks_.push_back(i);
    i += (i + 1 < n && t_(i + 1, i) != 0.0) ? 2 : 1;
  }
  blocks_.push_back(n);
  return true;
}

bool LyapunovNewtonSolver::solveLyapunov(double gamma, Matrix& c) {
  // With Xg = U Tg U', Tg = I/2 + gamma T: Tg' Y + Y Tg = U' C U, X = U Y U'.
  tg_.noalias() = gamma * t_;
  tg_.diagonal().array() += 0.5;
  rhs_.noalias() = u_.transpose() * c;
  work_.noalias() = rhs_ * u_;
  const int blocks = static_cast<int>(blocks_.size()) - 1;
  // Column block J of Y: Tg' Y_J + Y_J Tg_JJ = F_J - Y_<J Tg_<J,J, with Tg'
  // quasi-lower-triangular: row block I from Tg_II' Y_IJ + Y_IJ Tg_JJ = R_IJ - Tg_<I,I' Y_<I,J.
  for (int jb = 0; jb < blocks; ++jb) {
    const int sj = blocks_[jb], dj = blocks_[jb + 1] - sj;
    if (sj > 0) work_.middleCols(sj, dj).noalias() -= work_.leftCols(sj) * tg_.block(0, sj, sj, dj);
    for (int ib = 0; ib < blocks; ++ib) {
      const int si = blocks_[ib], di = blocks_[ib + 1] - si;
      auto z = work_.block(si, sj, di, dj);
      if (si > 0) z.noalias() -= tg_.block(0, si, si, di).transpose() * work_.block(0, sj, si, dj);
      if (!solveSmallSylvester(tg_.block(si, si, di, di), tg_.block(sj, sj, dj, dj), z)) return false;
    }
  }
  rhs_.noalias() = u_ * work_;
  c.noalias() = rhs_ * u_.transpose();
  c = 0.5 * (c + c.transpose()).eval();
  return c.allFinite();
}

bool LyapunovNewtonSolver::solveShiftedTranspose(double gamma, Vector& c) {
  // (I + gamma U T' U') x = c: z = U' c, (I + gamma T') w = z (quasi-lower-triangular), x = U w.
  z_.noalias() = u_.transpose() * c;
  const int blocks = static_cast<int>(blocks_.size()) - 1;
  for (int ib = 0; ib < blocks; ++ib) {
    const int si = blocks_[ib], di = blocks_[ib + 1] - si;
    auto zi = z_.segment(si, di);
    if (si > 0) zi.noalias() -= gamma * (t_.block(0, si, si, di).transpose() * z_.head(si));
    if (di == 1) {
      const double m = 1.0 + gamma * t_(si, si);
      if (!(std::abs(m) > 1e-14 * (1.0 + std::abs(gamma * t_(si, si))))) return false;
      zi[0] /= m;
    } else {
      Eigen::Matrix2d m = gamma * t_.block<2, 2>(si, si).transpose();
      m.diagonal().array() += 1.0;
      const double det = m.determinant();
      if (!(std::abs(det) > 1e-28 * m.cwiseAbs().maxCoeff() * m.cwiseAbs().maxCoeff())) return false;
      const Eigen::Vector2d w = m.inverse() * Eigen::Vector2d(zi[0], zi[1]);
      zi[0] = w[0];
      zi[1] = w[1];
    }
  }
  c.noalias() = u_ * z_;
  return c.allFinite();
}

}  // namespace marionette_morph
