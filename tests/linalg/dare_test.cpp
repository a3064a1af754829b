// scl::linalg::solve_dare against reference solutions (SPEC §4): the published case, the DAREX
// benchmark collection as scipy's test suite uses it, and random stabilisable cases. The
// references in tests/data/dare/*.txt are written by scripts/make-dare-reference (scipy's
// solve_discrete_are, plus a 50-digit Newton refinement "Xref" that measures how accurate scipy's
// X is); the file format is described in that script's header.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <map>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "linalg/dare.hpp"
#include "linalg/eig.hpp"

using scl::linalg::DareOptions;
using scl::linalg::DareResult;
using scl::linalg::DareStatus;
using scl::linalg::solve_dare;

namespace {

// Relative Frobenius error required against a trustworthy reference X (SPEC §4 / brief).
constexpr double kSolutionTol = 1e-8;
// Gains are compared with the same relative tolerance, unless the exact K is zero (darex12,
// darex15), where scipy's K is rounding noise: the absolute rounding error of
// K = (R+BᵀXB)⁻¹BᵀXA scales with ‖(R+BᵀXB)⁻¹‖‖B‖‖X‖‖A‖ ≤ ‖R⁻¹‖‖B‖‖X‖‖A‖ ("rounding scale"); a
// K_ref below kZeroGain times that scale is treated as zero and compared absolutely.
constexpr double kGainTol = 1e-8;
constexpr double kZeroGain = 1e-12;
// For "compare residual" cases our residual may exceed scipy's by this factor (both are rounding
// level; the factor absorbs the different algorithms) or be below kResidualFloor.
constexpr double kResidualFactor = 100.0;
constexpr double kResidualFloor = 1e-12;
// darex14 has condition ~ 1/ε = 1e8: a backward-stable solver may be off by ~1e8 · eps ≈ 1e-8.
constexpr double kIllConditionedTol = 1e-8;
// The published case is printed with 5 decimals: agree to half a unit of the last printed digit.
constexpr double kPrintedHalfUnit = 0.5e-5;

struct ReferenceCase {
  std::string name;
  std::string compare;  // "solution" or "residual"
  double scipy_residual{-1.0};
  double reference_error{-1.0};
  std::map<std::string, Eigen::MatrixXd> m;  // A B Q R X K [Xref]
  bool has(const std::string& key) const { return m.count(key) != 0; }
};

std::string data_dir() { return std::string(SCL_SOURCE_DIR) + "/tests/data/dare/"; }

// Parses the whitespace-separated records of a reference file ('#' starts a comment line).
ReferenceCase load_case(const std::string& file) {
  std::ifstream in(data_dir() + file);
  if (!in) throw std::runtime_error("cannot open " + data_dir() + file);
  ReferenceCase c;
  std::string line;
  std::stringstream body;
  while (std::getline(in, line)) {
    if (!line.empty() && line[0] == '#') continue;
    body << line << '\n';
  }
  std::string key;
  bool ended = false;
  while (body >> key) {
    if (key == "end") {
      ended = true;
      break;
    } else if (key == "name") {
      body >> c.name;
    } else if (key == "compare") {
      body >> c.compare;
    } else if (key == "scipy_residual") {
      body >> c.scipy_residual;
    } else if (key == "reference_error") {
      body >> c.reference_error;
    } else {
      Eigen::Index rows = -1, cols = -1;
      body >> rows >> cols;
      if (!body || rows < 0 || cols < 0) throw std::runtime_error(file + ": bad header of " + key);
      Eigen::MatrixXd M(rows, cols);
      for (Eigen::Index i = 0; i < rows; ++i)
        for (Eigen::Index j = 0; j < cols; ++j) body >> M(i, j);
      if (!body) throw std::runtime_error(file + ": truncated matrix " + key);
      c.m[key] = M;
    }
    if (!body) throw std::runtime_error(file + ": bad record " + key);
  }
  if (!ended) throw std::runtime_error(file + ": missing 'end'");
  for (const char* k : {"A", "B", "Q", "R", "X", "K"})
    if (!c.has(k)) throw std::runtime_error(file + ": missing matrix " + k);
  if (c.compare != "solution" && c.compare != "residual")
    throw std::runtime_error(file + ": compare must be solution or residual");
  return c;
}

double rel_err(const Eigen::MatrixXd& X, const Eigen::MatrixXd& ref) {
  return (X - ref).norm() / ref.norm();
}

const char* status_name(DareStatus s) {
  switch (s) {
    case DareStatus::kOk: return "kOk";
    case DareStatus::kNotConverged: return "kNotConverged";
    case DareStatus::kNotStabilising: return "kNotStabilising";
    case DareStatus::kBadInput: return "kBadInput";
  }
  return "?";
}

// Every reference file the generator writes. Listed explicitly so a missing file fails the test.
const std::vector<std::string> kCases = {
    "spec_case", "darex01", "darex02", "darex05",  "darex06",  "darex07",  "darex08",
    "darex09",   "darex10", "darex11", "darex12",  "darex13",  "darex14",  "darex15",
    "random01",  "random02", "random03"};

}  // namespace

TEST_CASE("solve_dare matches the scipy reference solutions", "[dare]") {
  double max_solution_err = 0.0;
  for (const auto& file : kCases) {
    const ReferenceCase c = load_case(file + ".txt");
    INFO("case " << c.name << " (compare " << c.compare << ", scipy residual " << c.scipy_residual
                 << ", scipy forward error " << c.reference_error << ")");
    REQUIRE(c.name == file);
    const auto& A = c.m.at("A");
    const auto& B = c.m.at("B");
    const auto& Q = c.m.at("Q");
    const auto& R = c.m.at("R");
    const DareResult r = solve_dare(A, B, Q, R);
    INFO("status " << status_name(r.status) << " '" << r.message << "', " << r.iterations
                   << " iterations, residual " << r.residual << ", rho " << r.closed_loop_radius);
    CHECK(r.status == DareStatus::kOk);
    CHECK(r.ok());
    CHECK(r.message.empty());
    REQUIRE(r.X.rows() == A.rows());
    REQUIRE(r.X.cols() == A.rows());
    REQUIRE(r.K.rows() == B.cols());
    REQUIRE(r.K.cols() == A.rows());
    CHECK(r.X.allFinite());
    CHECK((r.X - r.X.transpose()).norm() <= 1e-14 * r.X.norm());

    // The reported diagnostics are what they claim to be.
    CHECK(r.residual == Approx(scl::linalg::dare_residual(A, B, Q, R, r.X)).epsilon(1e-12));
    CHECK(r.closed_loop_radius ==
          Approx(scl::linalg::spectral_radius(A - B * r.K)).epsilon(1e-12));
    CHECK(r.closed_loop_radius < 1.0);

    if (c.compare == "solution") {
      const double ex = rel_err(r.X, c.m.at("X"));
      const auto& K_ref = c.m.at("K");
      const double k_scale = R.inverse().norm() * B.norm() * c.m.at("X").norm() * A.norm();
      const double ek = rel_err(r.K, K_ref);
      INFO("relative error: X " << ex << ", K " << ek << " (|K_ref| " << K_ref.norm()
                                << ", rounding scale of K " << k_scale << ")");
      CHECK(ex <= kSolutionTol);
      if (K_ref.norm() > kZeroGain * k_scale) {
        CHECK(ek <= kGainTol);
      } else {  // exact K = 0: both gains are rounding noise
        CHECK((r.K - K_ref).norm() <= kZeroGain * k_scale);
      }
      max_solution_err = std::max(max_solution_err, ex);
    } else {
      // darex14 (ε = 1e-8): the closed loop has a pole at 1 − 2e-8, so X is ill-conditioned
      // (condition ~ 1/ε): scipy's X has a tiny residual (~1e-15) yet differs from the exact
      // solution by 1.8e-8 relative (reference_error; the exact X also follows in closed form,
      // see the darex14 test below). Comparing two solvers' X to 1e-8 would test rounding
      // luck, so the residual is compared instead, and X against the refined solution with the
      // tolerance its conditioning allows.
      INFO("residual: ours " << r.residual << ", scipy " << c.scipy_residual);
      CHECK(r.residual <= std::max(kResidualFloor, kResidualFactor * c.scipy_residual));
      if (c.has("Xref")) {
        const double ex = rel_err(r.X, c.m.at("Xref"));
        INFO("relative error against the refined solution: " << ex);
        CHECK(ex <= kIllConditionedTol);
      }
    }
    // Against the high-precision solution (where the generator computed it) the same accuracy
    // is required wherever scipy's X is itself that accurate.
    if (c.has("Xref") && c.compare == "solution") {
      const double ex = rel_err(r.X, c.m.at("Xref"));
      INFO("relative error against the refined solution: " << ex);
      CHECK(ex <= kSolutionTol);
    }
  }
  // The largest relative error observed, for the log (run with -s).
  UNSCOPED_INFO("max relative error in X over the 'solution' cases: " << max_solution_err);
  CHECK(max_solution_err <= kSolutionTol);
}

TEST_CASE("published SPEC case: X11 = 1704.70115, G = [-0.01271 2.00364]", "[dare]") {
  // SPEC §4 prints A = [4 1.7; 0.9 38]: A22 = 38 reproduces X11 (A22 = 3.8 gives X11 = 262.53).
  Eigen::MatrixXd A(2, 2), B(2, 1), c(1, 2), R(1, 1);
  A << 4, 1.7, 0.9, 38;
  B << 8, 21;
  c << 10, -1;
  R << 3;
  const Eigen::MatrixXd Q = c.transpose() * c;
  const DareResult r = solve_dare(A, B, Q, R);
  INFO(r.message);
  REQUIRE(r.status == DareStatus::kOk);
  CHECK(std::abs(r.X(0, 0) - 1704.70115) <= kPrintedHalfUnit);
  CHECK(std::abs(r.K(0, 0) - (-0.01271)) <= kPrintedHalfUnit);
  CHECK(std::abs(r.K(0, 1) - 2.00364) <= kPrintedHalfUnit);

  // The same case from the reference file (guards against the file and the test drifting apart).
  const ReferenceCase ref = load_case("spec_case.txt");
  CHECK(ref.m.at("A") == A);
  CHECK(rel_err(r.X, ref.m.at("X")) <= kSolutionTol);
}

TEST_CASE("DAREX #1 has the closed-form solution (1 + sqrt 5)/2 * Q", "[dare]") {
  Eigen::MatrixXd A(2, 2), B(2, 1), Q(2, 2), R(1, 1);
  A << 4, 3, -4.5, -3.5;
  B << 1, -1;
  Q << 9, 6, 6, 4;
  R << 1;
  const DareResult r = solve_dare(A, B, Q, R);
  REQUIRE(r.ok());
  const Eigen::MatrixXd X_exact = 0.5 * (1.0 + std::sqrt(5.0)) * Q;
  CHECK(rel_err(r.X, X_exact) <= kSolutionTol);
}

TEST_CASE("DAREX #12 (ill-conditioned, |X| = 1e12) has the closed form diag(1, 1 + 1e12)",
          "[dare]") {
  Eigen::MatrixXd A(2, 2), B(2, 1), Q = Eigen::MatrixXd::Identity(2, 2), R(1, 1);
  A << 0, 1e6, 0, 0;
  B << 0, 1;
  R << 1;
  const DareResult r = solve_dare(A, B, Q, R);
  INFO(r.message);
  REQUIRE(r.ok());
  Eigen::MatrixXd X_exact = Eigen::MatrixXd::Zero(2, 2);
  X_exact(0, 0) = 1.0;
  X_exact(1, 1) = 1.0 + 1e12;
  CHECK(rel_err(r.X, X_exact) <= kSolutionTol);
  // The small entry must be right too, not just the dominant one.
  CHECK(r.X(0, 0) == Approx(1.0).epsilon(1e-6));
}

TEST_CASE("DAREX #14 (eps = 1e-8) has the closed form X = diag(x, 1, 1, 1)", "[dare]") {
  // A = [[a, 0, 0, 0], [1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]], B = b e1, Q = e4 e4ᵀ, R = r:
  // with X = diag(x, 1, 1, 1) the DARE reduces to x = a²x + 1 − a²b²x²/(r + b²x), i.e.
  // b²x² + ((1 − a²) r − b²) x − r = 0. 1 − a is exact in floating point (Sterbenz), so the
  // positive root is computed without cancellation.
  const ReferenceCase c = load_case("darex14.txt");
  const double a = c.m.at("A")(0, 0), b = c.m.at("B")(0, 0), rr = c.m.at("R")(0, 0);
  const double p1 = (1.0 - a) * (1.0 + a) * rr - b * b;
  const double x = (-p1 + std::sqrt(p1 * p1 + 4.0 * b * b * rr)) / (2.0 * b * b);
  REQUIRE(x == Approx(30901699.713545782).epsilon(1e-15));  // 50-digit value of this root
  const DareResult r = solve_dare(c.m.at("A"), c.m.at("B"), c.m.at("Q"), c.m.at("R"));
  INFO(r.message);
  REQUIRE(r.ok());
  Eigen::MatrixXd X_exact = Eigen::MatrixXd::Identity(4, 4);
  X_exact(0, 0) = x;
  INFO("relative error " << rel_err(r.X, X_exact) << ", scipy's " << rel_err(c.m.at("X"), X_exact));
  CHECK(rel_err(r.X, X_exact) <= kIllConditionedTol);
  CHECK(rel_err(c.m.at("Xref"), X_exact) <= 1e-15);  // the generator's refinement agrees
}

TEST_CASE("scalar DARE matches its closed form", "[dare]") {
  // x = a²x − a²b²x²/(r + b²x) + q  ⇔  b²x² + (r(1 − a²) − b²q) x − qr = 0.
  for (double a : {0.5, 1.0, 2.0, -3.0}) {
    const double b = 0.7, q = 2.0, rr = 0.3;
    const double p1 = rr * (1 - a * a) - b * b * q;
    const double x = (-p1 + std::sqrt(p1 * p1 + 4 * b * b * q * rr)) / (2 * b * b);
    const DareResult r = solve_dare(Eigen::MatrixXd::Constant(1, 1, a),
                                    Eigen::MatrixXd::Constant(1, 1, b),
                                    Eigen::MatrixXd::Constant(1, 1, q),
                                    Eigen::MatrixXd::Constant(1, 1, rr));
    INFO("a = " << a << ": " << r.message);
    REQUIRE(r.ok());
    CHECK(r.X(0, 0) == Approx(x).epsilon(1e-12));
    CHECK(r.K(0, 0) == Approx(a * b * x / (rr + b * b * x)).epsilon(1e-12));
  }
}

TEST_CASE("solve_dare reports a non-stabilisable pair without crashing", "[dare]") {
  // Mode 1 (eigenvalue 2) is unstable and not reachable from B.
  Eigen::MatrixXd A = Eigen::Vector2d(2.0, 0.5).asDiagonal();
  Eigen::MatrixXd B(2, 1);
  B << 0, 1;
  const Eigen::MatrixXd R = Eigen::MatrixXd::Identity(1, 1);

  SECTION("unstable mode penalised by Q: no solution at all") {
    const DareResult r = solve_dare(A, B, Eigen::MatrixXd::Identity(2, 2), R);
    INFO(status_name(r.status) << ": " << r.message);
    CHECK(r.status != DareStatus::kOk);
    CHECK(r.status != DareStatus::kBadInput);
    CHECK_FALSE(r.ok());
    CHECK_FALSE(r.message.empty());
  }
  SECTION("unstable mode not seen by Q: a solution exists but is not stabilising") {
    Eigen::MatrixXd Q = Eigen::MatrixXd::Zero(2, 2);
    Q(1, 1) = 1.0;
    const DareResult r = solve_dare(A, B, Q, R);
    INFO(status_name(r.status) << ": " << r.message);
    CHECK(r.status == DareStatus::kNotStabilising);
    CHECK_FALSE(r.message.empty());
    if (r.X.size() != 0) CHECK_FALSE(r.closed_loop_radius < 1.0);
  }
}

TEST_CASE("solve_dare does not accept an uncontrollable mode on the unit circle", "[dare]") {
  // Mode 1 (eigenvalue 1) cannot be moved and is penalised: X grows without bound (linearly in
  // the horizon), so the doubling never settles. Any non-kOk status is right; it must not loop
  // beyond its iteration limit.
  Eigen::MatrixXd A = Eigen::Vector2d(1.0, 0.5).asDiagonal();
  Eigen::MatrixXd B(2, 1);
  B << 0, 1;
  const DareResult r =
      solve_dare(A, B, Eigen::MatrixXd::Identity(2, 2), Eigen::MatrixXd::Identity(1, 1));
  INFO(status_name(r.status) << ": " << r.message);
  CHECK_FALSE(r.ok());
  CHECK(r.status != DareStatus::kBadInput);
  CHECK_FALSE(r.message.empty());
  CHECK(r.iterations <= DareOptions{}.max_iterations);
}

TEST_CASE("solve_dare without inputs solves the Stein equation X = AᵀXA + Q", "[dare]") {
  Eigen::MatrixXd A(2, 2);
  A << 0.5, 0.3, -0.2, 0.4;
  Eigen::MatrixXd Q(2, 2);
  Q << 2, 0.5, 0.5, 1;
  const DareResult r = solve_dare(A, Eigen::MatrixXd(2, 0), Q, Eigen::MatrixXd(0, 0));
  INFO(status_name(r.status) << ": " << r.message);
  REQUIRE(r.ok());
  CHECK((A.transpose() * r.X * A + Q - r.X).norm() <= 1e-14 * r.X.norm());
  CHECK(r.K.rows() == 0);
}

TEST_CASE("solve_dare rejects bad input with kBadInput and a message", "[dare]") {
  Eigen::MatrixXd A(2, 2), B(2, 1), Q = Eigen::MatrixXd::Identity(2, 2), R(1, 1);
  A << 1.1, 0.2, 0.0, 0.9;
  B << 0.0, 1.0;
  R << 1.0;
  REQUIRE(solve_dare(A, B, Q, R).ok());  // the unmodified problem is fine

  auto expect_bad = [](const DareResult& r) {
    INFO(status_name(r.status) << ": " << r.message);
    CHECK(r.status == DareStatus::kBadInput);
    CHECK_FALSE(r.ok());
    CHECK_FALSE(r.message.empty());
  };
  SECTION("R not positive definite") {
    expect_bad(solve_dare(A, B, Q, Eigen::MatrixXd::Constant(1, 1, -1.0)));
    expect_bad(solve_dare(A, B, Q, Eigen::MatrixXd::Zero(1, 1)));
    Eigen::MatrixXd B2(2, 2), R2(2, 2);
    B2 << 1, 0, 0, 1;
    R2 << 1, 2, 2, 1;  // symmetric, eigenvalues 3 and -1
    expect_bad(solve_dare(A, B2, Q, R2));
  }
  SECTION("R or Q not symmetric") {
    Eigen::MatrixXd B2 = Eigen::MatrixXd::Identity(2, 2), R2(2, 2);
    R2 << 2, 1, 0, 2;
    expect_bad(solve_dare(A, B2, Q, R2));
    Eigen::MatrixXd Q2 = Q;
    Q2(0, 1) = 0.5;
    expect_bad(solve_dare(A, B, Q2, R));
  }
  SECTION("non-finite entries") {
    const double nan = std::numeric_limits<double>::quiet_NaN();
    const double inf = std::numeric_limits<double>::infinity();
    Eigen::MatrixXd A2 = A;
    A2(0, 1) = nan;
    expect_bad(solve_dare(A2, B, Q, R));
    Eigen::MatrixXd B2 = B;
    B2(1, 0) = inf;
    expect_bad(solve_dare(A, B2, Q, R));
    Eigen::MatrixXd Q2 = Q;
    Q2(1, 1) = inf;
    expect_bad(solve_dare(A, B, Q2, R));
    expect_bad(solve_dare(A, B, Q, Eigen::MatrixXd::Constant(1, 1, nan)));
  }
  SECTION("size mismatch") {
    expect_bad(solve_dare(Eigen::MatrixXd::Identity(2, 3), B, Q, R));        // A not square
    expect_bad(solve_dare(A, Eigen::MatrixXd::Ones(3, 1), Q, R));            // B rows
    expect_bad(solve_dare(A, B, Eigen::MatrixXd::Identity(3, 3), R));        // Q size
    expect_bad(solve_dare(A, B, Q, Eigen::MatrixXd::Identity(2, 2)));        // R size
    expect_bad(solve_dare(A, B, Eigen::MatrixXd::Identity(2, 1), R));        // Q not square
  }
}

TEST_CASE("solve_dare respects its iteration limit", "[dare]") {
  // darex14 needs many doublings (closed-loop pole at 1 − 2e-8); one iteration cannot converge.
  const ReferenceCase c = load_case("darex14.txt");
  DareOptions opt;
  opt.max_iterations = 1;
  const DareResult r = solve_dare(c.m.at("A"), c.m.at("B"), c.m.at("Q"), c.m.at("R"), opt);
  INFO(status_name(r.status) << ": " << r.message);
  CHECK(r.status == DareStatus::kNotConverged);
  CHECK(r.iterations == 1);
  CHECK_FALSE(r.message.empty());
}
