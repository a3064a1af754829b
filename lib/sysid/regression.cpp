#include "sysid/regression.hpp"

#include <algorithm>
#include <cassert>
#include <cmath>

namespace scl::sysid::detail {

Regression::Regression(Eigen::Index q, Eigen::Index r, Form form)
    : q_(q),
      r_(r),
      form_(form),
      t11_(q, q),
      t12_(q, r),
      rinv_(q, q),
      theta_new_(r, q),
      colnorm_(q),
      rss_(r),
      ginv_diag_(q),
      theta_t_(Eigen::MatrixXd::Zero(r, q)),
      stddev_(Eigen::MatrixXd::Zero(r, q)) {
  if (form_ == Form::kSquareRoot) {
    T_.resize(q + r, q + r);
    v_.resize(q + r);
  } else {
    G_.resize(q, q);
    Y_.resize(q, r);
    s_.resize(r);
    gross_.resize(q);
  }
  reset();
}

void Regression::reset() {
  if (form_ == Form::kSquareRoot) {
    T_.setZero();
  } else {
    G_.setZero();
    Y_.setZero();
    s_.setZero();
    gross_.setZero();
  }
  theta_t_.setZero();
  stddev_.setZero();
  rcond_ = 0.0;
}

void Regression::scale(double factor) {
  if (form_ == Form::kSquareRoot) {
    T_ *= std::sqrt(factor);
  } else {
    G_ *= factor;
    Y_ *= factor;
    s_ *= factor;
    gross_ *= factor;
  }
}

void Regression::add(const Eigen::Ref<const Eigen::VectorXd>& row) {
  if (form_ == Form::kGram) {
    const auto phi = row.head(q_);
    const auto y = row.tail(r_);
    G_.noalias() += phi * phi.transpose();
    Y_.noalias() += phi * y.transpose();
    s_ += y.cwiseAbs2();
    gross_ += phi.cwiseAbs2();
    return;
  }
  // Rotate the new row into T, column by column (T stays upper triangular, diagonal >= 0).
  const Eigen::Index d = q_ + r_;
  v_ = row;
  for (Eigen::Index j = 0; j < d; ++j) {
    const double vj = v_(j);
    if (vj == 0.0) continue;
    const double tjj = T_(j, j);
    // std::hypot guards against overflow and underflow at several times the cost; the plain
    // formula is as accurate whenever both squares are comfortably representable.
    const double big = std::max(std::abs(tjj), std::abs(vj));
    const double h = big < 1e150 && big > 1e-150 ? std::sqrt(tjj * tjj + vj * vj) : std::hypot(tjj, vj);
    const double c = tjj / h;
    const double s = vj / h;
    T_(j, j) = h;
    for (Eigen::Index l = j + 1; l < d; ++l) {
      const double t = T_(j, l);
      T_(j, l) = c * t + s * v_(l);
      v_(l) = c * v_(l) - s * t;
    }
  }
}

void Regression::remove(const Eigen::Ref<const Eigen::VectorXd>& row) {
  assert(form_ == Form::kGram);
  const auto phi = row.head(q_);
  const auto y = row.tail(r_);
  G_.noalias() -= phi * phi.transpose();
  Y_.noalias() -= phi * y.transpose();
  s_ -= y.cwiseAbs2();
  gross_ += phi.cwiseAbs2();
}

void Regression::assign_from(const Regression& other) {
  assert(other.form_ == form_ && other.q_ == q_ && other.r_ == r_);
  if (form_ == Form::kSquareRoot) {
    T_ = other.T_;
  } else {
    G_ = other.G_;
    Y_ = other.Y_;
    s_ = other.s_;
    gross_ = other.gross_;
  }
}

bool Regression::factor_gram() {
  // Cholesky of G̃ = D⁻¹ G D⁻¹ (unit diagonal), D = sqrt(diag G); T11 = chol(G̃)ᵀ-upper · D.
  for (Eigen::Index j = 0; j < q_; ++j) {
    const double g = G_(j, j);
    if (!(g > 0.0) || !std::isfinite(g)) return false;
    colnorm_(j) = std::sqrt(g);
  }
  t11_.setZero();
  for (Eigen::Index j = 0; j < q_; ++j) {
    double d = 1.0 - t11_.col(j).head(j).squaredNorm();
    if (!(d > 0.0)) return false;
    t11_(j, j) = std::sqrt(d);
    for (Eigen::Index i = j + 1; i < q_; ++i) {
      const double g = G_(j, i) / (colnorm_(j) * colnorm_(i));
      t11_(j, i) = (g - t11_.col(j).head(j).dot(t11_.col(i).head(j))) / t11_(j, j);
    }
  }
  for (Eigen::Index j = 0; j < q_; ++j) t11_.col(j) *= colnorm_(j);
  return true;
}

bool Regression::invert_t11(double min_rcond) {
  rcond_ = 0.0;
  for (Eigen::Index j = 0; j < q_; ++j) {
    colnorm_(j) = t11_.col(j).head(j + 1).norm();
    if (!(colnorm_(j) > 0.0) || t11_(j, j) == 0.0 || !std::isfinite(colnorm_(j))) return false;
  }
  upper_triangular_inverse(t11_, rinv_);  // T11 · rinv = I
  // κ₁ of the column-equilibrated factor R̃ = T11 D⁻¹ (R̃⁻¹ = D · T11⁻¹); κ(G̃) = κ(R̃)².
  double norm_r = 0.0;
  double norm_rinv = 0.0;
  for (Eigen::Index j = 0; j < q_; ++j) {
    norm_r = std::max(norm_r, t11_.col(j).head(j + 1).cwiseAbs().sum() / colnorm_(j));
    norm_rinv = std::max(
        norm_rinv, (colnorm_.head(j + 1).cwiseProduct(rinv_.col(j).head(j + 1))).cwiseAbs().sum());
  }
  const double kappa = norm_r * norm_rinv;
  if (!std::isfinite(kappa)) return false;
  rcond_ = 1.0 / (kappa * kappa);
  return rcond_ >= min_rcond;
}

// solve() for the square-root form with q <= 2 and r <= 2 (the reference rows of one
// oscillator), on raw storage instead of Eigen's dynamic-size expressions, whose set-up dominated
// at this size. Every sum has at most two terms, and two terms sum to the same bits in either
// order, so the result is bitwise solve()'s general path (the same operations otherwise).
bool Regression::solve_small(double count, double min_rcond) {
  const Eigen::Index q = q_, r = r_, d = q_ + r_;
  const double* T = T_.data();  // (q + r) × (q + r), column-major
  const auto t = [T, d](Eigen::Index i, Eigen::Index j) { return T[i + j * d]; };
  double rinv[2][2] = {{0.0, 0.0}, {0.0, 0.0}};  // rinv[i][j] = T11⁻¹(i, j)
  double colnorm[2] = {0.0, 0.0}, rss[2] = {0.0, 0.0};
  for (Eigen::Index i = 0; i < r; ++i) {
    double s = 0.0;
    for (Eigen::Index l = q; l <= q + i; ++l) s += t(l, q + i) * t(l, q + i);
    rss[i] = s;
  }
  rcond_ = 0.0;
  for (Eigen::Index j = 0; j < q; ++j) {
    double s = 0.0;
    for (Eigen::Index i = 0; i <= j; ++i) s += t(i, j) * t(i, j);
    colnorm[j] = std::sqrt(s);
    if (!(colnorm[j] > 0.0) || t(j, j) == 0.0 || !std::isfinite(colnorm[j])) return false;
  }
  // upper_triangular_inverse at q <= 2.
  for (Eigen::Index i = q - 1; i >= 0; --i) {
    const double tii = t(i, i);
    rinv[i][i] = 1.0 / tii;
    for (Eigen::Index l = i + 1; l < q; ++l) {
      const double til = t(i, l);
      for (Eigen::Index j = l; j < q; ++j) rinv[i][j] += til * rinv[l][j];
    }
    for (Eigen::Index j = i + 1; j < q; ++j) rinv[i][j] = -rinv[i][j] / tii;
  }
  double norm_r = 0.0, norm_rinv = 0.0;
  for (Eigen::Index j = 0; j < q; ++j) {
    double sr = 0.0, si = 0.0;
    for (Eigen::Index i = 0; i <= j; ++i) {
      sr += std::abs(t(i, j));
      si += std::abs(colnorm[i] * rinv[i][j]);
    }
    norm_r = std::max(norm_r, sr / colnorm[j]);
    norm_rinv = std::max(norm_rinv, si);
  }
  const double kappa = norm_r * norm_rinv;
  if (!std::isfinite(kappa)) return false;
  rcond_ = 1.0 / (kappa * kappa);
  if (!(rcond_ >= min_rcond)) return false;
  double theta[2][2] = {{0.0, 0.0}, {0.0, 0.0}};  // theta[i][j] = Σ_k T12(k, i) T11⁻¹(j, k)
  bool finite = true;
  for (Eigen::Index i = 0; i < r; ++i) {
    for (Eigen::Index j = 0; j < q; ++j) {
      double s = 0.0;
      for (Eigen::Index k = 0; k < q; ++k) s += t(k, q + i) * rinv[j][k];
      theta[i][j] = s;
      finite = finite && std::isfinite(s);
    }
    finite = finite && std::isfinite(rss[i]);
  }
  if (!finite) return false;
  for (Eigen::Index i = 0; i < r; ++i)
    for (Eigen::Index j = 0; j < q; ++j) theta_t_(i, j) = theta[i][j];
  const double dof = std::max(1.0, count - static_cast<double>(q));
  for (Eigen::Index j = 0; j < q; ++j) {
    double g = 0.0;
    for (Eigen::Index k = 0; k < q; ++k) g += rinv[j][k] * rinv[j][k];
    for (Eigen::Index i = 0; i < r; ++i) stddev_(i, j) = std::sqrt(rss[i] / dof * g);
  }
  return true;
}

bool Regression::solve(double count, double min_rcond) {
  if (form_ == Form::kSquareRoot && q_ <= 2 && r_ <= 2) return solve_small(count, min_rcond);
  if (form_ == Form::kSquareRoot) {
    t11_ = T_.topLeftCorner(q_, q_);
    t12_ = T_.topRightCorner(q_, r_);
    for (Eigen::Index i = 0; i < r_; ++i) rss_(i) = T_.col(q_ + i).segment(q_, i + 1).squaredNorm();
  } else if (!factor_gram()) {
    rcond_ = 0.0;
    return false;
  }
  if (form_ == Form::kGram) {
    double rho = 1.0;
    for (Eigen::Index j = 0; j < q_; ++j) rho = std::min(rho, G_(j, j) / gross_(j));
    if (!invert_t11(0.0)) return false;
    rcond_ *= rho;
    if (!(rcond_ >= min_rcond)) return false;
  } else if (!invert_t11(min_rcond)) {
    return false;
  }
  if (form_ == Form::kGram) {
    t12_.noalias() = rinv_.transpose() * Y_;
    for (Eigen::Index i = 0; i < r_; ++i) {
      rss_(i) = std::max(0.0, s_(i) - t12_.col(i).squaredNorm());
    }
  }
  theta_new_.noalias() = t12_.transpose() * rinv_.transpose();
  if (!theta_new_.allFinite() || !rss_.allFinite()) return false;
  theta_t_ = theta_new_;
  for (Eigen::Index j = 0; j < q_; ++j) ginv_diag_(j) = rinv_.row(j).squaredNorm();
  const double dof = std::max(1.0, count - static_cast<double>(q_));
  for (Eigen::Index j = 0; j < q_; ++j) {
    for (Eigen::Index i = 0; i < r_; ++i) stddev_(i, j) = std::sqrt(rss_(i) / dof * ginv_diag_(j));
  }
  return true;
}

void upper_triangular_inverse(const Eigen::MatrixXd& T, Eigen::MatrixXd& Tinv) {
  // Row by row from the bottom: Tinv(i, j) = −(Σ_{l=i+1..j} T(i, l) Tinv(l, j)) / T(i, i), each
  // sum from 0 in increasing l (accumulated in place in Tinv(i, j), zero until then), the same
  // operations as column-by-column back substitution; a row's divisions are independent of each
  // other (no chain of dependent divisions down a column).
  const Eigen::Index q = T.rows();
  Tinv.setZero();
  for (Eigen::Index i = q - 1; i >= 0; --i) {
    const double tii = T(i, i);
    Tinv(i, i) = 1.0 / tii;
    for (Eigen::Index l = i + 1; l < q; ++l) {
      const double til = T(i, l);
      for (Eigen::Index j = l; j < q; ++j) Tinv(i, j) += til * Tinv(l, j);
    }
    for (Eigen::Index j = i + 1; j < q; ++j) Tinv(i, j) = -Tinv(i, j) / tii;
  }
}

}  // namespace scl::sysid::detail
