#include "sysid/instrumental_identifier.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <sstream>
#include <stdexcept>
#include <string>

#include "common/cpu.hpp"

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

// The solve's kernels work on raw column-major storage: every vector operation is elementwise
// and every sum runs in a fixed order, so a wider build gives the same entries.

// Four doubles as one value (GCC/Clang vector extension): elementwise arithmetic, one AVX
// register in the AVX2 build, two SSE2 registers in the default one, the same entries either way.
typedef double Vec4 __attribute__((vector_size(32)));
// Only inside always-inlined functions, so the default build's ABI for a 32-byte vector (-Wpsabi,
// up to the end of InstrumentalKernels) never applies.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wpsabi"
#endif

[[gnu::always_inline]] inline Vec4 load4(const double* p) {
  Vec4 v;
  std::memcpy(&v, p, sizeof v);
  return v;
}

[[gnu::always_inline]] inline void store4(double* p, Vec4 v) { std::memcpy(p, &v, sizeof v); }

// Which terms of Y = X C are known zeros, skipped: X lower (x(i, k) = 0 for k > i) or upper
// (for k < i), C upper (c(k, j) = 0 for k > j) or lower (for k < j).
enum class Zeros { kNone, kXLower, kXUpper, kCUpper, kCLower };

// Y = X C: X is rows × depth (x(i, k) at x[i + k·ldx]), C is depth × cols with c(k, j) at
// c[k·ck + j·cj] (a transposed C by the strides), Y at y[i + j·ldy]. Each entry is summed from 0
// in k order; blocks of 4 rows × 4 columns run in registers, 16 independent sums (a column summed
// in memory term by term waits for every store, and one column alone is one chain of additions).
template <Zeros Z>
[[gnu::always_inline]] inline void small_gemm(double* __restrict y, Eigen::Index ldy,
                                              const double* __restrict x, Eigen::Index ldx,
                                              const double* __restrict c, Eigen::Index ck,
                                              Eigen::Index cj, Eigen::Index rows,
                                              Eigen::Index depth, Eigen::Index cols) {
  // The k range that can hold nonzero terms for rows [i, i + ni) and columns [j, j + nj).
  const auto range = [depth](Eigen::Index i, Eigen::Index ni, Eigen::Index j, Eigen::Index nj,
                             Eigen::Index& k0, Eigen::Index& k1) {
    k0 = 0;
    k1 = depth;
    if (Z == Zeros::kXLower) k1 = std::min(depth, i + ni);
    if (Z == Zeros::kXUpper) k0 = std::min(depth, i);
    if (Z == Zeros::kCUpper) k1 = std::min(depth, j + nj);
    if (Z == Zeros::kCLower) k0 = std::min(depth, j);
  };
  const Eigen::Index rows4 = rows & ~Eigen::Index{3};
  Eigen::Index k0 = 0, k1 = 0;
  Eigen::Index j = 0;
  for (; j + 4 <= cols; j += 4) {
    const double* c0 = c + j * cj;
    for (Eigen::Index i = 0; i < rows4; i += 4) {
      range(i, 4, j, 4, k0, k1);
      Vec4 a0 = {}, a1 = {}, a2 = {}, a3 = {};
      for (Eigen::Index k = k0; k < k1; ++k) {
        const Vec4 xk = load4(x + i + k * ldx);
        const double* ckp = c0 + k * ck;
        a0 += ckp[0] * xk;
        a1 += ckp[cj] * xk;
        a2 += ckp[2 * cj] * xk;
        a3 += ckp[3 * cj] * xk;
      }
      store4(y + i + j * ldy, a0);
      store4(y + i + (j + 1) * ldy, a1);
      store4(y + i + (j + 2) * ldy, a2);
      store4(y + i + (j + 3) * ldy, a3);
    }
    for (Eigen::Index i = rows4; i < rows; ++i) {
      range(i, 1, j, 4, k0, k1);
      double a[4] = {};
      for (Eigen::Index k = k0; k < k1; ++k) {
        const double xk = x[i + k * ldx];
        for (int q = 0; q < 4; ++q) a[q] += c0[k * ck + q * cj] * xk;
      }
      for (int q = 0; q < 4; ++q) y[i + (j + q) * ldy] = a[q];
    }
  }
  for (; j < cols; ++j) {
    const double* c0 = c + j * cj;
    for (Eigen::Index i = 0; i < rows4; i += 4) {
      range(i, 4, j, 1, k0, k1);
      Vec4 a0 = {};
      for (Eigen::Index k = k0; k < k1; ++k) a0 += c0[k * ck] * load4(x + i + k * ldx);
      store4(y + i + j * ldy, a0);
    }
    for (Eigen::Index i = rows4; i < rows; ++i) {
      range(i, 1, j, 1, k0, k1);
      double a = 0.0;
      for (Eigen::Index k = k0; k < k1; ++k) a += c0[k * ck] * x[i + k * ldx];
      y[i + j * ldy] = a;
    }
  }
}

inline double dot(const double* a, const double* b, Eigen::Index n) {
  double s = 0.0;
  for (Eigen::Index i = 0; i < n; ++i) s += a[i] * b[i];
  return s;
}

// Lower L with LLᵀ = D⁻¹ G D⁻¹, D = sqrt(diag G) (Jacobi equilibration, as Regression's Gram
// form), w = D⁻¹, by columns: column j below the diagonal is (g̃_j − Σ_{k<j} L(j, k) L(:, k))
// / L(j, j), four rows at a time. With `allow_zero`, a row of G with zero diagonal (a signal that
// carried no data) gets w = 0 and a unit row in the equilibrated matrix, i.e. it is left
// out. `diag` is workspace of G's size. False if not positive definite.
[[gnu::always_inline]] inline bool equilibrated_cholesky(const Eigen::Ref<const Eigen::MatrixXd>& G,
                                                         bool allow_zero, Eigen::VectorXd& w,
                                                         Eigen::MatrixXd& Lm,
                                                         Eigen::VectorXd& diag,
                                                         Eigen::Index* active) {
  const Eigen::Index q = G.rows();
  Eigen::Index count = 0;
  for (Eigen::Index j = 0; j < q; ++j) {
    const double g = G(j, j);
    if (g > 0.0 && std::isfinite(g)) {
      w(j) = 1.0 / std::sqrt(g);
      ++count;
    } else if (allow_zero && g == 0.0) {
      w(j) = 0.0;
    } else {
      return false;
    }
  }
  if (active != nullptr) *active = count;
  double* l = Lm.data();
  const Eigen::Index ld = Lm.outerStride();
  const double* g = G.data();
  const Eigen::Index lg = G.outerStride();
  double* dd = diag.data();  // 1 − Σ_{k<j} L(i, k)², the pivots to come
  for (Eigen::Index i = 0; i < q; ++i) dd[i] = 1.0;
  for (Eigen::Index j = 0; j < q; ++j) {
    double* lj = l + j * ld;
    for (Eigen::Index i = 0; i < j; ++i) lj[i] = 0.0;
    if (!(dd[j] > 0.0)) return false;
    const double ljj = std::sqrt(dd[j]);
    const double r = 1.0 / ljj;
    lj[j] = ljj;
    const double wj = w[j];
    Eigen::Index i = j + 1;
    for (; i + 4 <= q; i += 4) {
      Vec4 acc = {};
      for (Eigen::Index k = 0; k < j; ++k) acc += l[j + k * ld] * load4(l + i + k * ld);
      const Vec4 gi = wj * load4(g + i + j * lg) * load4(w.data() + i);  // 0 for a row left out
      const Vec4 v = (gi - acc) * r;
      store4(lj + i, v);
      store4(dd + i, load4(dd + i) - v * v);
    }
    for (; i < q; ++i) {
      double acc = 0.0;
      for (Eigen::Index k = 0; k < j; ++k) acc += l[j + k * ld] * l[i + k * ld];
      const double v = (wj * g[i + j * lg] * w[i] - acc) * r;
      lj[i] = v;
      dd[i] -= v * v;
    }
  }
  return Lm.allFinite();
}

// Ti = L⁻ᵀ (upper) by columns, column i = (e_i − Σ_{k<i} L(i, k) Ti(:, k)) / L(i, i), four rows
// at a time; and 1/κ₁(Lᵀ)² (Lᵀ the factor of an equilibrated Gram matrix G̃ = LLᵀ,
// κ(G̃) ≈ κ(Lᵀ)², the criterion of Regression::rcond()).
[[gnu::always_inline]] inline double inverse_rcond(const Eigen::MatrixXd& Lm, Eigen::MatrixXd& Ti) {
  const Eigen::Index q = Lm.rows();
  const double* l = Lm.data();
  const Eigen::Index ll = Lm.outerStride();
  double* t = Ti.data();
  const Eigen::Index lt = Ti.outerStride();
  for (Eigen::Index i = 0; i < q; ++i) {
    const double r = 1.0 / l[i + i * ll];
    double* ti = t + i * lt;
    Eigen::Index a = 0;
    for (; a + 4 <= i; a += 4) {
      Vec4 acc = {};
      for (Eigen::Index k = a; k < i; ++k) acc += l[i + k * ll] * load4(t + a + k * lt);
      store4(ti + a, -acc * r);
    }
    for (; a < i; ++a) {
      double acc = 0.0;
      for (Eigen::Index k = a; k < i; ++k) acc += l[i + k * ll] * t[a + k * lt];
      ti[a] = -acc * r;
    }
    ti[i] = r;
    for (Eigen::Index b = i + 1; b < q; ++b) ti[b] = 0.0;
  }
  double norm_t = 0.0, norm_inv = 0.0;  // ‖Lᵀ‖₁ = max row sum of |L|, ‖Ti‖₁ = max column sum
  for (Eigen::Index i = 0; i < q; ++i) {
    double st = 0.0, si = 0.0;
    for (Eigen::Index k = 0; k <= i; ++k) {
      st += std::abs(l[i + k * ll]);
      si += std::abs(t[k + i * lt]);
    }
    norm_t = std::max(norm_t, st);
    norm_inv = std::max(norm_inv, si);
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
__attribute__((target("avx2"))) void add_outer_avx2(double* dst, Eigen::Index ld, Eigen::Index rows,
                                                    Eigen::Index cols, const double* a,
                                                    const double* b) {
  add_outer_body(dst, ld, rows, cols, a, b);
}
#define SCL_SYSID_AVX2_DISPATCH 1
#else
#define SCL_SYSID_AVX2_DISPATCH 0
#endif

// `wide`: the AVX2 build (the caller's choice, InstrumentalIdentifier::wide_vectors()).
void add_outer(Eigen::Ref<Eigen::MatrixXd> dst, const double* a, const double* b, bool wide) {
  (void)wide;
#if SCL_SYSID_AVX2_DISPATCH
  if (wide) return add_outer_avx2(dst.data(), dst.outerStride(), dst.rows(), dst.cols(), a, b);
#endif
  add_outer_body(dst.data(), dst.outerStride(), dst.rows(), dst.cols(), a, b);
}

}  // namespace

// The whole solve, on raw column-major storage, built twice (default and AVX2, chosen at run
// time by InstrumentalIdentifier::wide_vectors(); the same entries either way: every vector
// operation is elementwise, every sum in a fixed order).
struct InstrumentalKernels {
  // X = Tz⁻ᵀ Dz⁻¹ [S_zφ S_zy] (column c: Σ_k w_k S(k, l + c) · row k of Tz⁻¹, lower triangular
  // once transposed) and M = X_φᵀ X_φ.
  [[gnu::always_inline]] static inline void first_stage(InstrumentalIdentifier& id) {
    const Eigen::Index L = id.l_, Q = id.q_, N = id.n_;
    const double* ti = id.tz_inv_.data();  // upper, zero below the diagonal
    const double* S = id.s0_.data();
    const Eigen::Index ls = id.s0_.outerStride();
    const double* w = id.wz_.data();
    double* xs = id.xs_.data();
    for (Eigen::Index c = 0; c < Q + N; ++c)
      for (Eigen::Index k = 0; k < L; ++k) xs[k + c * L] = w[k] * S[k + (L + c) * ls];
    // X = Tz⁻ᵀ xs and M = X_φᵀ X_φ, from the transposes.
    double* tt = id.tzt_.data();
    for (Eigen::Index k = 0; k < L; ++k)
      for (Eigen::Index i = 0; i < L; ++i) tt[i + k * L] = ti[k + i * L];
    double* X = id.x_.data();
    small_gemm<Zeros::kXLower>(X, L, tt, L, xs, 1, L, L, L, Q + N);
    double* xt = id.xt_.data();
    for (Eigen::Index k = 0; k < L; ++k)
      for (Eigen::Index i = 0; i < Q; ++i) xt[i + k * Q] = X[k + i * L];
    small_gemm<Zeros::kNone>(id.mm_.data(), Q, xt, Q, X, 1, L, Q, L, Q);
  }

  // With M = Dm TmᵀTm Dm (Dm⁻¹ = wm): U = X_φ Dm⁻¹ Tm⁻¹ (UᵀU = I), Y = Tz⁻¹ U and
  // Hᵀ = Dz⁻¹ Y Tm⁻ᵀ Dm⁻¹, i.e. H = M⁻¹ X_φᵀ Tz⁻ᵀ Dz⁻¹ of (2), column j of ht_ = row j of H.
  // Θᵀ = H S_zy. diag(H P Hᵀ) for P11 = S_zz − Σ_runs' first z zᵀ and P00 = S_zz − Σ_runs' last
  // z zᵀ from H S_zz Hᵀ = M⁻¹ (row j of Dm⁻¹Tm⁻¹ squared) less the runs' terms; P10 explicitly.
  // Γ₁ = c W₁ cᵀ, c = [−Θ I], by its blocks.
  [[gnu::always_inline]] static inline void second_stage(InstrumentalIdentifier& id) {
    const Eigen::Index L = id.l_, Q = id.q_, N = id.n_;
    const double* X = id.x_.data();
    const double* tmi = id.tm_inv_.data();  // upper, zero below the diagonal
    const double* wm = id.wm_.data();
    const double* wz = id.wz_.data();
    const double* ti = id.tz_inv_.data();
    double* U = id.u_.data();
    double* Y = id.y_.data();
    double* Ht = id.ht_.data();
    double* C = id.cq_.data();
    for (Eigen::Index j = 0; j < Q; ++j)
      for (Eigen::Index k = 0; k < Q; ++k) C[k + j * Q] = tmi[k + j * Q] * wm[k];
    small_gemm<Zeros::kCUpper>(U, L, X, L, C, 1, Q, L, Q, Q);     // X_φ Dm⁻¹ Tm⁻¹
    small_gemm<Zeros::kXUpper>(Y, L, ti, L, U, 1, L, L, L, Q);    // Tz⁻¹ U
    small_gemm<Zeros::kCLower>(Ht, L, Y, L, tmi, Q, 1, L, Q, Q);  // Y Tm⁻ᵀ
    for (Eigen::Index j = 0; j < Q; ++j)
      for (Eigen::Index i = 0; i < L; ++i) Ht[i + j * L] *= wm[j] * wz[i];
    // Θᵀ = H S_zy (q × n) and Θ (n × q).
    const double* S = id.s0_.data();
    const Eigen::Index ls = id.s0_.outerStride();
    double* th = id.theta_new_.data();
    double* tht = id.theta_.data();
    double* hr = id.hr_.data();  // H, q × l
    for (Eigen::Index k = 0; k < L; ++k)
      for (Eigen::Index i = 0; i < Q; ++i) hr[i + k * Q] = Ht[k + i * L];
    small_gemm<Zeros::kNone>(th, Q, hr, Q, S + (L + Q) * ls, 1, ls, Q, L, N);
    for (Eigen::Index i = 0; i < N; ++i)
      for (Eigen::Index j = 0; j < Q; ++j) tht[i + j * N] = th[j + i * Q];
    // diag(H P Hᵀ).
    double* d00 = id.d00_.data();
    double* d10 = id.d10_.data();
    double* d11 = id.d11_.data();
    for (Eigen::Index j = 0; j < Q; ++j) {
      double mjj = 0.0;
      for (Eigen::Index k = j; k < Q; ++k) mjj += tmi[j + k * Q] * tmi[j + k * Q];
      d00[j] = d11[j] = mjj * wm[j] * wm[j];
    }
    double* V = id.v_.data();
    const auto subtract_runs = [&](const Eigen::MatrixXd& listed, Eigen::Index runs,
                                   const Eigen::MatrixXd& sum, double* dst) {
      if (runs <= InstrumentalIdentifier::kListedRuns) {
        for (Eigen::Index r = 0; r < runs; ++r)
          for (Eigen::Index j = 0; j < Q; ++j) {
            const double p = dot(Ht + j * L, listed.data() + r * L, L);
            dst[j] -= p * p;
          }
        return;
      }
      small_gemm<Zeros::kNone>(V, L, sum.data(), L, Ht, 1, L, L, L, Q);
      for (Eigen::Index j = 0; j < Q; ++j) dst[j] -= dot(Ht + j * L, V + j * L, L);
    };
    subtract_runs(id.starts_, id.runs_started_, id.starts_sum_, d11);
    subtract_runs(id.ends_, id.runs_closed_, id.ends_sum_, d00);
    if (id.have_s_prev_) {  // the open run's last sample
      for (Eigen::Index j = 0; j < Q; ++j) {
        const double p = dot(Ht + j * L, id.s_prev_.data(), L);
        d00[j] -= p * p;
      }
    }
    const double* s1 = id.s1_.data();
    const Eigen::Index l1 = id.s1_.outerStride();
    small_gemm<Zeros::kNone>(V, L, s1, l1, Ht, 1, L, L, L, Q);  // P10 H
    for (Eigen::Index j = 0; j < Q; ++j) d10[j] = dot(Ht + j * L, V + j * L, L);
    // Residuals ε = c w, w = [φ; y₊]: Γ₁ = c W₁ cᵀ, W₁ = Σ w_k w_{k−1}ᵀ (at (l, l) in s1_).
    // cW₁ = W₁'s last n rows − Θ W₁'s first q rows; Γ₁ = (cW₁)'s last n columns − (cW₁)_φ Θᵀ.
    const double* W1 = s1 + L + L * l1;
    double* cw = id.cw_.data();
    double* tw = id.tw_.data();
    small_gemm<Zeros::kNone>(tw, N, tht, N, W1, 1, l1, N, Q, Q + N);
    for (Eigen::Index c = 0; c < Q + N; ++c)
      for (Eigen::Index i = 0; i < N; ++i) cw[i + c * N] = W1[Q + i + c * l1] - tw[i + c * N];
    small_gemm<Zeros::kNone>(tw, N, cw, N, tht, N, 1, N, Q, N);
    double* g1 = id.g1_.data();
    for (Eigen::Index j = 0; j < N; ++j)
      for (Eigen::Index i = 0; i < N; ++i) g1[i + j * N] = cw[i + (Q + j) * N] - tw[i + j * N];
  }

  // The whole solve of (2) and (3); false (the previous estimate kept) as documented at observe.
  [[gnu::always_inline]] static inline bool body(InstrumentalIdentifier& id) {
    id.rcond_zz_ = 0.0;
    id.rcond_m_ = 0.0;
    if (id.count_ < static_cast<double>(id.q_) + 1.0) return false;
    const Eigen::Index L = id.l_, Q = id.q_, N = id.n_;
    // 2SLS (2): S_zz = Dz TzᵀTz Dz (tz_ holds Tzᵀ, lower; tz_inv_ holds Tz⁻¹, upper);
    // X = Tz⁻ᵀ Dz⁻¹ [S_zφ S_zy] (its left q columns give M = XᵀX).
    Eigen::Index active = 0;
    if (!equilibrated_cholesky(id.s0_.topLeftCorner(L, L), true, id.wz_, id.tz_, id.piv_,
                               &active))
      return false;
    if (active < Q) return false;
    id.rcond_zz_ = inverse_rcond(id.tz_, id.tz_inv_);
    if (!(id.rcond_zz_ >= id.options_.min_rcond)) return false;
    first_stage(id);
    if (!equilibrated_cholesky(id.mm_, false, id.wm_, id.tm_, id.piv_, nullptr))
      return false;
    id.rcond_m_ = inverse_rcond(id.tm_, id.tm_inv_);
    if (!(id.rcond_m_ >= id.options_.min_rcond)) return false;
    second_stage(id);
    if (!id.theta_new_.allFinite()) return false;

    // Γ₁ = −A Σ_v, Σ_v = diag(s): s_j by least squares on column j.
    const double dof1 = std::max(1.0, id.pairs_ - static_cast<double>(Q));
    for (Eigen::Index j = 0; j < N; ++j) {
      const auto a = id.theta_new_.row(j).head(N);  // column j of A
      const double aa = a.squaredNorm();
      const double sj = aa > 0.0 ? -a.dot(id.g1_.col(j)) / (aa * dof1) : 0.0;
      id.noise_new_(j) = std::max(0.0, sj);
    }
    if (!id.noise_new_.allFinite()) return false;

    // (3), output i = row i of [A B].
    for (Eigen::Index i = 0; i < N; ++i) {
      const double a_ii = id.theta_new_(i, i);
      double off = 0.0;
      for (Eigen::Index j = 0; j < N; ++j)
        if (j != i) off += id.theta_new_(j, i) * id.theta_new_(j, i) * id.noise_new_(j);
      const double s_i = id.noise_new_(i);
      for (Eigen::Index j = 0; j < Q; ++j) {
        const double own = id.d00_(j) - 2.0 * a_ii * id.d10_(j) + a_ii * a_ii * id.d11_(j);
        const double var = s_i * std::max(0.0, own) + off * id.d11_(j);
        const double sd = std::sqrt(std::max(0.0, var));
        if (j < N) {
          id.model_.dA(i, j) = id.multiplier_ * sd;
        } else {
          id.model_.dB(i, j - N) = id.multiplier_ * sd;
        }
      }
    }
    id.model_.A = id.theta_new_.topRows(N).transpose();
    id.model_.B = id.theta_new_.bottomRows(id.m_).transpose();
    id.noise_var_ = id.noise_new_;
    return true;
  }

#if SCL_SYSID_AVX2_DISPATCH
  __attribute__((target("avx2"))) static bool body_avx2(InstrumentalIdentifier& id) {
    return body(id);
  }
#endif

  static bool run(InstrumentalIdentifier& id) {
#if SCL_SYSID_AVX2_DISPATCH
    if (id.wide_) return body_avx2(id);
#endif
    return body(id);
  }
};
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif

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
      starts_(l_, kListedRuns),
      ends_(l_, kListedRuns),
      starts_sum_(l_, l_),
      ends_sum_(l_, l_),
      s_(d_),
      s_prev_(d_),
      phi_prev_(q_),
      x_next_prev_(n),
      tz_(l_, l_),
      tz_inv_(l_, l_),
      x_(l_, q_ + n),
      mm_(q_, q_),
      tm_(q_, q_),
      tm_inv_(q_, q_),
      u_(l_, q_),
      y_(l_, q_),
      ht_(l_, q_),
      v_(l_, q_),
      theta_new_(q_, n),
      theta_(n, q_),
      cw_(n, q_ + n),
      g1_(n, n),
      xs_(l_, q_ + n),
      tzt_(l_, l_),
      xt_(q_, l_),
      hr_(q_, l_),
      cq_(q_, q_),
      tw_(n, q_ + n),
      wz_(l_),
      wm_(q_),
      d00_(q_),
      d10_(q_),
      d11_(q_),
      piv_(l_),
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
  starts_sum_.setZero();
  ends_sum_.setZero();
  runs_started_ = 0;
  runs_closed_ = 0;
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

// The chained sample in s_ starts a run: its instruments are in S_zz but not in P11.
void InstrumentalIdentifier::open_run() {
  const auto z = s_.head(l_);
  if (runs_started_ < kListedRuns) starts_.col(runs_started_) = z;
  add_outer(starts_sum_, z.data(), z.data(), wide_);
  ++runs_started_;
  have_s_prev_ = true;
}

// The run whose last sample is s_prev_ ends: that sample's instruments are in S_zz but not in P00.
void InstrumentalIdentifier::close_run() {
  if (!have_s_prev_) return;
  const auto z = s_prev_.head(l_);
  if (runs_closed_ < kListedRuns) ends_.col(runs_closed_) = z;
  add_outer(ends_sum_, z.data(), z.data(), wide_);
  ++runs_closed_;
  have_s_prev_ = false;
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
    close_run();
    return model_.valid;
  }
  if (reference_) {
    row_reference_.head(p_) = r;
    row_reference_.tail(p_) = r_next;
    reference_->add(row_reference_);
  }
  const bool chained = have_phi_prev_ && (x.array() == x_next_prev_.array()).all();
  if (!chained) close_run();
  if (chained) {
    s_.head(q_) = phi_prev_;
    s_.segment(q_, e_) = exogenous;
    s_.segment(l_, n_) = x;
    s_.segment(l_ + n_, m_) = u;
    s_.tail(n_) = x_next;
    // Only the blocks the solve reads: the first l rows of Σ s sᵀ (S_zz, S_zφ, S_zy) and, of
    // Σ s_k s_{k−1}ᵀ, the instruments' block and the [φ; y₊] block.
    add_outer(s0_.topRows(l_), s_.data(), s_.data(), wide_);  // += s_.head(l) sᵀ
    count_ += 1.0;
    if (have_s_prev_) {
      // s_.tail(q + n) and s_prev_.tail(q + n) start at index l.
      add_outer(s1_.topLeftCorner(l_, l_), s_.data(), s_prev_.data(), wide_);
      add_outer(s1_.bottomRightCorner(q_ + n_, q_ + n_), s_.data() + l_, s_prev_.data() + l_,
                wide_);
      pairs_ += 1.0;
    } else {
      open_run();
    }
    s_prev_ = s_;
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

bool InstrumentalIdentifier::avx2_available() {
#if SCL_SYSID_AVX2_DISPATCH
  return cpu_has_avx2();
#else
  return false;
#endif
}

bool InstrumentalIdentifier::solve_plant() { return InstrumentalKernels::run(*this); }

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
