#include "sysid/least_squares_identifier.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>

namespace scl::sysid {
namespace {

using detail::Regression;

Regression::Form form_for(Window w) {
  return w == Window::kSliding ? Regression::Form::kGram : Regression::Form::kSquareRoot;
}


void check_size(const char* what, Eigen::Index got, Eigen::Index expected) {
  if (got != expected) {
    std::ostringstream os;
    os << "LeastSquaresIdentifier::observe: " << what << ": expected size " << expected << ", got "
       << got;
    throw std::invalid_argument(os.str());
  }
}

}  // namespace

namespace detail {
std::int64_t first_estimate_count(double sample_factor, Eigen::Index n, Eigen::Index m,
                                  Eigen::Index p) {
  const double count = sample_factor * static_cast<double>(p * p + n * (n + m));
  // 0.7 · 10 = 7.000000000000001 in floating point: a product within rounding of an integer is
  // that integer, not the next one.
  const double nearest = std::round(count);
  if (std::abs(count - nearest) <= 1e-9 * std::max(1.0, nearest)) {
    return static_cast<std::int64_t>(nearest);
  }
  return static_cast<std::int64_t>(std::ceil(count));
}
}  // namespace detail

bool IdentifierOptions::is_valid(std::string* why) const {
  std::ostringstream os;
  if (window_length < 1) {
    os << "window_length: " << window_length << " must be >= 1";
  } else if (!(forgetting > 0.0 && forgetting <= 1.0)) {
    os << "forgetting: " << forgetting << " must be in (0, 1]";
  } else if (!(sample_factor >= 0.0) || !std::isfinite(sample_factor) || sample_factor > 1e9) {
    os << "sample_factor: " << sample_factor << " must be finite, >= 0 and <= 1e9";
  } else if (!(lambda > 0.0) || !std::isfinite(lambda)) {
    os << "lambda: " << lambda << " must be finite and > 0";
  } else if (!(min_rcond >= 0.0 && min_rcond < 1.0)) {
    os << "min_rcond: " << min_rcond << " must be in [0, 1)";
  } else if (update_every < 1) {
    os << "update_every: " << update_every << " must be >= 1";
  } else if (estimator == Estimator::kInstrumental && window != Window::kGrowing) {
    os << "window: the instrumental estimator supports the growing window only";
  } else {
    return true;
  }
  if (why != nullptr) *why = os.str();
  return false;
}

double bound_multiplier(const IdentifierOptions& options) {
  return options.bound == BoundType::kUniform ? std::sqrt(3.0) : options.lambda;
}

namespace {
// Validated before any member is sized.
const IdentifierOptions& checked(const IdentifierOptions& o, Eigen::Index n, Eigen::Index m,
                                 Eigen::Index p) {
  std::string why;
  if (!o.is_valid(&why)) throw std::invalid_argument("IdentifierOptions." + why);
  std::ostringstream os;
  if (n < 1 || m < 0 || p < 0) {
    os << "LeastSquaresIdentifier: expected n >= 1, m >= 0, p >= 0, got n = " << n << ", m = " << m
       << ", p = " << p;
  } else if (o.window == Window::kSliding && o.window_length <= std::max(n + m, p)) {
    os << "IdentifierOptions.window_length: " << o.window_length
       << " must exceed the number of regressors max(n + m, p) = " << std::max(n + m, p);
  } else {
    return o;
  }
  throw std::invalid_argument(os.str());
}
}  // namespace

LeastSquaresIdentifier::LeastSquaresIdentifier(const IdentifierOptions& options, Eigen::Index n,
                                               Eigen::Index m, Eigen::Index p)
    : options_(checked(options, n, m, p)),
      n_(n),
      m_(m),
      p_(p),
      multiplier_(bound_multiplier(options)),
      first_estimate_after_(detail::first_estimate_count(options.sample_factor, n, m, p)),
      plant_(n + m, n, form_for(options.window)),
      row_plant_(2 * n + m),
      row_reference_(2 * p) {
  const bool sliding = options_.window == Window::kSliding;
  if (sliding) plant_shadow_.emplace(n_ + m_, n_, Regression::Form::kGram);
  if (p_ > 0) {
    reference_.emplace(p_, p_, form_for(options_.window));
    if (sliding) reference_shadow_.emplace(p_, p_, Regression::Form::kGram);
  }
  if (sliding) {
    ring_plant_.resize(2 * n + m, options_.window_length);
    ring_reference_.resize(2 * p, options_.window_length);
  }
  model_.A = Eigen::MatrixXd::Zero(n, n);
  model_.B = Eigen::MatrixXd::Zero(n, m);
  model_.F = Eigen::MatrixXd::Zero(p, p);
  model_.dA = model_.A;
  model_.dB = model_.B;
  model_.dF = model_.F;
  reset();
}

void LeastSquaresIdentifier::reset() {
  plant_.reset();
  if (plant_shadow_) plant_shadow_->reset();
  if (reference_) reference_->reset();
  if (reference_shadow_) reference_shadow_->reset();
  ring_head_ = 0;
  in_window_ = 0;
  shadow_count_ = 0;
  effective_ = 0.0;
  rejected_ = 0;
  failed_solves_ = 0;
  plant_solved_ = false;
  reference_solved_ = (p_ == 0);
  model_.clear();
}

bool LeastSquaresIdentifier::observe(const Eigen::Ref<const Eigen::VectorXd>& x,
                                     const Eigen::Ref<const Eigen::VectorXd>& u,
                                     const Eigen::Ref<const Eigen::VectorXd>& x_next,
                                     const Eigen::Ref<const Eigen::VectorXd>& r,
                                     const Eigen::Ref<const Eigen::VectorXd>& r_next) {
  check_size("x", x.size(), n_);
  check_size("u", u.size(), m_);
  check_size("x_next", x_next.size(), n_);
  check_size("r", r.size(), p_);
  check_size("r_next", r_next.size(), p_);
  if (!x.allFinite() || !u.allFinite() || !x_next.allFinite() || !r.allFinite() ||
      !r_next.allFinite()) {
    ++rejected_;
    return model_.valid;
  }
  row_plant_.head(n_) = x;
  row_plant_.segment(n_, m_) = u;
  row_plant_.tail(n_) = x_next;
  row_reference_.head(p_) = r;
  row_reference_.tail(p_) = r_next;

  switch (options_.window) {
    case Window::kGrowing:
      plant_.add(row_plant_);
      if (reference_) reference_->add(row_reference_);
      effective_ += 1.0;
      break;
    case Window::kForgetting:
      plant_.scale(options_.forgetting);
      plant_.add(row_plant_);
      if (reference_) {
        reference_->scale(options_.forgetting);
        reference_->add(row_reference_);
      }
      effective_ = options_.forgetting * effective_ + 1.0;
      break;
    case Window::kSliding: {
      if (in_window_ == options_.window_length) {
        plant_.remove(ring_plant_.col(ring_head_));
        if (reference_) reference_->remove(ring_reference_.col(ring_head_));
      } else {
        ++in_window_;
      }
      ring_plant_.col(ring_head_) = row_plant_;
      ring_reference_.col(ring_head_) = row_reference_;
      ring_head_ = (ring_head_ + 1) % options_.window_length;
      plant_.add(row_plant_);
      plant_shadow_->add(row_plant_);
      if (reference_) {
        reference_->add(row_reference_);
        reference_shadow_->add(row_reference_);
      }
      // The restarted sums now hold exactly the window: drop the drift of the subtractions.
      if (++shadow_count_ == options_.window_length) {
        plant_.assign_from(*plant_shadow_);
        plant_shadow_->reset();
        if (reference_) {
          reference_->assign_from(*reference_shadow_);
          reference_shadow_->reset();
        }
        shadow_count_ = 0;
      }
      effective_ = static_cast<double>(in_window_);
      break;
    }
  }
  ++model_.samples;
  if (model_.samples >= first_estimate_after_ &&
      (model_.samples - first_estimate_after_) % options_.update_every == 0)
    update();
  return model_.valid;
}

void LeastSquaresIdentifier::update() {
  ++updates_;
  if (plant_.solve(effective_, options_.min_rcond)) {
    const auto& theta = plant_.theta_t();
    const auto& sd = plant_.stddev();
    model_.A = theta.leftCols(n_);
    model_.B = theta.rightCols(m_);
    model_.dA = multiplier_ * sd.leftCols(n_);
    model_.dB = multiplier_ * sd.rightCols(m_);
    plant_solved_ = true;
  } else {
    ++failed_solves_;
  }
  if (reference_) {
    if (reference_->solve(effective_, options_.min_rcond)) {
      model_.F = reference_->theta_t();
      model_.dF = multiplier_ * reference_->stddev();
      reference_solved_ = true;
    } else {
      ++failed_solves_;
    }
  }
  model_.valid = plant_solved_ && reference_solved_;
}

// ---------------------------------------------------------------------------------------------
// Batch reference

namespace {

// Householder QR of diag(√w) Φ; returns false if rank-deficient by the identifier's criterion.
bool batch_solve(const Eigen::MatrixXd& Phi, const Eigen::MatrixXd& Y, const Eigen::VectorXd& w,
                 double multiplier, double min_rcond, Eigen::MatrixXd& theta_t,
                 Eigen::MatrixXd& bound) {
  const Eigen::Index q = Phi.cols();
  const Eigen::VectorXd sw = w.cwiseSqrt();
  const Eigen::MatrixXd Pw = sw.asDiagonal() * Phi;
  const Eigen::MatrixXd Yw = sw.asDiagonal() * Y;
  if (Pw.rows() < q) return false;
  const Eigen::HouseholderQR<Eigen::MatrixXd> qr(Pw);
  const Eigen::MatrixXd R = qr.matrixQR().topRows(q).triangularView<Eigen::Upper>();
  const Eigen::VectorXd colnorm = Pw.colwise().norm().transpose();
  for (Eigen::Index j = 0; j < q; ++j) {
    if (!(colnorm(j) > 0.0) || R(j, j) == 0.0) return false;
  }
  const Eigen::MatrixXd Rinv =
      R.triangularView<Eigen::Upper>().solve(Eigen::MatrixXd::Identity(q, q));
  const Eigen::MatrixXd Rs = R * colnorm.cwiseInverse().asDiagonal();
  const Eigen::MatrixXd Rs_inv = colnorm.asDiagonal() * Rinv;
  const double kappa =
      Rs.cwiseAbs().colwise().sum().maxCoeff() * Rs_inv.cwiseAbs().colwise().sum().maxCoeff();
  if (!std::isfinite(kappa) || 1.0 / (kappa * kappa) < min_rcond) return false;
  const Eigen::MatrixXd Theta = qr.solve(Yw);  // q × r
  const Eigen::VectorXd rss = (Yw - Pw * Theta).colwise().squaredNorm().transpose();
  const double dof = std::max(1.0, w.sum() - static_cast<double>(q));
  const Eigen::VectorXd ginv = Rinv.rowwise().squaredNorm().transpose();
  theta_t = Theta.transpose();
  bound = multiplier * ((rss / dof) * ginv.transpose()).cwiseSqrt();
  return true;
}

}  // namespace

UncertainModel batch_least_squares(const IdentifierOptions& options, const Eigen::MatrixXd& X,
                                   const Eigen::MatrixXd& U, const Eigen::MatrixXd& X_next,
                                   const Eigen::MatrixXd& R, const Eigen::MatrixXd& R_next,
                                   const Eigen::VectorXd& weights) {
  const Eigen::Index N = X.cols();
  const Eigen::Index n = X.rows();
  const Eigen::Index m = U.rows();
  const Eigen::Index p = R.rows();
  if (U.cols() != N || X_next.cols() != N || X_next.rows() != n || R.cols() != N ||
      R_next.cols() != N || R_next.rows() != p || (weights.size() != 0 && weights.size() != N)) {
    throw std::invalid_argument(
        "batch_least_squares: expected X, X_next n×N, U m×N, R, R_next p×N, weights empty or N");
  }
  const Eigen::VectorXd w = weights.size() == 0 ? Eigen::VectorXd::Ones(N) : weights;
  if ((w.array() < 0.0).any() || !w.allFinite()) {
    throw std::invalid_argument("batch_least_squares: weights must be finite and >= 0");
  }
  const double c = bound_multiplier(options);
  UncertainModel model;
  model.samples = N;
  Eigen::MatrixXd Phi(N, n + m);
  Phi << X.transpose(), U.transpose();
  Eigen::MatrixXd theta_t, bound;
  const bool plant_ok =
      batch_solve(Phi, X_next.transpose(), w, c, options.min_rcond, theta_t, bound);
  if (plant_ok) {
    model.A = theta_t.leftCols(n);
    model.B = theta_t.rightCols(m);
    model.dA = bound.leftCols(n);
    model.dB = bound.rightCols(m);
  }
  bool reference_ok = true;
  if (p > 0) {
    reference_ok =
        batch_solve(R.transpose(), R_next.transpose(), w, c, options.min_rcond, model.F, model.dF);
  } else {
    model.F.resize(0, 0);
    model.dF.resize(0, 0);
  }
  model.valid = plant_ok && reference_ok;
  return model;
}

}  // namespace scl::sysid
