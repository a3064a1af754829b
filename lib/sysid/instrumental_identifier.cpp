#include "sysid/instrumental_identifier.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>

#include "common/cpu.hpp"
#include "sysid/small_product.hpp"

namespace scl::sysid {
namespace {

void check_size(const char* what, Eigen::Index got, Eigen::Index expected) {
  if (got != expected) {
    std::ostringstream os;
    os << "InstrumentalIdentifier::observe: " << what << ": expected size " << expected << ", got "
       << got;
    throw std::invalid_argument(os.str());
  }
}

const IdentifierOptions& checked(const IdentifierOptions& o, Eigen::Index n, Eigen::Index m,
                                 Eigen::Index p, Eigen::Index e) {
  std::string why;
  if (!o.is_valid(&why)) throw std::invalid_argument("IdentifierOptions." + why);
  if (o.window != Window::kGrowing)
    throw std::invalid_argument(
        "IdentifierOptions.window: the instrumental estimator supports the growing window only");
  if (n < 1 || m < 0 || p < 0 || e < 0) {
    std::ostringstream os;
    os << "InstrumentalIdentifier: expected n >= 1, m >= 0, p >= 0, exogenous >= 0, got n = " << n
       << ", m = " << m << ", p = " << p << ", exogenous = " << e;
    throw std::invalid_argument(os.str());
  }
  return o;
}

// Upper T with TᵀT = D⁻¹ G D⁻¹, D = sqrt(diag G) (Jacobi equilibration, as Regression's Gram
// form). With `allow_zero`, a row of G with zero diagonal (a signal that carried no data) gets
// d = 0 and a unit row in the equilibrated matrix, i.e. it is left out. False if not positive
// definite.
bool equilibrated_cholesky(const Eigen::Ref<const Eigen::MatrixXd>& G, bool allow_zero,
                           Eigen::VectorXd& d, Eigen::MatrixXd& T, Eigen::Index* active) {
  const Eigen::Index q = G.rows();
  Eigen::Index count = 0;
  for (Eigen::Index j = 0; j < q; ++j) {
    const double g = G(j, j);
    if (g > 0.0 && std::isfinite(g)) {
      d(j) = std::sqrt(g);
      ++count;
    } else if (allow_zero && g == 0.0) {
      d(j) = 0.0;
    } else {
      return false;
    }
  }
  if (active != nullptr) *active = count;
  T.setZero();
  for (Eigen::Index j = 0; j < q; ++j) {
    const double diag = d(j) > 0.0 ? 1.0 - T.col(j).head(j).squaredNorm() : 1.0;
    if (!(diag > 0.0)) return false;
    T(j, j) = std::sqrt(diag);
    for (Eigen::Index i = j + 1; i < q; ++i) {
      const double g = d(j) > 0.0 && d(i) > 0.0 ? G(j, i) / (d(j) * d(i)) : 0.0;
      T(j, i) = (g - T.col(j).head(j).dot(T.col(i).head(j))) / T(j, j);
    }
  }
  return T.allFinite();
}

// T⁻¹ by back substitution and 1/κ₁(T)² (T the factor of an equilibrated Gram matrix G̃ = TᵀT,
// κ(G̃) ≈ κ(T)², the criterion of Regression::rcond()).
double inverse_rcond(const Eigen::MatrixXd& T, Eigen::MatrixXd& Tinv) {
  const Eigen::Index q = T.rows();
  detail::upper_triangular_inverse(T, Tinv);
  double norm_t = 0.0, norm_inv = 0.0;
  for (Eigen::Index j = 0; j < q; ++j) {
    norm_t = std::max(norm_t, T.col(j).head(j + 1).cwiseAbs().sum());
    norm_inv = std::max(norm_inv, Tinv.col(j).head(j + 1).cwiseAbs().sum());
  }
  const double kappa = norm_t * norm_inv;
  if (!std::isfinite(kappa) || kappa == 0.0) return 0.0;
  return 1.0 / (kappa * kappa);
}

// dst += a bᵀ (a of rows, b of cols entries; column j of dst at dst + j·ld): each entry
// dst(i, j) + b_j a_i, as Eigen's column-by-column outer product computes it, without its
// evaluator set-up per call. Elementwise, so any vector width gives the same entries.
inline void add_outer_body(double* dst, Eigen::Index ld, Eigen::Index rows, Eigen::Index cols,
                           const double* a, const double* b) {
  for (Eigen::Index j = 0; j < cols; ++j) {
    const double bj = b[j];
    double* __restrict col = dst + j * ld;
    for (Eigen::Index i = 0; i < rows; ++i) col[i] += bj * a[i];
  }
}

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__)) && !defined(__AVX2__)
// The same loop compiled for AVX2 (no FMA: the target is avx2 alone), chosen at run time.
__attribute__((target("avx2"))) void add_outer_avx2(double* dst, Eigen::Index ld,
                                                    Eigen::Index rows, Eigen::Index cols,
                                                    const double* a, const double* b) {
  add_outer_body(dst, ld, rows, cols, a, b);
}
#define SCL_SYSID_AVX2_DISPATCH 1
#else
#define SCL_SYSID_AVX2_DISPATCH 0
#endif

void add_outer(Eigen::Ref<Eigen::MatrixXd> dst, const double* a, const double* b) {
#if SCL_SYSID_AVX2_DISPATCH
  if (cpu_has_avx2())
    return add_outer_avx2(dst.data(), dst.outerStride(), dst.rows(), dst.cols(), a, b);
#endif
  add_outer_body(dst.data(), dst.outerStride(), dst.rows(), dst.cols(), a, b);
}

}  // namespace

InstrumentalIdentifier::InstrumentalIdentifier(const IdentifierOptions& options, Eigen::Index n,
                                               Eigen::Index m, Eigen::Index p,
                                               Eigen::Index exogenous)
    : options_(checked(options, n, m, p, exogenous)),
      n_(n),
      m_(m),
      p_(p),
      e_(exogenous),
      q_(n + m),
      l_(n + m + exogenous),
      d_(2 * (n + m) + exogenous + n),
      multiplier_(bound_multiplier(options)),
      first_estimate_after_(detail::first_estimate_count(options.sample_factor, n, m, p)),
      row_reference_(2 * p),
      s0_(d_, d_),
      s1_(d_, d_),
      p00_(l_, l_),
      p11_(l_, l_),
      s_(d_),
      s_prev_(d_),
      z_prev_(l_),
      phi_prev_(q_),
      x_next_prev_(n),
      tz_(l_, l_),
      tz_inv_(l_, l_),
      x_(l_, q_ + n),
      xs_(l_, q_ + n),
      tm_(q_, q_),
      tm_inv_(q_, q_),
      minv_(q_, q_),
      h_(q_, l_),
      hz_(q_, l_),
      theta_new_(q_, n),
      c_(n, q_ + n),
      cw_(n, q_ + n),
      g1_(n, n),
      work_(q_, l_),
      dz_(l_),
      dm_(q_),
      d00_(q_),
      d10_(q_),
      d11_(q_),
      ones_(l_),
      noise_var_(n),
      noise_new_(n) {
  if (p_ > 0) reference_.emplace(p_, p_, detail::Regression::Form::kSquareRoot);
  model_.A = Eigen::MatrixXd::Zero(n, n);
  model_.B = Eigen::MatrixXd::Zero(n, m);
  model_.F = Eigen::MatrixXd::Zero(p, p);
  model_.dA = model_.A;
  model_.dB = model_.B;
  model_.dF = model_.F;
  reset();
}

void InstrumentalIdentifier::reset() {
  if (reference_) reference_->reset();
  s0_.setZero();
  s1_.setZero();
  p00_.setZero();
  p11_.setZero();
  have_phi_prev_ = false;
  have_s_prev_ = false;
  count_ = 0.0;
  pairs_ = 0.0;
  noise_var_.setZero();
  rcond_zz_ = 0.0;
  rcond_m_ = 0.0;
  rejected_ = 0;
  failed_solves_ = 0;
  plant_solved_ = false;
  reference_solved_ = (p_ == 0);
  model_.clear();
}

bool InstrumentalIdentifier::observe(const Eigen::Ref<const Eigen::VectorXd>& x,
                                     const Eigen::Ref<const Eigen::VectorXd>& u,
                                     const Eigen::Ref<const Eigen::VectorXd>& x_next,
                                     const Eigen::Ref<const Eigen::VectorXd>& r,
                                     const Eigen::Ref<const Eigen::VectorXd>& r_next,
                                     const Eigen::Ref<const Eigen::VectorXd>& exogenous) {
  check_size("x", x.size(), n_);
  check_size("u", u.size(), m_);
  check_size("x_next", x_next.size(), n_);
  check_size("r", r.size(), p_);
  check_size("r_next", r_next.size(), p_);
  check_size("exogenous", exogenous.size(), e_);
  if (!x.allFinite() || !u.allFinite() || !x_next.allFinite() || !r.allFinite() ||
      !r_next.allFinite() || !exogenous.allFinite()) {
    ++rejected_;
    have_phi_prev_ = false;  // the lag chain is broken
    have_s_prev_ = false;
    return model_.valid;
  }
  if (reference_) {
    row_reference_.head(p_) = r;
    row_reference_.tail(p_) = r_next;
    reference_->add(row_reference_);
  }
  const bool chained = have_phi_prev_ && (x.array() == x_next_prev_.array()).all();
  if (!chained) have_s_prev_ = false;
  if (chained) {
    s_.head(q_) = phi_prev_;
    s_.segment(q_, e_) = exogenous;
    s_.segment(l_, n_) = x;
    s_.segment(l_ + n_, m_) = u;
    s_.tail(n_) = x_next;
    // Only the blocks the solve reads, each entry the same product added as in the full outer
    // products: the first l rows of Σ s sᵀ (S_zz, S_zφ, S_zy) and, of Σ s_k s_{k−1}ᵀ, the
    // instruments' block and the [φ; y₊] block.
    add_outer(s0_.topRows(l_), s_.data(), s_.data());  // += s_.head(l) sᵀ
    count_ += 1.0;
    if (have_s_prev_) {
      // s_.tail(q + n) and s_prev_.tail(q + n) start at index l.
      add_outer(s1_.topLeftCorner(l_, l_), s_.data(), s_prev_.data());
      add_outer(s1_.bottomRightCorner(q_ + n_, q_ + n_), s_.data() + l_, s_prev_.data() + l_);
      add_outer(p00_, s_prev_.data(), s_prev_.data());
      add_outer(p11_, s_.data(), s_.data());
      pairs_ += 1.0;
    }
    s_prev_ = s_;
    have_s_prev_ = true;
  }
  phi_prev_.head(n_) = x;
  phi_prev_.tail(m_) = u;
  x_next_prev_ = x_next;
  have_phi_prev_ = true;

  ++model_.samples;
  if (model_.samples >= first_estimate_after_ &&
      (model_.samples - first_estimate_after_) % options_.update_every == 0)
    update();
  return model_.valid;
}

bool InstrumentalIdentifier::solve_plant() {
  rcond_zz_ = 0.0;
  rcond_m_ = 0.0;
  if (count_ < static_cast<double>(q_) + 1.0) return false;
  // 2SLS (2): S_zz = Dz TzᵀTz Dz; X = Tz⁻ᵀ Dz⁻¹ [S_zφ S_zy] (its left q columns give M = XᵀX).
  Eigen::Index active = 0;
  if (!equilibrated_cholesky(s0_.topLeftCorner(l_, l_), true, dz_, tz_, &active)) return false;
  if (active < q_) return false;
  rcond_zz_ = inverse_rcond(tz_, tz_inv_);
  if (!(rcond_zz_ >= options_.min_rcond)) return false;
  for (Eigen::Index j = 0; j < l_; ++j) ones_(j) = dz_(j) > 0.0 ? 1.0 / dz_(j) : 0.0;
  xs_.noalias() = ones_.asDiagonal() * s0_.block(0, l_, l_, q_ + n_);
  detail::assign_product(x_, tz_inv_.transpose(), xs_);
  const auto X = x_.leftCols(q_);
  detail::assign_product(minv_, X.transpose(), X);  // M, factored below
  if (!equilibrated_cholesky(minv_, false, dm_, tm_, nullptr)) return false;
  rcond_m_ = inverse_rcond(tm_, tm_inv_);
  if (!(rcond_m_ >= options_.min_rcond)) return false;
  // M⁻¹ = Dm⁻¹ Tm⁻¹ Tm⁻ᵀ Dm⁻¹; H = M⁻¹ Xᵀ Tz⁻ᵀ Dz⁻¹.
  detail::assign_product(minv_, tm_inv_, tm_inv_.transpose());
  for (Eigen::Index j = 0; j < q_; ++j) {
    minv_.row(j) /= dm_(j);
    minv_.col(j) /= dm_(j);
  }
  detail::assign_product(hz_, X.transpose(), tz_inv_.transpose());
  detail::assign_product(work_, minv_, hz_);
  h_.noalias() = work_ * ones_.asDiagonal();
  detail::assign_product(theta_new_, h_, s0_.block(0, l_ + q_, l_, n_));  // q × n: Θᵀ
  if (!theta_new_.allFinite()) return false;

  // Residuals ε = c w, c = [−Θ I], w = [φ; y₊]: lag-1 autocovariance Γ₁ = c Σ w_k w_{k−1}ᵀ cᵀ.
  c_.leftCols(q_) = -theta_new_.transpose();
  c_.rightCols(n_).setIdentity();
  detail::assign_product(cw_, c_, s1_.bottomRightCorner(q_ + n_, q_ + n_));
  detail::assign_product(g1_, cw_, c_.transpose());
  const double dof1 = std::max(1.0, pairs_ - static_cast<double>(q_));
  // Γ₁ = −A Σ_v, Σ_v = diag(s): s_j by least squares on column j.
  for (Eigen::Index j = 0; j < n_; ++j) {
    const auto a = theta_new_.row(j).head(n_);  // column j of A
    const double aa = a.squaredNorm();
    const double sj = aa > 0.0 ? -a.dot(g1_.col(j)) / (aa * dof1) : 0.0;
    noise_new_(j) = std::max(0.0, sj);
  }
  if (!noise_new_.allFinite()) return false;
  // diag(H P Hᵀ) for P = Σ z_{k−1}z_{k−1}ᵀ, Σ z_k z_{k−1}ᵀ, Σ z_k z_kᵀ over consecutive pairs.
  detail::assign_product(work_, h_, p00_);
  for (Eigen::Index j = 0; j < q_; ++j) d00_(j) = work_.row(j).dot(h_.row(j));
  detail::assign_product(work_, h_, s1_.topLeftCorner(l_, l_));
  for (Eigen::Index j = 0; j < q_; ++j) d10_(j) = work_.row(j).dot(h_.row(j));
  detail::assign_product(work_, h_, p11_);
  for (Eigen::Index j = 0; j < q_; ++j) d11_(j) = work_.row(j).dot(h_.row(j));

  // (3), output i = row i of [A B].
  for (Eigen::Index i = 0; i < n_; ++i) {
    const double a_ii = theta_new_(i, i);
    double off = 0.0;
    for (Eigen::Index j = 0; j < n_; ++j)
      if (j != i) off += theta_new_(j, i) * theta_new_(j, i) * noise_new_(j);
    const double s_i = noise_new_(i);
    for (Eigen::Index j = 0; j < q_; ++j) {
      const double own = d00_(j) - 2.0 * a_ii * d10_(j) + a_ii * a_ii * d11_(j);
      const double var = s_i * std::max(0.0, own) + off * d11_(j);
      const double sd = std::sqrt(std::max(0.0, var));
      if (j < n_) {
        model_.dA(i, j) = multiplier_ * sd;
      } else {
        model_.dB(i, j - n_) = multiplier_ * sd;
      }
    }
  }
  model_.A = theta_new_.topRows(n_).transpose();
  model_.B = theta_new_.bottomRows(m_).transpose();
  noise_var_ = noise_new_;
  return true;
}

void InstrumentalIdentifier::update() {
  ++updates_;
  if (solve_plant()) {
    plant_solved_ = true;
  } else {
    ++failed_solves_;
  }
  if (reference_) {
    if (reference_->solve(static_cast<double>(model_.samples), options_.min_rcond)) {
      model_.F = reference_->theta_t();
      model_.dF = multiplier_ * reference_->stddev();
      reference_solved_ = true;
    } else {
      ++failed_solves_;
    }
  }
  model_.valid = plant_solved_ && reference_solved_;
}

std::unique_ptr<Identifier> make_identifier(const IdentifierOptions& options, Eigen::Index n,
                                            Eigen::Index m, Eigen::Index p,
                                            Eigen::Index exogenous) {
  if (options.estimator == Estimator::kInstrumental)
    return std::make_unique<InstrumentalIdentifier>(options, n, m, p, exogenous);
  return std::make_unique<LeastSquaresIdentifier>(options, n, m, p);
}

}  // namespace scl::sysid
