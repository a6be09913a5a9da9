// LU factorization with partial pivoting of a small dense matrix (a few to a
// few dozen rows), and solves, in plain column-oriented loops that the compiler
// vectorizes. At these sizes Eigen's blocked PartialPivLU and its triangular solves
// spend most of their time in panel and dispatch machinery (a 36 x 36 solve took
// ~9000 instructions for ~1300 multiply-adds); used for CVODES' Newton matrices and
// the dynamics' KKT systems, both factorized once and solved many times.
#pragma once

#include <cmath>
#include <utility>
#include <vector>

#include "marionette_morph/core/types.hpp"

namespace marionette_morph {

class SmallLu {
 public:
  /// Factorizes a (square) as P a = L U; false if a pivot is exactly zero.
  bool compute(const Eigen::Ref<const Matrix>& a) {
    const int n = static_cast<int>(a.rows());
    lu_ = a;
    pivot_.resize(n);
    double* m = lu_.data();
    for (int k = 0; k < n; ++k) {
      double* __restrict col_k = m + static_cast<size_t>(k) * n;
      int p = k;
      for (int i = k + 1; i < n; ++i)
        if (std::abs(col_k[i]) > std::abs(col_k[p])) p = i;
      pivot_[k] = p;
      if (col_k[p] == 0.0) return false;
      if (p != k)
        for (int j = 0; j < n; ++j) std::swap(m[static_cast<size_t>(j) * n + k], m[static_cast<size_t>(j) * n + p]);
      const double inv = 1.0 / col_k[k];
      for (int i = k + 1; i < n; ++i) col_k[i] *= inv;
      for (int j = k + 1; j < n; ++j) {  // trailing update, one column at a time
        double* __restrict col_j = m + static_cast<size_t>(j) * n;
        const double f = col_j[k];
        if (f != 0.0)
          for (int i = k + 1; i < n; ++i) col_j[i] -= f * col_k[i];
      }
    }
    return true;
  }

  /// b := a^-1 b.
  void solveInPlace(double* __restrict b) const {
    const int n = static_cast<int>(lu_.rows());
    const double* __restrict m = lu_.data();
    for (int k = 0; k < n; ++k)
      if (pivot_[k] != k) std::swap(b[k], b[pivot_[k]]);
    for (int j = 0; j < n; ++j) {  // L (unit diagonal)
      const double x = b[j];
      const double* __restrict col = m + static_cast<size_t>(j) * n;
      if (x != 0.0)
        for (int i = j + 1; i < n; ++i) b[i] -= col[i] * x;
    }
    for (int j = n - 1; j >= 0; --j) {  // U
      const double* __restrict col = m + static_cast<size_t>(j) * n;
      const double x = b[j] /= col[j];
      if (x != 0.0)
        for (int i = 0; i < j; ++i) b[i] -= col[i] * x;
    }
  }
  void solveInPlace(Eigen::Ref<Vector> b) const { solveInPlace(b.data()); }
  /// b := a^-1 b for a block of right-hand sides: column by column for small a,
  /// Eigen's blocked triangular solves (matrix-matrix kernels) from 16 rows on.
  void solveInPlace(Matrix& b) const {
    const int n = static_cast<int>(lu_.rows());
    if (n < 16) {
      for (int c = 0; c < b.cols(); ++c) solveInPlace(b.col(c).data());
      return;
    }
    for (int k = 0; k < n; ++k)
      if (pivot_[k] != k) b.row(k).swap(b.row(pivot_[k]));
    lu_.triangularView<Eigen::UnitLower>().solveInPlace(b);
    lu_.triangularView<Eigen::Upper>().solveInPlace(b);
  }

  /// The factors: L below the diagonal (unit diagonal implied), U on and above it.
  const Matrix& matrixLU() const { return lu_; }

 private:
  Matrix lu_;
  std::vector<int> pivot_;
};

}  // namespace marionette_morph
