#include "interval/propagation.hpp"

#include "common/cpu.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

namespace scl::interval {

namespace detail {
void throw_invalid(const std::string& what) { throw std::invalid_argument(what); }
void throw_logic(const std::string& what) { throw std::logic_error(what); }
}  // namespace detail

namespace {

constexpr const char* kSetModel = "interval::Propagator::set_model";

std::string shape(const Eigen::MatrixXd& M) {
  return std::to_string(M.rows()) + "x" + std::to_string(M.cols());
}

void expect_shape(const char* name, const Eigen::MatrixXd& M, Eigen::Index rows,
                  Eigen::Index cols) {
  if (M.rows() != rows || M.cols() != cols)
    throw std::invalid_argument(std::string(kSetModel) + ": " + name + " is " + shape(M) +
                                ", expected " + std::to_string(rows) + "x" + std::to_string(cols));
}

// Finite entries; radii also >= 0.
void expect_values(const char* name, const Eigen::MatrixXd& M, bool radius) {
  for (Eigen::Index j = 0; j < M.cols(); ++j)
    for (Eigen::Index i = 0; i < M.rows(); ++i) {
      const double v = M(i, j);
      if (!std::isfinite(v) || (radius && v < 0.0))
        throw std::invalid_argument(std::string(kSetModel) + ": " + name + "(" + std::to_string(i) +
                                    "," + std::to_string(j) + ") = " + std::to_string(v) +
                                    ", expected a finite value" + (radius ? " >= 0" : ""));
    }
}

}  // namespace

RoundingConstants rounding_constants(Eigen::Index nx, Eigen::Index m) {
  if (nx < 0 || m < 0) throw std::invalid_argument("interval::rounding_constants: negative size");
  return rounding_constants_for_terms(2.0 * static_cast<double>(nx) +
                                      3.0 * static_cast<double>(m) + 8.0);
}

RoundingConstants rounding_constants_for_terms(double k) {
  constexpr double kUnitRoundoff = 0x1p-53;
  k = std::ceil(k);
  if (!(k >= 1.0) || k * kUnitRoundoff >= 1e-3)
    throw std::invalid_argument("interval::rounding_constants: sizes too large");
  RoundingConstants rc;
  rc.k = static_cast<int>(k);
  const double ku = k * kUnitRoundoff;  // exact: an integer times a power of two
  rc.gamma = ku / (1.0 - ku);
  rc.phi = 1.0 + 4.0 * rc.gamma;
  rc.psi = 8.0 * rc.gamma;
  rc.eta = 1e-300 * k;
  return rc;
}

Propagator::Propagator(Eigen::Index nx, Eigen::Index m, Eigen::Index max_horizon,
                       int zonotope_order)
    : nx_(nx), m_(m), max_horizon_(max_horizon) {
  if (nx < 1 || m < 0 || max_horizon < 0 || zonotope_order < 0)
    throw std::invalid_argument(
        "interval::Propagator: need nx >= 1, m >= 0, max_horizon >= 0, zonotope_order >= 0; got " +
        std::to_string(nx) + ", " + std::to_string(m) + ", " + std::to_string(max_horizon) + ", " +
        std::to_string(zonotope_order));
  if (zonotope_order > 1000)
    throw std::invalid_argument("interval::Propagator: zonotope_order above 1000: " +
                                std::to_string(zonotope_order));
  if (m > 63)
    throw std::invalid_argument("interval::Propagator: at most 63 inputs (the set of unsaturated "
                                "rows is a 64-bit mask); got " + std::to_string(m));
  rc_ = rounding_constants(nx, m);
  wide_ = avx2_available();
  u_lo_ = Eigen::VectorXd::Constant(m, -std::numeric_limits<double>::infinity());
  u_hi_ = Eigen::VectorXd::Constant(m, std::numeric_limits<double>::infinity());
  model_.Tc = Eigen::MatrixXd::Zero(nx, nx);
  model_.Tr = Eigen::MatrixXd::Zero(nx, nx);
  model_.Bc = Eigen::MatrixXd::Zero(nx, m);
  model_.Br = Eigen::MatrixXd::Zero(nx, m);
  for (auto* M : {&absTc_, &phiTr_, &A1_0_, &A2_0_}) M->setZero(nx, nx);
  for (auto* M : {&absBc_, &A3_, &A4_, &A5_}) M->setZero(nx, m);
  gains_.resize(kGainSlots);
  for (GainSlot& g : gains_) {
    g.K.setZero(m, nx);
    g.K4.setZero(4, nx);  // rows >= m stay zero
    g.absK4.setZero(4, nx);
  }
  loops_.resize(kLoopSlots);
  for (LoopSlot& l : loops_)
    for (auto* M : {&l.Mc, &l.A1, &l.A2}) M->setZero(nx, nx);
  rows_.assign(static_cast<std::size_t>(m), InputRow{0.0, 0.0, 0.0, 0.0});
  tube_mid_.setZero(nx, max_horizon + 1);
  tube_rad_.setZero(nx, max_horizon + 1);
  if (zonotope_order > 0) {
    z_order_ = zonotope_order;
    z_gmax_ = static_cast<Eigen::Index>(zonotope_order) * nx;
    z_cap_ = z_gmax_ + nx + m;  // a step's generators before the reduction
    // Sums of a zonotope step have at most 1 + g_max + nx (presaturation) or z_cap_ terms.
    zrc_ = rounding_constants_for_terms(static_cast<double>(rc_.k + z_cap_ + nx));
    z_kappa_ = 1.0 + 2.0 * zrc_.gamma;
    for (auto& G : z_G_) G.setZero(nx, z_cap_);
    for (auto* v : {&z_b_, &z_bn_, &z_ch_}) v->setZero(nx);
    z_score_.setZero(z_cap_);
    z_order_idx_.assign(static_cast<std::size_t>(z_cap_), 0);
    z_boxed_.assign(static_cast<std::size_t>(z_cap_), 0);
  }
}

bool Propagator::avx2_available() {
#if SCL_INTERVAL_AVX2_DISPATCH
  return cpu_has_avx2();
#else
  return false;
#endif
}

void Propagator::set_model(const IntervalModel& model) {
  expect_shape("Tc", model.Tc, nx_, nx_);
  expect_shape("Tr", model.Tr, nx_, nx_);
  expect_shape("Bc", model.Bc, nx_, m_);
  expect_shape("Br", model.Br, nx_, m_);
  expect_values("Tc", model.Tc, false);
  expect_values("Tr", model.Tr, true);
  expect_values("Bc", model.Bc, false);
  expect_values("Br", model.Br, true);
  // The model and the inflated coefficients of proof step 4 (header comment; A1, A2 for L = ∅)
  // in one pass per shape, entry by entry the same operations as the matrix expressions
  //   absTc = |Tc|, phiTr = φ Tr, A1_0 = φ absTc, A2_0 = phiTr + ψ absTc,
  //   absBc = |Bc|, A3 = φ absBc, A4 = φ Br, A5 = ψ absBc.
  const double phi = rc_.phi, psi = rc_.psi;
  {
    const Eigen::Index size = nx_ * nx_;
    const double* tc = model.Tc.data();
    const double* tr = model.Tr.data();
    double* mtc = model_.Tc.data();
    double* mtr = model_.Tr.data();
    double* atc = absTc_.data();
    double* ptr = phiTr_.data();
    double* a1 = A1_0_.data();
    double* a2 = A2_0_.data();
    for (Eigen::Index i = 0; i < size; ++i) {
      const double c = tc[i], r = tr[i], ac = std::abs(c), pr = phi * r;
      mtc[i] = c;
      mtr[i] = r;
      atc[i] = ac;
      ptr[i] = pr;
      a1[i] = phi * ac;
      a2[i] = pr + psi * ac;
    }
  }
  {
    const Eigen::Index size = nx_ * m_;
    const double* bc = model.Bc.data();
    const double* br = model.Br.data();
    double* mbc = model_.Bc.data();
    double* mbr = model_.Br.data();
    double* abc = absBc_.data();
    double* a3 = A3_.data();
    double* a4 = A4_.data();
    double* a5 = A5_.data();
    for (Eigen::Index i = 0; i < size; ++i) {
      const double c = bc[i], r = br[i], ac = std::abs(c);
      mbc[i] = c;
      mbr[i] = r;
      abc[i] = ac;
      a3[i] = phi * ac;
      a4[i] = phi * r;
      a5[i] = psi * ac;
    }
  }
  has_model_ = true;
  for (LoopSlot& l : loops_) l.gain = 0;  // the closed loops depend on the model; |K| does not
}

void Propagator::set_bounds(const Eigen::VectorXd& u_lo, const Eigen::VectorXd& u_hi) {
  if (u_lo.size() != m_ || u_hi.size() != m_)
    throw std::invalid_argument(
        "interval::Propagator::set_bounds: bounds have " + std::to_string(u_lo.size()) + " and " +
        std::to_string(u_hi.size()) + " rows, expected " + std::to_string(m_));
  for (Eigen::Index k = 0; k < m_; ++k) {
    const double lo = u_lo(k), hi = u_hi(k);
    if (!(lo <= hi) || lo == std::numeric_limits<double>::infinity() ||
        hi == -std::numeric_limits<double>::infinity())
      throw std::invalid_argument("interval::Propagator::set_bounds: input " + std::to_string(k) +
                                  ": [" + std::to_string(lo) + ", " + std::to_string(hi) +
                                  "], expected u_lo <= u_hi, u_lo < +inf, u_hi > -inf");
  }
  u_lo_ = u_lo;
  u_hi_ = u_hi;
}

}  // namespace scl::interval
