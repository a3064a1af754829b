#pragma once
// Seeded random open-loop-unstable LTI plants for the learning tests (issues 16 and 19).
#include <Eigen/Dense>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <string>

#include "common/rng.hpp"
#include "experiment/spec.hpp"

namespace scl_test {

// The generator: n in n_min..n_max states (default 3..6), m in 1..min(3, n) inputs, A with
// normal entries shifted so that its rightmost eigenvalue has real part uniform in
// [rightmost_min, rightmost_max] /s (default [0.1, 1]: unstable), B normal. A plant whose
// controllability matrix is numerically rank deficient is drawn again; nothing else is filtered.
struct Generated {
  Eigen::MatrixXd A, B;
  double rightmost{0.0};
};

struct GeneratorRange {
  int n_min{3}, n_max{6};
  double rightmost_min{0.1}, rightmost_max{1.0};
};

inline Generated generate(scl::Rng& rng, const GeneratorRange& range = {}) {
  for (;;) {
    const int n = range.n_min + static_cast<int>(rng.uniform(0.0, range.n_max - range.n_min + 1.0));
    const int m = std::min(n, 1 + static_cast<int>(rng.uniform(0.0, 3.0)));
    Generated g{Eigen::MatrixXd(n, n), Eigen::MatrixXd(n, m)};
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) g.A(i, j) = rng.normal();
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < m; ++j) g.B(i, j) = rng.normal();
    const double re = g.A.eigenvalues().real().maxCoeff();
    g.rightmost = rng.uniform(range.rightmost_min, range.rightmost_max);
    g.A -= (re - g.rightmost) * Eigen::MatrixXd::Identity(n, n);
    Eigen::MatrixXd C(n, n * m);
    Eigen::MatrixXd AkB = g.B;
    for (int k = 0; k < n; ++k, AkB = g.A * AkB) C.middleCols(k * m, m) = AkB;
    const Eigen::JacobiSVD<Eigen::MatrixXd> svd(C);
    const auto& s = svd.singularValues();
    if (s(s.size() - 1) > 1e-6 * s(0)) return g;
  }
}

/// A stage on plant g (continuous, its default state and input names x0…, u0…): every state an
/// error of `weight` against no reference, every input the agent's, input weight 1; dt, duration,
/// the learner and the rest are the caller's.
inline scl::experiment::StageSpec generated_stage(const Generated& g, const std::string& name,
                                                  double weight) {
  scl::experiment::StageSpec s;
  s.name = name;
  scl::plant::LtiParams lti;
  lti.A = g.A;
  lti.B = g.B;
  s.plant = lti;
  for (Eigen::Index i = 0; i < g.A.rows(); ++i)
    s.task.errors.push_back({"x" + std::to_string(i), "", weight});
  for (Eigen::Index j = 0; j < g.B.cols(); ++j)
    s.task.agent_inputs.push_back("u" + std::to_string(j));
  s.task.input_weight = {1.0};
  return s;
}

}  // namespace scl_test
