#pragma once
// Test systems and data for the sysid tests: a random stable plant, a 3-mass-spring-damper
// discretised by ZOH, a reference oscillator, and simulated (noisy) trajectories, all drawn from
// explicitly seeded scl::Rng streams.
#include <Eigen/Dense>
#include <cmath>
#include <cstdint>

#include "common/rng.hpp"
#include "sysid/least_squares_identifier.hpp"

namespace scl::sysid::test {

struct System {
  Eigen::MatrixXd A, B, F;
};

/// Samples one per column, as batch_least_squares takes them.
struct Data {
  Eigen::MatrixXd X, U, X_next, R, R_next;
  Eigen::Index size() const { return X.cols(); }
  Data window(Eigen::Index begin, Eigen::Index end) const {
    const Eigen::Index len = end - begin;
    return {X.middleCols(begin, len), U.middleCols(begin, len), X_next.middleCols(begin, len),
            R.middleCols(begin, len), R_next.middleCols(begin, len)};
  }
};

inline Eigen::MatrixXd normal_matrix(Rng& rng, Eigen::Index rows, Eigen::Index cols) {
  Eigen::MatrixXd M(rows, cols);
  for (Eigen::Index j = 0; j < cols; ++j) {
    for (Eigen::Index i = 0; i < rows; ++i) M(i, j) = rng.normal();
  }
  return M;
}

/// r+ = F r: a rotation by ω·dt (the reference oscillator of SPEC §3, state [sin; cos]).
inline Eigen::MatrixXd oscillator(double omega_dt) {
  Eigen::MatrixXd F(2, 2);
  F << std::cos(omega_dt), std::sin(omega_dt), -std::sin(omega_dt), std::cos(omega_dt);
  return F;
}

/// Random plant with ‖A‖₂ = 0.95 (stable) and N(0, 1) entries in B, plus the oscillator.
inline System random_system(Rng& rng, Eigen::Index n, Eigen::Index m) {
  System s;
  const Eigen::MatrixXd M = normal_matrix(rng, n, n);
  s.A = 0.95 / Eigen::JacobiSVD<Eigen::MatrixXd>(M).singularValues()(0) * M;
  s.B = normal_matrix(rng, n, m);
  s.F = oscillator(0.3);
  return s;
}

/// e^M by scaling and squaring of a 30-term Taylor series; for the small ‖M‖ of a ZOH step.
inline Eigen::MatrixXd expm(const Eigen::MatrixXd& M) {
  int squarings = 0;
  double norm = M.cwiseAbs().rowwise().sum().maxCoeff();
  while (norm > 0.1) {
    norm /= 2.0;
    ++squarings;
  }
  const Eigen::MatrixXd S = M / std::pow(2.0, squarings);
  Eigen::MatrixXd E = Eigen::MatrixXd::Identity(M.rows(), M.cols());
  Eigen::MatrixXd term = E;
  for (int k = 1; k <= 30; ++k) {
    term = term * S / k;
    E += term;
  }
  for (int i = 0; i < squarings; ++i) E = E * E;
  return E;
}

/// Cascaded 3-mass-spring-damper (thesis App. B; mass 1 on the wall), one force per mass,
/// state [x1 x2 x3 v1 v2 v3], ZOH at dt. Stable parameters near thesis Table 1.
inline System three_msd(double dt) {
  const double mass[3] = {0.3, 0.8, 0.4};
  const double k[3] = {1.0, 3.0, 4.0};
  const double c[3] = {6.0, 1.0, 3.0};
  Eigen::MatrixXd K = Eigen::MatrixXd::Zero(3, 3);  // stiffness, damping: M a = −K x − C v + f
  Eigen::MatrixXd C = Eigen::MatrixXd::Zero(3, 3);
  for (int i = 0; i < 3; ++i) {
    K(i, i) += k[i];
    C(i, i) += c[i];
    if (i > 0) {
      K(i - 1, i - 1) += k[i];
      C(i - 1, i - 1) += c[i];
      K(i, i - 1) -= k[i];
      K(i - 1, i) -= k[i];
      C(i, i - 1) -= c[i];
      C(i - 1, i) -= c[i];
    }
  }
  Eigen::MatrixXd Minv = Eigen::MatrixXd::Zero(3, 3);
  for (int i = 0; i < 3; ++i) Minv(i, i) = 1.0 / mass[i];
  Eigen::MatrixXd Z = Eigen::MatrixXd::Zero(9, 9);  // [[Ac, Bc], [0, 0]] · dt
  Z.block(0, 3, 3, 3).setIdentity();
  Z.block(3, 0, 3, 3) = -Minv * K;
  Z.block(3, 3, 3, 3) = -Minv * C;
  Z.block(3, 6, 3, 3) = Minv;
  const Eigen::MatrixXd E = expm(Z * dt);
  System s;
  s.A = E.topLeftCorner(6, 6);
  s.B = E.block(0, 6, 6, 3);
  s.F = oscillator(1.0 * dt);
  return s;
}

struct SimOptions {
  double input_std{1.0};
  double process_noise{0.0};    ///< std of the additive N(0, σ²) noise on x+
  double reference_noise{0.0};  ///< std of the additive noise on r+
  double initial_std{0.2};
};

inline Data simulate(const System& s, Eigen::Index N, Rng& rng, const SimOptions& o) {
  const Eigen::Index n = s.A.rows(), m = s.B.cols(), p = s.F.rows();
  Data d{Eigen::MatrixXd(n, N), Eigen::MatrixXd(m, N), Eigen::MatrixXd(n, N), Eigen::MatrixXd(p, N),
         Eigen::MatrixXd(p, N)};
  Eigen::VectorXd x = o.initial_std * normal_matrix(rng, n, 1);
  Eigen::VectorXd r(p);
  for (Eigen::Index i = 0; i < p; i += 2) {
    r(i) = 0.1;
    if (i + 1 < p) r(i + 1) = 0.05;
  }
  for (Eigen::Index k = 0; k < N; ++k) {
    const Eigen::VectorXd u = o.input_std * normal_matrix(rng, m, 1);
    const Eigen::VectorXd x_next = s.A * x + s.B * u + o.process_noise * normal_matrix(rng, n, 1);
    const Eigen::VectorXd r_next = s.F * r + o.reference_noise * normal_matrix(rng, p, 1);
    d.X.col(k) = x;
    d.U.col(k) = u;
    d.X_next.col(k) = x_next;
    d.R.col(k) = r;
    d.R_next.col(k) = r_next;
    x = x_next;
    r = r_next;
  }
  return d;
}

/// Feeds samples [begin, end) to the identifier.
inline void feed(LeastSquaresIdentifier& id, const Data& d, Eigen::Index begin, Eigen::Index end) {
  for (Eigen::Index k = begin; k < end; ++k) {
    id.observe(d.X.col(k), d.U.col(k), d.X_next.col(k), d.R.col(k), d.R_next.col(k));
  }
}

inline double rel_diff(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  const double scale = b.norm();
  return scale > 0.0 ? (a - b).norm() / scale : (a - b).norm();
}

}  // namespace scl::sysid::test
