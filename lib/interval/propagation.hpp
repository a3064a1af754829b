#pragma once
// Sound interval propagation of an uncertain discrete LTI model under linear policies with
// saturation (SPEC §6; thesis §5.3.3 and App. A; Mannucci et al. 2018), for the SHERPA filter.
//
// Notation. Interval vectors are (mid, rad) pairs, rad >= 0: X ∈ [c ± r]. The model is
// X+ = T X + B u, T = Tc + ΔT, B = Bc + ΔB, |ΔT| <= Tr, |ΔB| <= Br (IntervalModel). A policy is
// u = sat(v), v = e − K X, e ∈ [e_mid ± e_rad] (a fresh e each step), sat the elementwise clamp
// to [u_lo, u_hi]. |·|, <= and products of nonnegative quantities are elementwise.
//
// ENCLOSURE (exact arithmetic). Row k of v lies in [p_k ± q_k], p = e_mid − K c,
// q = e_rad + |K| r. Let L be the rows with [p ± q] ⊆ [u_lo, u_hi] (there u = v for every X and e
// in their boxes) and S the others, where sat is monotone, so u_k ∈ [a_k, b_k] =
// [sat(p_k − q_k), sat(p_k + q_k)] ⊆ [w_k ± s_k] (a point at the bound if the row is entirely
// beyond it). With Mc = Tc − Bc_L K_L (a point matrix), exactly
//   X+ = Tc X + Bc u + ΔT X + ΔB u
//      = Mc X + Bc_L e_L + Bc_S u_S + ΔT X + ΔB u                      (u_L = e_L − K_L X)
//      = [Mc c + Bc_L e_mid_L + Bc_S w_S]                               =: mid'
//        + Mc (X − c) + Bc_L (e_L − e_mid_L) + Bc_S (u_S − w_S) + ΔT X + ΔB u,
// and the second line is bounded by
//   rad' = |Mc| r + |Bc_L| e_rad_L + |Bc_S| s_S + Tr (|c| + r) + Br μ,
// μ_k >= max |u_k| (μ_k = |p_k| + q_k on L, max(|a_k|, |b_k|) on S). The nominal closed loop
// Mc keeps the dependency between X and u = −K X; the uncertain part ΔB u is bounded through the
// input interval. This radius is never larger than the decoupled one of SPEC §6 (the same with
// |Mc| r + |Bc_L| e_rad_L replaced by |Tc| r + |Bc_L| q_L >= it), nor than the closed-loop form
// with M = T − B_L K_L as an interval matrix of radius Tr + Br_L |K_L| (which bounds ΔB_L v_L by
// Br_L (|K_L| (|c| + r) + |e_mid_L| + e_rad_L) >= Br_L (|p_L| + q_L)). The decoupled step()
// (caller-given input box) is the case L = ∅, Mc = Tc, [w ± s] = the given box. By induction every
// trajectory of every model in the bounds (a different one each step allowed), every initial state
// in the initial box and every excitation sequence in its interval stays in the enclosures.
//
// SOUNDNESS IN FLOATING POINT. Model: IEEE binary64, round to nearest (checked at every call),
// gradual underflow, no overflow; u = 2⁻⁵³, η₀ = 2⁻¹⁰⁷⁵. Facts used:
//  (F1) a sum of N products of floats, evaluated in any order, with or without FMA, is within
//       γ_N Σ|a_i b_i| + 2Nη₀ of its exact value, γ_N = Nu/(1 − Nu) (Higham, Accuracy and
//       Stability of Numerical Algorithms, 2nd ed., §3.1, plus the underflow term of §2.1); on
//       nonnegative data the computed value is >= (1 − γ_N) times the exact one minus 2Nη₀;
//  (F2) a single operation ŷ = fl(y) satisfies next_down(ŷ) <= y <= next_up(ŷ);
//  (F3) abs, min, max, negation and comparisons are exact.
// Constants (RoundingConstants): k = 2nx + 3m + 8 exceeds the number of terms of every sum below,
// γ = γ_k >= 13u, φ = fl(1 + 4γ), ψ = fl(8γ), η = 1e-300 k. Steps of the proof:
//  1. Input rows. p̂ = fl(e_mid − K c) is within γP + ν of p, P = |e_mid| + |K||c| (F1);
//     d̂ = fl(fl(φ fl(q) + ψ fl(P)) + η) >= q + γP + ν (F1: the computed q, P are >= (1 − γ)
//     times the exact ones, and φ(1 − γ)(1 − u)³ >= 1, ψ(1 − γ)(1 − u)³ >= γ);
//     [lo, hi] = [next_down(fl(p̂ − d̂)), next_up(fl(p̂ + d̂))] contains v rigorously (F2). L, a, b
//     and μ = max(|lo|, |hi|) or max(|a|, |b|) are exact from lo, hi (F3); w = fl(a/2 + b/2),
//     s = max(next_up(fl(b − w)), next_up(fl(w − a))) give [w ± s] ⊇ [a, b] (F2).
//  2. Mĉ = fl(Tc − Bc_L K_L) has |Mĉ − Mc| <= γĀ + ν, Ā = |Tc| + |Bc_L||K_L| (F1), so X+ has the
//     exact decomposition above with Mĉ for Mc plus (Mc − Mĉ) X, bounded by (γĀ + ν)(|c| + r).
//  3. m̂ = fl(Mĉ c + Bc ω) (ω = e_mid on L, w on S) is within γ(|Mĉ||c| + |Bc||ω|) + ν of its
//     exact value (F1), and |Mĉ| <= (1 + γ)Ā + ν. Collecting 1–3 (ρ = e_rad on L, s on S):
//       |X+ − m̂| <= R := |Mĉ| r + (Tr + 3γĀ)(|c| + r) + |Bc| ρ + Br μ + γ|Bc| (|ω| + ρ) + ν'.
//  4. The code evaluates rad' = fl(A1 r + A2 ĉr + A3 ρ + A4 μ + A5 α) then adds
//     η (1 + Σĉr + Σμ + Σα), where ĉr = fl(|c| + r), α = fl(|ω| + ρ), A1 = fl(φ|Mĉ|),
//     A2 = fl(fl(φTr) + fl(ψ fl(Ā))), A3 = fl(φ|Bc|), A4 = fl(φBr), A5 = fl(ψ|Bc|). Each Ai is
//     >= (1 + 2γ) times its coefficient in R (minus underflow), because (1 − u)³φ >= 1 + 2γ and
//     (1 − γ)(1 − u)²ψ >= 3γ(1 + 2γ); the sum and the roundings of ĉr, α (and of μ in step())
//     and of the final addition lose at most a factor (1 − γ)(1 − u)³, and
//     (1 + 2γ)(1 − γ)(1 − u)³ >= 1 since γ >= 13u. Every underflow term (ν, ν' and those of the
//     Ai) is below 2⁻¹⁰⁶⁵ k (1 + ‖|c| + r‖₁ + ‖μ‖₁ + ‖α‖₁), which the η term exceeds by a factor
//     of more than 10²⁰.
// Hence, for finite outputs, [m̂ ± rad'] contains X+ in exact real arithmetic: the enclosures are
// sound under rounding. Every margin above has slack of at least γ/2; the inflation costs a
// relative ~8γ ≈ 2e-14 (nx = 8, m = 3) of the magnitudes per step. An overflow shows up as an
// infinite or NaN entry; treat such an enclosure as unbounded. -ffast-math, x87 excess precision
// and a changed rounding mode void the argument (the first two are rejected at compile time, the
// last throws). Compare enclosures with other bounds through inf()/sup() (F2), not fl(mid ± rad).
//
// ZONOTOPES (project_zonotope; Girard, HSCC 2005; Althoff, Stursberg, Buss, CDC 2007). The box
// [c ± r] forgets how the coordinates of X depend on each other, and |Mc| r re-wraps it in a box
// every step: where the closed loop rotates or shears the state (|Mc| has spectral radius above
// Mc's), the boxes grow even though the true sets shrink (the wrapping effect). A zonotope
//   Z = { c + G ξ + diag(b) ζ : ξ ∈ [−1, 1]^g, ζ ∈ [−1, 1]^nx },  G: nx x g, b >= 0,
// maps through a point matrix exactly. Its interval hull is [c ± h], h = |G| 1 + b. The model,
// the policy and the saturation are those of the boxes above; one step from X ∈ Z is, exactly,
// with the same L, S, Mc, ω, ρ, μ as above (now computed from Z),
//   X+ = [Mc c + Bc ω] + Σ_j (Mc G_j) ξ_j + Σ_i (Mc_i b_i) ζ_i + Σ_k (Bc_k ρ_k) η_k + E,
//   |E| = |ΔT X + ΔB u| <= Tr (|c| + h) + Br μ,      η_k ∈ [−1, 1]: e_k (L) or u_k (S), fresh,
// because on L the input is u_k = e_k − K_k X, affine in (ξ, ζ) with the dependency kept by Mc,
// and on S u_k ∈ [w_k ± s_k] as for the boxes. The presaturation interval of row k is the exact
// range of that affine form, [p_k ± q_k], q_k = e_rad_k + Σ_j |K_k G_j| + |K_k| b (never wider
// than the box's e_rad_k + |K_k| h). So the successor is the zonotope with centre Mc c + Bc ω,
// generators [Mc G, Mc diag(b), Bc diag(ρ)] and box part E's bound: every trajectory of every
// model in the bounds (a different one each step allowed) and every excitation sequence stays in
// it. Order reduction (Girard's): when more than g_max = order·nx generators result, the
// surplus with the smallest ‖G_j‖₁ − ‖G_j‖∞ are replaced by their box Σ |G_j| (a superset, with
// the same hull), so a step costs O(nx² g_max) whatever the horizon, and the hull never grows
// by a reduction.
// Rounding (same model and facts; γ_z, φ_z, ψ_z, η_z: the constants above for k_z = k + g_max +
// 2nx + m terms, more than any zonotope sum has; κ_z = fl(1 + 2γ_z)):
//  Z1. Presaturation: p̂ as in step 1; with V̂_kj = fl(K_k G_j) (|V̂ − V| <= γ|K_k||G_j| + ν),
//      Q = e_rad + Σ_j |V̂_kj| + |K_k| b and W = |e_mid| + |K_k| (|c| + ĥ), the spread
//      d̂ = fl(fl(φ_z fl(Q) + ψ_z fl(W)) + η_z) >= q + γ(P + |K_k| |G| 1) + ν' as in step 1.
//  Z2. Ĝ'_j = fl(Mĉ G_j) is within γ|Mĉ||G_j| + ν of Mĉ G_j, fl(Mĉ_i b_i) within u|Mĉ_i| b_i,
//      fl(Bc_k ρ_k) within u|Bc_k| ρ_k, and ĉ' = fl(Mĉ c + Bc ω) as in step 3. With
//      |Mĉ| <= (1 + γ)Ā + ν the errors and (Mc − Mĉ)X (step 2) sum to at most
//      (2γ + γ²) Ā (|c| + h) + γ|Bc| (|ω| + ρ) + ν'', so the box part
//        b̂' = fl(A2 ĉh + A4 μ + A5 α) + η (1 + Σĉh + Σμ + Σα),   ĉh = fl(|c| + ĥ),
//      step 4's formula without its A1 and A3 terms (they became the exact generators), covers
//      E and every rounding error (A2 covers 3γĀ, A5 covers 8γ|Bc|, step 4's argument).
//  Z3. The reduction adds fl(κ_z S_i), S_i = fl(Σ_boxed |Ĝ'_ij|) (>= the exact sum: κ_z(1 − u)
//      (1 − γ_z) >= 1), to b̂' with next_up(fl(·+·)) (F2). The hull is
//      ĥ_i = next_up(fl(κ_z fl(Σ_j |Ĝ_ij|)) + b̂_i) >= the exact h_i (equal to b̂ without
//      generators), and it is what the checks, ĉh and W use.
// Hence every hull [ĉ ± ĥ] of project_zonotope() contains X_j in exact arithmetic, like the
// boxes. The hull is not always inside project()'s box: the two take rounding margins in
// different places (of relative size ~γ), and with saturation the two may split L and S
// differently; tests/interval measure where it is narrower.
#include <Eigen/Core>
#include <algorithm>
#include <cfenv>
#include <cfloat>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <functional>
#include <limits>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

#include "interval/interval_model.hpp"

#if defined(__FAST_MATH__)
#error "scl::interval: the enclosures are proven for IEEE arithmetic; do not build with -ffast-math"
#endif
#if !defined(FLT_EVAL_METHOD) || FLT_EVAL_METHOD != 0
#error "scl::interval: needs FLT_EVAL_METHOD == 0 (no excess precision, e.g. SSE2 rather than x87)"
#endif

// The AVX2 build of the run-time-size enclosure loop (Propagator::wide_vectors): GCC or Clang
// on x86-64 when the translation unit itself is not built for AVX2 already.
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__)) && !defined(__AVX2__)
#define SCL_INTERVAL_AVX2_DISPATCH 1
#else
#define SCL_INTERVAL_AVX2_DISPATCH 0
#endif
#if SCL_INTERVAL_AVX2_DISPATCH
#include <immintrin.h>
#endif

namespace scl::interval {

static_assert(std::numeric_limits<double>::is_iec559, "scl::interval needs IEEE binary64");

/// The next double above / below x (fact F2 in the header comment).
inline double next_up(double x) {
  // std::nextafter(x, +inf) without the libm call (it dominated the projection's profile):
  // IEEE binary64 values are ordered like their sign-magnitude bit patterns, so for finite
  // nonzero x the next value up is one pattern further from zero (x > 0) or closer (x < 0).
  std::uint64_t b;
  std::memcpy(&b, &x, sizeof b);
  const std::uint64_t mag = b & 0x7fffffffffffffffULL;
  if (mag - 1 < 0x7fefffffffffffffULL) {  // finite and nonzero (one compare, mostly taken)
    b += (b >> 63) != 0 ? ~std::uint64_t{0} : std::uint64_t{1};
    std::memcpy(&x, &b, sizeof x);
    return x;
  }
  if (mag == 0) return std::numeric_limits<double>::denorm_min();      // ±0
  if (x == -std::numeric_limits<double>::infinity()) return -std::numeric_limits<double>::max();
  return x;  // NaN, +inf
}
inline double next_down(double x) { return -next_up(-x); }

/// Rigorous ends of [mid ± rad]: inf(mid, rad) <= mid − rad and sup(mid, rad) >= mid + rad in
/// exact arithmetic (fl(mid − rad) alone may lie half an ulp inside).
inline double inf(double mid, double rad) { return next_down(mid - rad); }
inline double sup(double mid, double rad) { return next_up(mid + rad); }

/// Whether [mid ± rad] ⊆ [lo, hi] holds for sure (rigorous ends; false on NaN).
inline bool box_inside(const Eigen::Ref<const Eigen::VectorXd>& mid,
                       const Eigen::Ref<const Eigen::VectorXd>& rad,
                       const Eigen::Ref<const Eigen::VectorXd>& lo,
                       const Eigen::Ref<const Eigen::VectorXd>& hi) {
  for (Eigen::Index i = 0; i < mid.size(); ++i)
    if (!(inf(mid(i), rad(i)) >= lo(i) && sup(mid(i), rad(i)) <= hi(i))) return false;
  return true;
}

/// Constants of the rounding-error bound (header comment, "Soundness in floating point").
struct RoundingConstants {
  int k{0};           ///< 2 nx + 3 m + 8: more than the terms of any sum in one step
  double gamma{0.0};  ///< γ_k = k u / (1 − k u), u = 2⁻⁵³
  double phi{1.0};    ///< fl(1 + 4γ): relative inflation of every radius coefficient
  double psi{0.0};    ///< fl(8γ): weight of the magnitudes that bound rounding errors
  double eta{0.0};    ///< 1e-300 k: absolute term covering underflow
};
/// @throws std::invalid_argument if nx < 0, m < 0 or the sizes are absurd (k u >= 1e-3).
RoundingConstants rounding_constants(Eigen::Index nx, Eigen::Index m);
/// The same constants for sums of fewer than k terms (rounding_constants(nx, m) is
/// k = 2 nx + 3 m + 8). @throws std::invalid_argument if k < 1 or k u >= 1e-3.
RoundingConstants rounding_constants_for_terms(double k);

/// Interval projections of one uncertain model: an immutable model (set_model, set_bounds) and a
/// workspace sized once. step(), policy_input() and project() do not allocate; project() is not
/// reentrant (one Propagator per thread). Pass plain contiguous vectors and matrices: an
/// Eigen::Ref of a strided expression is copied by the caller before the call.
class Propagator {
 public:
  /// Workspace for nx states, m inputs and projections of up to max_horizon steps. No model yet;
  /// no saturation (bounds ±inf).
  /// With zonotope_order >= 1 also a workspace for project_zonotope(), which keeps
  /// zonotope_order·nx generators (besides the nx of the box part) after each step.
  /// @throws std::invalid_argument if nx < 1, m < 0, max_horizon < 0 or zonotope_order < 0.
  Propagator(Eigen::Index nx, Eigen::Index m, Eigen::Index max_horizon, int zonotope_order = 0);

  /// Caches |Tc|, |Bc| and the inflated radius coefficients; may allocate.
  /// @throws std::invalid_argument on wrong shapes, non-finite entries or negative radii.
  void set_model(const IntervalModel& model);
  /// Saturation bounds (±inf allowed). @throws std::invalid_argument on wrong sizes, NaN,
  /// u_lo > u_hi, u_lo = +inf or u_hi = −inf.
  void set_bounds(const Eigen::VectorXd& u_lo, const Eigen::VectorXd& u_hi);

  /// One step with an interval input u ∈ [u_mid ± u_rad] (already saturated by the caller):
  /// the decoupled enclosure. Outputs must not overlap inputs. Does not allocate.
  /// @throws std::invalid_argument on wrong sizes, negative radii or overlapping outputs,
  /// std::logic_error without a model or in a non-default rounding mode.
  void step(const Eigen::Ref<const Eigen::VectorXd>& x_mid,
            const Eigen::Ref<const Eigen::VectorXd>& x_rad,
            const Eigen::Ref<const Eigen::VectorXd>& u_mid,
            const Eigen::Ref<const Eigen::VectorXd>& u_rad, Eigen::Ref<Eigen::VectorXd> out_mid,
            Eigen::Ref<Eigen::VectorXd> out_rad) const;

  /// The saturated input box of the policy (K: m x nx, e ∈ [e_mid ± e_rad]) over the state box,
  /// every row independently: u_k ∈ [u_mid_k ± u_rad_k] for every X and e (rigorous). With step()
  /// this is the decoupled propagation of SPEC §6. Does not allocate. @throws as step().
  void policy_input(const Eigen::Ref<const Eigen::MatrixXd>& K,
                    const Eigen::Ref<const Eigen::VectorXd>& e_mid,
                    const Eigen::Ref<const Eigen::VectorXd>& e_rad,
                    const Eigen::Ref<const Eigen::VectorXd>& x_mid,
                    const Eigen::Ref<const Eigen::VectorXd>& x_rad,
                    Eigen::Ref<Eigen::VectorXd> u_mid, Eigen::Ref<Eigen::VectorXd> u_rad) const;

  /// Projects the policy (K: m x nx, e_mid, e_rad) from [x_mid ± x_rad] for `horizon` steps with
  /// the closed-loop enclosure; after each step j (1..horizon) calls visit(j, mid, rad) (arguments
  /// convertible from const Eigen::Ref<const Eigen::VectorXd>&) with the enclosure of X_j and
  /// stops early if visit returns false (a visit returning void never stops). Returns the number
  /// of steps computed (the j at which visit stopped, else horizon); the enclosures stay
  /// available through mid(j), rad(j). Does not allocate.
  /// @throws std::invalid_argument on wrong sizes, negative radii or horizon outside
  /// [0, max_horizon], std::logic_error without a model or in a non-default rounding mode.
  template <class Visit>
  int project(const Eigen::Ref<const Eigen::MatrixXd>& K,
              const Eigen::Ref<const Eigen::VectorXd>& e_mid,
              const Eigen::Ref<const Eigen::VectorXd>& e_rad,
              const Eigen::Ref<const Eigen::VectorXd>& x_mid,
              const Eigen::Ref<const Eigen::VectorXd>& x_rad, int horizon, Visit&& visit);

  /// project() with zonotopes instead of boxes ("ZONOTOPES" in the header comment): the same
  /// arguments and visits, but visit(j, mid, rad) sees the interval hull [mid ± rad] of the
  /// zonotope enclosing X_j (rigorous: it contains X_j in exact arithmetic), and mid(j), rad(j)
  /// hold the hulls afterwards. The initial zonotope is the box [x_mid ± x_rad]. Does not
  /// allocate. @throws as project(), and std::logic_error without a zonotope workspace.
  template <class Visit>
  int project_zonotope(const Eigen::Ref<const Eigen::MatrixXd>& K,
                       const Eigen::Ref<const Eigen::VectorXd>& e_mid,
                       const Eigen::Ref<const Eigen::VectorXd>& e_rad,
                       const Eigen::Ref<const Eigen::VectorXd>& x_mid,
                       const Eigen::Ref<const Eigen::VectorXd>& x_rad, int horizon, Visit&& visit);

  Eigen::Index nx() const { return nx_; }
  Eigen::Index m() const { return m_; }
  Eigen::Index max_horizon() const { return max_horizon_; }
  bool has_model() const { return has_model_; }
  const IntervalModel& model() const { return model_; }
  const Eigen::VectorXd& u_lo() const { return u_lo_; }
  const Eigen::VectorXd& u_hi() const { return u_hi_; }
  const RoundingConstants& rounding() const { return rc_; }
  /// Enclosure of X_j from the last project(), j = 0 (the initial box) .. steps computed.
  Eigen::MatrixXd::ConstColXpr mid(Eigen::Index j) const { return tube_mid_.col(j); }
  Eigen::MatrixXd::ConstColXpr rad(Eigen::Index j) const { return tube_rad_.col(j); }
  /// Times the last project() computed closed-loop matrices Mĉ, A1, A2. They are cached per gain
  /// (bit pattern of K) and set L of unsaturated rows until the next set_model(), for up to
  /// kGainSlots gains and kLoopSlots (gain, L) pairs (least recently used replaced); L = ∅ needs
  /// none (Mĉ = Tc). A cached matrix is the one a rebuild would give, bit for bit.
  int last_rebuilds() const { return last_rebuilds_; }
  /// Steps of the last project() at which L differed from the step before (the first step
  /// counts): how often saturation switched the closed loop, cached or not.
  int last_switches() const { return last_switches_; }
  /// zonotope_order of the constructor; generators kept after a zonotope step (order·nx).
  int zonotope_order() const { return z_order_; }
  Eigen::Index max_generators() const { return z_gmax_; }
  /// Generators of the last zonotope of the last project_zonotope() (besides the box part), and
  /// the steps at which it reduced the order.
  Eigen::Index last_generators() const { return z_g_; }
  int last_reductions() const { return last_reductions_; }

  /// Whether the run-time-size enclosure loop (nx > 8, e.g. the quadrotor's 14) runs its AVX2
  /// build: the same IEEE operations on each entry in the same order, four entries per
  /// instruction instead of two, so the enclosures are bit for bit those of the SSE2 build (no
  /// fused multiply-add: the target is avx2 alone). On by default where the CPU has AVX2.
  bool wide_vectors() const { return wide_; }
  /// Turns the AVX2 build off (or back on, if the CPU has it), e.g. to compare the two.
  void set_wide_vectors(bool on) { wide_ = on && avx2_available(); }
  /// Whether this CPU (and OS) runs AVX2 code and this build has the AVX2 loop.
  static bool avx2_available();

  static constexpr int kGainSlots = 16;  ///< gains whose |K| and closed loops are cached
  static constexpr int kLoopSlots = 32;  ///< cached (gain, L) closed loops

 private:
  struct InputRow {
    double mid, rad;  ///< ω, ρ: the box of e_k (rows in L) or of u_k (rows in S)
    double mag;       ///< μ >= max |u_k|
    double abs;       ///< α = fl(|ω| + ρ)
  };

  void require_ready(const char* where) const;
  void check_state(const char* where, const Eigen::Ref<const Eigen::VectorXd>& x_mid,
                   const Eigen::Ref<const Eigen::VectorXd>& x_rad) const;
  void check_policy(const char* where, const Eigen::Ref<const Eigen::MatrixXd>& K,
                    const Eigen::Ref<const Eigen::VectorXd>& e_mid,
                    const Eigen::Ref<const Eigen::VectorXd>& e_rad) const;
  /// A gain seen by project(): K (its bits identify it) and, for m <= 4, K and |K| padded.
  struct GainSlot {
    std::uint64_t id{0};  ///< 0: empty; otherwise unique over the Propagator's life
    std::uint64_t hash{0}, used{0};
    Eigen::MatrixXd K;
    Eigen::MatrixXd K4, absK4;  ///< 4 x nx, K and |K| padded with zero rows (m <= 4)
  };
  /// Mĉ, A1, A2 of one gain and one set L (bit k: row k in L).
  struct LoopSlot {
    std::uint64_t gain{0};  ///< GainSlot::id; 0: empty
    std::uint64_t mask{0}, used{0};
    Eigen::MatrixXd Mc, A1, A2;
  };
  struct LoopRef {
    const Eigen::MatrixXd *Mc, *A1, *A2;
  };

  /// Rigorous [lo, hi] ∋ e_k − K_k X for every X ∈ [c ± r], e_k ∈ [em ± er] (proof step 1);
  /// kr[j * ks] = K(k, j).
  void presaturation(const double* kr, Eigen::Index ks, double em, double er, const double* c,
                     const double* r, double* lo, double* hi) const;
  /// presaturation for every row k of gain g at once (the rows' sums run side by side in SIMD
  /// lanes for m <= 4; for m = 3, 4 in one AVX2 register with wide_vectors()): the same sums in
  /// the same order per row. M = m_ (1..4) or 0.
  template <int M>
  void presaturation_rows(const GainSlot& g, const double* em, const double* er, const double* c,
                          const double* r, double* lo, double* hi) const;
#if SCL_INTERVAL_AVX2_DISPATCH
  /// presaturation_rows<M> for M = 3 or 4 with the rows in the four lanes of one AVX2 register:
  /// each row's sums the same, in the same order (used with wide_vectors()).
  template <int M>
  __attribute__((target("avx2"))) void presaturation_rows_avx2(
      const GainSlot& g, const double* em, const double* er, const double* c, const double* r,
      double* lo, double* hi) const;
#endif
  /// rows_ from the presaturation ranges [los, his]: ω, ρ, μ, α of each row, in L (bit set in
  /// the returned mask) or in S (proof step 1).
  std::uint64_t input_rows(const Eigen::Ref<const Eigen::VectorXd>& e_mid,
                           const Eigen::Ref<const Eigen::VectorXd>& e_rad, const double* los,
                           const double* his);
  /// The slot of K (inserted, least recently used replaced, if new). Does not allocate.
  GainSlot& gain_slot(const Eigen::Ref<const Eigen::MatrixXd>& K);
  /// The closed loop of gain g for the set L = mask (computed if not cached).
  LoopRef closed_loop(const GainSlot& g, std::uint64_t mask);
  /// [w ± s] ⊇ [a, b] = [sat(lo), sat(hi)] on row k.
  void saturated_box(Eigen::Index k, double lo, double hi, double* a, double* b, double* w,
                     double* s) const;
  /// Mĉ, A1, A2 of gain g for L = mask, into out (proof steps 2 and 4).
  void rebuild(const GainSlot& g, std::uint64_t mask, LoopSlot* out) const;
  template <int N>
  void rebuild_columns(const GainSlot& g, std::uint64_t mask, LoopSlot* out) const;
#if SCL_INTERVAL_AVX2_DISPATCH
  /// rebuild() for run-time sizes, compiled for AVX2 (wide_vectors()): the same entries.
  __attribute__((target("avx2"))) void rebuild_avx2(const GainSlot& g, std::uint64_t mask,
                                                    LoopSlot* out) const;
#endif
  /// m̂ and rad' from the box [c ± r], the closed-loop matrices and the input rows (proof 3–4).
  /// Not inlined into project(): inlined, it pushed presaturation_rows, input_rows and the
  /// visits out of project() (callgrind, msd/safe_curriculum: Sherpa::filter +13 %).
  template <class Inputs>
  __attribute__((noinline)) void enclose(const Eigen::MatrixXd& Mc, const Eigen::MatrixXd& A1, const Eigen::MatrixXd& A2,
               const Eigen::Ref<const Eigen::VectorXd>& c,
               const Eigen::Ref<const Eigen::VectorXd>& r, const Inputs& input,
               Eigen::Ref<Eigen::VectorXd> out_mid, Eigen::Ref<Eigen::VectorXd> out_rad) const;
  /// enclose() for run-time nx (above 8): the loop of enclose_loop_body, compiled for SSE2 and,
  /// where the CPU has it, for AVX2 (wide_vectors()).
  template <class Inputs>
  void enclose_loop(const Eigen::MatrixXd& Mc, const Eigen::MatrixXd& A1, const Eigen::MatrixXd& A2,
                    const double* c, const double* r, const Inputs& input, double* out_mid,
                    double* out_rad) const;
#if SCL_INTERVAL_AVX2_DISPATCH
  template <class Inputs>
  __attribute__((target("avx2"))) void enclose_loop_avx2(
      const Eigen::MatrixXd& Mc, const Eigen::MatrixXd& A1, const Eigen::MatrixXd& A2,
      const double* c, const double* r, const Inputs& input, double* out_mid,
      double* out_rad) const;
  /// The AVX2 enclosure with every row's two sums in registers: C full groups of four rows and a
  /// tail of T (0..3) rows, nx_ == 4 C + T. Each entry's operations and their order are those of
  /// enclose_loop_body, so the results are bit for bit the same.
  template <int C, int T, class Inputs>
  __attribute__((target("avx2"))) void enclose_registers(
      const Eigen::MatrixXd& Mc, const Eigen::MatrixXd& A1, const Eigen::MatrixXd& A2,
      const double* c, const double* r, const Inputs& input, double* out_mid,
      double* out_rad) const;
#endif
  /// N > 0: nx_ == N at compile time (the loop's trip counts constant); N == 0: nx_.
  template <int N, class Inputs>
  __attribute__((always_inline)) inline void enclose_loop_body(
      const Eigen::MatrixXd& Mc, const Eigen::MatrixXd& A1, const Eigen::MatrixXd& A2,
      const double* c, const double* r, const Inputs& input, double* out_mid,
      double* out_rad) const;
  template <int N, class Inputs>
  void enclose_fixed(const Eigen::MatrixXd& Mc, const Eigen::MatrixXd& A1, const Eigen::MatrixXd& A2,
                     const Eigen::Ref<const Eigen::VectorXd>& c,
                     const Eigen::Ref<const Eigen::VectorXd>& r, const Inputs& input,
                     Eigen::Ref<Eigen::VectorXd> out_mid, Eigen::Ref<Eigen::VectorXd> out_rad) const;

  Eigen::Index nx_, m_, max_horizon_;
  RoundingConstants rc_;
  bool has_model_{false};
  IntervalModel model_;
  Eigen::VectorXd u_lo_, u_hi_;
  // Cached from the model (set_model).
  Eigen::MatrixXd absTc_, absBc_, phiTr_;
  Eigen::MatrixXd A1_0_, A2_0_;   ///< A1, A2 for L = ∅ (Mĉ = Tc): step()
  Eigen::MatrixXd A3_, A4_, A5_;  ///< φ|Bc|, φBr, ψ|Bc|
  // Closed-loop cache for (model, K, L); emptied by set_model.
  std::vector<GainSlot> gains_;
  std::vector<LoopSlot> loops_;
  std::uint64_t clock_{0}, next_gain_id_{1};
  std::vector<InputRow> rows_;
  // Projection tube: column j is the enclosure of X_j.
  Eigen::MatrixXd tube_mid_, tube_rad_;
  int last_rebuilds_{0}, last_switches_{0};

  // Zonotope workspace (zonotope_order >= 1): generators of the current and the next zonotope
  // (nx x (g_max + nx + m), the first z_g_ columns in use), the box parts, per-row scratch.
  /// The ranges [lo, hi] of the policy's rows over the zonotope (c, G, b) with hull h (Z1).
  void zonotope_presaturation(const GainSlot& g, const double* em, const double* er,
                              const double* c, const double* h, double* lo, double* hi);
  /// One zonotope step into the other generator buffer, the box part and the hull (Z2, Z3).
  void zonotope_step(const LoopRef& loop, const double* c, const double* h, double* out_mid,
                     double* out_rad);
  int z_order_{0};
  Eigen::Index z_gmax_{0}, z_cap_{0}, z_g_{0};
  int z_cur_{0};
  RoundingConstants zrc_;
  double z_kappa_{1.0};
  Eigen::MatrixXd z_G_[2];
  Eigen::VectorXd z_b_, z_bn_, z_ch_, z_score_;
  std::vector<Eigen::Index> z_order_idx_;
  std::vector<unsigned char> z_boxed_;
  int last_reductions_{0};
  bool wide_{false};  ///< enclose_loop uses its AVX2 build
};

// ---- hot path (inline so that every caller's allocation checks see it) ----

namespace detail {
[[noreturn]] void throw_invalid(const std::string& what);
[[noreturn]] void throw_logic(const std::string& what);
inline bool overlaps(const double* a, Eigen::Index na, const double* b, Eigen::Index nb) {
  if (na == 0 || nb == 0) return false;
  const std::less<const double*> lt;
  return lt(a, b + nb) && lt(b, a + na);
}
}  // namespace detail

inline void Propagator::require_ready(const char* where) const {
  if (!has_model_) detail::throw_logic(std::string(where) + ": no model (call set_model first)");
  if (std::fegetround() != FE_TONEAREST)
    detail::throw_logic(std::string(where) + ": the rounding mode must be round-to-nearest");
}

inline void Propagator::check_state(const char* where,
                                    const Eigen::Ref<const Eigen::VectorXd>& x_mid,
                                    const Eigen::Ref<const Eigen::VectorXd>& x_rad) const {
  if (x_mid.size() != nx_ || x_rad.size() != nx_)
    detail::throw_invalid(std::string(where) + ": state box has " + std::to_string(x_mid.size()) +
                          " and " + std::to_string(x_rad.size()) + " rows, expected " +
                          std::to_string(nx_));
  if (!(x_rad.array() >= 0.0).all())
    detail::throw_invalid(std::string(where) + ": x_rad must be >= 0");
}

inline void Propagator::check_policy(const char* where, const Eigen::Ref<const Eigen::MatrixXd>& K,
                                     const Eigen::Ref<const Eigen::VectorXd>& e_mid,
                                     const Eigen::Ref<const Eigen::VectorXd>& e_rad) const {
  if (K.rows() != m_ || K.cols() != nx_)
    detail::throw_invalid(std::string(where) + ": K is " + std::to_string(K.rows()) + "x" +
                          std::to_string(K.cols()) + ", expected " + std::to_string(m_) + "x" +
                          std::to_string(nx_));
  if (e_mid.size() != m_ || e_rad.size() != m_)
    detail::throw_invalid(std::string(where) + ": excitation box has " +
                          std::to_string(e_mid.size()) + " and " + std::to_string(e_rad.size()) +
                          " rows, expected " + std::to_string(m_));
  if (!(e_rad.array() >= 0.0).all())
    detail::throw_invalid(std::string(where) + ": e_rad must be >= 0");
}

inline void Propagator::presaturation(const double* kr, Eigen::Index ks, double em, double er,
                                      const double* c, const double* r, double* lo,
                                      double* hi) const {
  double p = em, q = er, P = std::abs(em);
  for (Eigen::Index j = 0; j < nx_; ++j) {
    const double kj = kr[j * ks];
    const double ak = std::abs(kj);
    p -= kj * c[j];
    q += ak * r[j];
    P += ak * std::abs(c[j]);
  }
  const double d = (rc_.phi * q + rc_.psi * P) + rc_.eta;
  *lo = next_down(p - d);
  *hi = next_up(p + d);
}

template <int M>
inline void Propagator::presaturation_rows(const GainSlot& g, const double* em, const double* er,
                                           const double* c, const double* r, double* lo,
                                           double* hi) const {
#if SCL_INTERVAL_AVX2_DISPATCH
  if constexpr (M == 3 || M == 4)
    if (wide_) return presaturation_rows_avx2<M>(g, em, er, c, r, lo, hi);
#endif
  if constexpr (M > 0) {
    // Rows in pairs of SIMD lanes (GCC vector extension; SSE2 on x86-64), K's padded columns.
    typedef double v2 __attribute__((vector_size(16)));
    constexpr int H = (M + 1) / 2;
    v2 p[H], q[H], P[H];
    for (int h = 0; h < H; ++h) {
      const int k0 = 2 * h, k1 = 2 * h + 1;
      const double e0 = em[k0], e1 = k1 < M ? em[k1] : 0.0;
      p[h] = v2{e0, e1};
      q[h] = v2{er[k0], k1 < M ? er[k1] : 0.0};
      P[h] = v2{std::abs(e0), std::abs(e1)};
    }
    const double* kc = g.K4.data();
    const double* ak = g.absK4.data();
    for (Eigen::Index j = 0; j < nx_; ++j, kc += 4, ak += 4) {
      const double cj = c[j], rj = r[j], acj = std::abs(cj);
      const v2 c2{cj, cj}, r2{rj, rj}, a2{acj, acj};
      for (int h = 0; h < H; ++h) {
        v2 kv, av;
        std::memcpy(&kv, kc + 2 * h, sizeof kv);
        std::memcpy(&av, ak + 2 * h, sizeof av);
        p[h] = p[h] - kv * c2;
        q[h] = q[h] + av * r2;
        P[h] = P[h] + av * a2;
      }
    }
    const v2 phi{rc_.phi, rc_.phi}, psi{rc_.psi, rc_.psi}, eta{rc_.eta, rc_.eta};
    for (int h = 0; h < H; ++h) {
      const v2 d = (phi * q[h] + psi * P[h]) + eta;
      const v2 a = p[h] - d, b = p[h] + d;
      for (int l = 0; l < 2 && 2 * h + l < M; ++l) {
        lo[2 * h + l] = next_down(a[l]);
        hi[2 * h + l] = next_up(b[l]);
      }
    }
  } else {
    for (Eigen::Index k = 0; k < m_; ++k)
      presaturation(g.K.data() + k, m_, em[k], er[k], c, r, lo + k, hi + k);
  }
}

#if SCL_INTERVAL_AVX2_DISPATCH
template <int M>
__attribute__((target("avx2"))) void Propagator::presaturation_rows_avx2(
    const GainSlot& g, const double* em, const double* er, const double* c, const double* r,
    double* lo, double* hi) const {
  static_assert(M == 3 || M == 4, "three or four rows in four lanes");
  // presaturation_rows' lane operations (p − k·c, q + |k|·r, P + |k|·|c|, then
  // (φq + ψP) + η) on all four rows at once; row 3 of K4 is zero when M = 3.
  const double e3 = M == 4 ? em[3] : 0.0;
  __m256d p = _mm256_set_pd(e3, em[2], em[1], em[0]);
  __m256d q = _mm256_set_pd(M == 4 ? er[3] : 0.0, er[2], er[1], er[0]);
  __m256d P = _mm256_set_pd(std::abs(e3), std::abs(em[2]), std::abs(em[1]), std::abs(em[0]));
  const double* kc = g.K4.data();
  const double* ak = g.absK4.data();
  for (Eigen::Index j = 0; j < nx_; ++j, kc += 4, ak += 4) {
    const double cj = c[j];
    const __m256d c4 = _mm256_set1_pd(cj), r4 = _mm256_set1_pd(r[j]),
                  a4 = _mm256_set1_pd(std::abs(cj));
    const __m256d kv = _mm256_loadu_pd(kc), av = _mm256_loadu_pd(ak);
    p = _mm256_sub_pd(p, _mm256_mul_pd(kv, c4));
    q = _mm256_add_pd(q, _mm256_mul_pd(av, r4));
    P = _mm256_add_pd(P, _mm256_mul_pd(av, a4));
  }
  const __m256d d = _mm256_add_pd(
      _mm256_add_pd(_mm256_mul_pd(_mm256_set1_pd(rc_.phi), q), _mm256_mul_pd(_mm256_set1_pd(rc_.psi), P)),
      _mm256_set1_pd(rc_.eta));
  alignas(32) double a[4], b[4];
  _mm256_store_pd(a, _mm256_sub_pd(p, d));
  _mm256_store_pd(b, _mm256_add_pd(p, d));
  for (int l = 0; l < M; ++l) {
    lo[l] = next_down(a[l]);
    hi[l] = next_up(b[l]);
  }
}
#endif

inline void Propagator::saturated_box(Eigen::Index k, double lo, double hi, double* a, double* b,
                                      double* w, double* s) const {
  *a = std::min(std::max(lo, u_lo_(k)), u_hi_(k));
  *b = std::min(std::max(hi, u_lo_(k)), u_hi_(k));
  if (*a == *b) {  // a point (the row is entirely beyond a bound): exact
    *w = *a;
    *s = 0.0;
    return;
  }
  *w = 0.5 * *a + 0.5 * *b;
  *s = std::max(next_up(*b - *w), next_up(*w - *a));
}

inline Propagator::GainSlot& Propagator::gain_slot(const Eigen::Ref<const Eigen::MatrixXd>& K) {
  // FNV-1a over the bit patterns: equal bits, equal matrices (exact reuse, also of -0 and NaN).
  std::uint64_t h = 1469598103934665603ULL;
  for (Eigen::Index j = 0; j < nx_; ++j)
    for (Eigen::Index k = 0; k < m_; ++k) {
      std::uint64_t b;
      const double v = K(k, j);
      std::memcpy(&b, &v, sizeof b);
      h = (h ^ b) * 1099511628211ULL;
    }
  const auto same = [&](const GainSlot& g) {
    for (Eigen::Index j = 0; j < nx_; ++j)
      for (Eigen::Index k = 0; k < m_; ++k) {
        const double a = K(k, j), b = g.K(k, j);
        if (std::memcmp(&a, &b, sizeof a) != 0) return false;
      }
    return true;
  };
  GainSlot* victim = &gains_[0];
  for (GainSlot& g : gains_) {
    if (g.id != 0 && g.hash == h && same(g)) {
      g.used = ++clock_;
      return g;
    }
    if (g.used < victim->used) victim = &g;
  }
  GainSlot& g = *victim;
  g.id = next_gain_id_++;
  g.hash = h;
  g.used = ++clock_;
  for (Eigen::Index j = 0; j < nx_; ++j)
    for (Eigen::Index k = 0; k < m_; ++k) {
      g.K(k, j) = K(k, j);
      if (m_ <= 4) {
        g.K4(k, j) = K(k, j);
        g.absK4(k, j) = std::abs(K(k, j));
      }
    }
  return g;
}

inline Propagator::LoopRef Propagator::closed_loop(const GainSlot& g, std::uint64_t mask) {
  if (mask == 0) return {&model_.Tc, &A1_0_, &A2_0_};  // L = ∅: exactly what a rebuild gives
  // The first empty slot, else the least recently used: after set_model() the slots fill from
  // the front, so the matrices in use stay in few cache lines.
  LoopSlot* victim = nullptr;
  for (LoopSlot& l : loops_) {
    if (l.gain == g.id && l.mask == mask) {
      l.used = ++clock_;
      return {&l.Mc, &l.A1, &l.A2};
    }
    if (l.gain == 0) {
      if (victim == nullptr || victim->gain != 0) victim = &l;
    } else if (victim == nullptr || (victim->gain != 0 && l.used < victim->used)) {
      victim = &l;
    }
  }
  rebuild(g, mask, victim);
  ++last_rebuilds_;
  victim->gain = g.id;
  victim->mask = mask;
  victim->used = ++clock_;
  return {&victim->Mc, &victim->A1, &victim->A2};
}

inline void Propagator::rebuild(const GainSlot& g, std::uint64_t mask, LoopSlot* out) const {
  // One pass over the columns: Mc(:, j) = Tc(:, j) − Σ_{k∈L} K(k, j) Bc(:, k) (k in order) and
  // Ā(:, j) likewise, then A1(:, j) and A2(:, j). Compile-time sizes for the MSD tasks (4, 6, 8),
  // the same operations in the same order as the loop below. The two are kept apart on purpose:
  // one body for both (Maps into Mc and A2 for run-time sizes) cost 50 % more per rebuild at
  // nx = 8 and 10 % at nx = 7 and 14 (microbenchmark, best of 7).
  switch (nx_) {
    case 4: return rebuild_columns<4>(g, mask, out);
    case 6: return rebuild_columns<6>(g, mask, out);
    case 8: return rebuild_columns<8>(g, mask, out);
    default: break;
  }
#if SCL_INTERVAL_AVX2_DISPATCH
  if (wide_) return rebuild_avx2(g, mask, out);
#endif
  Eigen::MatrixXd &Mc = out->Mc, &A1 = out->A1, &A2 = out->A2;
  for (Eigen::Index j = 0; j < nx_; ++j) {
    Mc.col(j) = model_.Tc.col(j);
    A2.col(j) = absTc_.col(j);  // Ā(:, j) until the last line
    for (Eigen::Index k = 0; k < m_; ++k) {
      if (!((mask >> k) & 1U)) continue;
      const double kj = g.K(k, j);
      Mc.col(j) -= kj * model_.Bc.col(k);
      A2.col(j) += std::abs(kj) * absBc_.col(k);
    }
    A1.col(j) = rc_.phi * Mc.col(j).cwiseAbs();
    A2.col(j) = phiTr_.col(j) + rc_.psi * A2.col(j);
  }
}

#if SCL_INTERVAL_AVX2_DISPATCH
inline __attribute__((target("avx2"))) void Propagator::rebuild_avx2(const GainSlot& g,
                                                                     std::uint64_t mask,
                                                                     LoopSlot* out) const {
  // rebuild()'s run-time-size loop as plain loops over each column's entries, which GCC
  // vectorises four entries wide here: per entry the same operations in the same order
  // (Mc = Tc, then − K(k, j)·Bc(:, k) for k in L in order; Ā likewise with +|K(k, j)|·|Bc(:, k)|;
  // A1 = φ|Mc|, A2 = φTr + ψĀ).
  const Eigen::Index n = nx_;
  for (Eigen::Index j = 0; j < n; ++j) {
    double* __restrict mc = out->Mc.data() + j * n;
    double* __restrict a1 = out->A1.data() + j * n;
    double* __restrict a2 = out->A2.data() + j * n;
    const double* __restrict tc = model_.Tc.data() + j * n;
    const double* __restrict atc = absTc_.data() + j * n;
    const double* __restrict ptr = phiTr_.data() + j * n;
    for (Eigen::Index i = 0; i < n; ++i) {
      mc[i] = tc[i];
      a2[i] = atc[i];
    }
    for (Eigen::Index k = 0; k < m_; ++k) {
      if (!((mask >> k) & 1U)) continue;
      const double kj = g.K(k, j), akj = std::abs(kj);
      const double* __restrict bc = model_.Bc.data() + k * n;
      const double* __restrict abc = absBc_.data() + k * n;
      for (Eigen::Index i = 0; i < n; ++i) {
        mc[i] -= kj * bc[i];
        a2[i] += akj * abc[i];
      }
    }
    for (Eigen::Index i = 0; i < n; ++i) {
      a1[i] = rc_.phi * std::abs(mc[i]);
      a2[i] = ptr[i] + rc_.psi * a2[i];
    }
  }
}
#endif

template <int N>
void Propagator::rebuild_columns(const GainSlot& g, std::uint64_t mask, LoopSlot* out) const {
  using Col = Eigen::Array<double, N, 1>;
  using ColMap = Eigen::Map<const Col>;
  using ColOut = Eigen::Map<Col>;
  constexpr Eigen::Index n = N;
  const double* tc = model_.Tc.data();
  const double* bc = model_.Bc.data();
  const double* atc = absTc_.data();
  const double* abc = absBc_.data();
  const double* ptr = phiTr_.data();
  for (Eigen::Index j = 0; j < n; ++j) {
    Col mc = ColMap(tc + j * n), ab = ColMap(atc + j * n);
    for (Eigen::Index k = 0; k < m_; ++k) {
      if (!((mask >> k) & 1U)) continue;
      const double kj = g.K(k, j);
      mc -= kj * ColMap(bc + k * n);
      ab += std::abs(kj) * ColMap(abc + k * n);
    }
    ColOut(out->Mc.data() + j * n) = mc;
    ColOut(out->A1.data() + j * n) = rc_.phi * mc.abs();
    ColOut(out->A2.data() + j * n) = ColMap(ptr + j * n) + rc_.psi * ab;
  }
}

template <class Inputs>
void Propagator::enclose(const Eigen::MatrixXd& Mc, const Eigen::MatrixXd& A1,
                         const Eigen::MatrixXd& A2, const Eigen::Ref<const Eigen::VectorXd>& c,
                         const Eigen::Ref<const Eigen::VectorXd>& r, const Inputs& input,
                         Eigen::Ref<Eigen::VectorXd> out_mid,
                         Eigen::Ref<Eigen::VectorXd> out_rad) const {
  // One fused pass over the columns (Mc, A1, A2 column j together, then the input columns):
  // every entry is still the same sum of products, in some order, which is all the rounding
  // argument above needs (it holds for any summation order, with or without fused multiply-add).
  // Written out rather than as three Eigen matrix-vector products: at these sizes (nx ~ 4..16)
  // the products' dispatch cost more than the arithmetic.
  // Compile-time sizes up to nx = 8 (the MSD tasks: 4, 6, 8): the same operations in the same
  // order, the sums in registers. Not beyond: at nx = 14 (the quadrotor's safe stages) Eigen's
  // fixed-size column operations are no longer inlined and cost more than the run-time loop
  // (callgrind, quadrotor safe curriculum: 8.1e9 instructions against 6.8e9).
  switch (nx_) {
    case 2: return enclose_fixed<2>(Mc, A1, A2, c, r, input, out_mid, out_rad);
    case 3: return enclose_fixed<3>(Mc, A1, A2, c, r, input, out_mid, out_rad);
    case 4: return enclose_fixed<4>(Mc, A1, A2, c, r, input, out_mid, out_rad);
    case 5: return enclose_fixed<5>(Mc, A1, A2, c, r, input, out_mid, out_rad);
    case 6: return enclose_fixed<6>(Mc, A1, A2, c, r, input, out_mid, out_rad);
    case 7: return enclose_fixed<7>(Mc, A1, A2, c, r, input, out_mid, out_rad);
    case 8: return enclose_fixed<8>(Mc, A1, A2, c, r, input, out_mid, out_rad);
    default: break;
  }
  enclose_loop(Mc, A1, A2, c.data(), r.data(), input, out_mid.data(), out_rad.data());
}

template <class Inputs>
void Propagator::enclose_loop(const Eigen::MatrixXd& Mc, const Eigen::MatrixXd& A1,
                              const Eigen::MatrixXd& A2, const double* c, const double* r,
                              const Inputs& input, double* out_mid, double* out_rad) const {
#if SCL_INTERVAL_AVX2_DISPATCH
  // Measured (callgrind, nx = 14, m = 4): 927 instructions per call against 1797.
  if (wide_) return enclose_loop_avx2(Mc, A1, A2, c, r, input, out_mid, out_rad);
#endif
  enclose_loop_body<0>(Mc, A1, A2, c, r, input, out_mid, out_rad);
}

#if SCL_INTERVAL_AVX2_DISPATCH
template <class Inputs>
__attribute__((target("avx2"))) void Propagator::enclose_loop_avx2(
    const Eigen::MatrixXd& Mc, const Eigen::MatrixXd& A1, const Eigen::MatrixXd& A2,
    const double* c, const double* r, const Inputs& input, double* out_mid,
    double* out_rad) const {
  // Up to nx = 16 (the quadrotor's safe stages: 14) the sums stay in registers
  // (enclose_registers): a projection step at nx = 14, m = 4 takes half the time of the
  // constant-trip-count loop enclose_loop_body<14>, which GCC compiled to scalar operations on
  // sums kept in memory. Beyond, the run-time-size loop.
  switch (nx_) {
    case 9: return enclose_registers<2, 1>(Mc, A1, A2, c, r, input, out_mid, out_rad);
    case 10: return enclose_registers<2, 2>(Mc, A1, A2, c, r, input, out_mid, out_rad);
    case 11: return enclose_registers<2, 3>(Mc, A1, A2, c, r, input, out_mid, out_rad);
    case 12: return enclose_registers<3, 0>(Mc, A1, A2, c, r, input, out_mid, out_rad);
    case 13: return enclose_registers<3, 1>(Mc, A1, A2, c, r, input, out_mid, out_rad);
    case 14: return enclose_registers<3, 2>(Mc, A1, A2, c, r, input, out_mid, out_rad);
    case 15: return enclose_registers<3, 3>(Mc, A1, A2, c, r, input, out_mid, out_rad);
    case 16: return enclose_registers<4, 0>(Mc, A1, A2, c, r, input, out_mid, out_rad);
    default: break;
  }
  enclose_loop_body<0>(Mc, A1, A2, c, r, input, out_mid, out_rad);
}

template <int C, int T, class Inputs>
__attribute__((target("avx2"))) void Propagator::enclose_registers(
    const Eigen::MatrixXd& Mc, const Eigen::MatrixXd& A1, const Eigen::MatrixXd& A2,
    const double* c, const double* r, const Inputs& input, double* out_mid,
    double* out_rad) const {
  // enclose_loop_body with its loops over the rows unrolled into C four-row registers and a tail
  // of T rows (two-row and one-row registers), so that the 2 (C + 1) sums stay in registers over
  // the columns instead of going through memory each column (GCC kept them in memory at nx = 14;
  // a projection takes 0.49x that loop's time at nx = 14, m = 4, microbenchmark). Per entry: om += mc·c_j, orad += (a1·r_j + a2·(|c_j| +
  // r_j)), then the inputs' om += ω·bc, orad += ((ρ·a3 + μ·a4) + α·a5), then orad += η·scale:
  // the same products and sums, in the same order, as the scalar loop (no fused multiply-add:
  // the target is avx2 alone).
  static_assert(C >= 0 && T >= 0 && T <= 3, "four-row groups and a tail of 0..3 rows");
  constexpr Eigen::Index n = 4 * C + T;
  constexpr bool kPair = T >= 2, kSingle = T == 1 || T == 3;
  constexpr Eigen::Index kPairRow = 4 * C, kSingleRow = 4 * C + (kPair ? 2 : 0);
  __m256d om[C > 0 ? C : 1], orad[C > 0 ? C : 1];
  __m128d om2 = _mm_setzero_pd(), orad2 = _mm_setzero_pd();
  double om1 = 0.0, orad1 = 0.0;
  for (int q = 0; q < C; ++q) om[q] = orad[q] = _mm256_setzero_pd();
  // |c_j| + r_j and their sum first (the same sum in the same order): inside the loop below the
  // scale went to memory for want of registers and its store-to-load chain set the pace.
  double cr[n];
  double scale = 1.0;
  for (Eigen::Index j = 0; j < n; ++j) {
    cr[j] = std::abs(c[j]) + r[j];
    scale += cr[j];
  }
  const double* mc = Mc.data();
  const double* a1 = A1.data();
  const double* a2 = A2.data();
  for (Eigen::Index j = 0; j < n; ++j, mc += n, a1 += n, a2 += n) {
    const double cj = c[j], rj = r[j], crj = cr[j];
    const __m256d vc = _mm256_set1_pd(cj), vr = _mm256_set1_pd(rj), vcr = _mm256_set1_pd(crj);
    for (int q = 0; q < C; ++q) {
      om[q] = _mm256_add_pd(om[q], _mm256_mul_pd(_mm256_loadu_pd(mc + 4 * q), vc));
      orad[q] = _mm256_add_pd(orad[q], _mm256_add_pd(_mm256_mul_pd(_mm256_loadu_pd(a1 + 4 * q), vr),
                                                     _mm256_mul_pd(_mm256_loadu_pd(a2 + 4 * q), vcr)));
    }
    if constexpr (kPair) {
      const __m128d c2 = _mm_set1_pd(cj), r2 = _mm_set1_pd(rj), cr2 = _mm_set1_pd(crj);
      om2 = _mm_add_pd(om2, _mm_mul_pd(_mm_loadu_pd(mc + kPairRow), c2));
      orad2 = _mm_add_pd(orad2, _mm_add_pd(_mm_mul_pd(_mm_loadu_pd(a1 + kPairRow), r2),
                                           _mm_mul_pd(_mm_loadu_pd(a2 + kPairRow), cr2)));
    }
    if constexpr (kSingle) {
      om1 += mc[kSingleRow] * cj;
      orad1 += a1[kSingleRow] * rj + a2[kSingleRow] * crj;
    }
  }
  for (Eigen::Index k = 0; k < m_; ++k) {
    const InputRow w = input(k);
    const double* bc = model_.Bc.data() + k * n;
    const double* a3 = A3_.data() + k * n;
    const double* a4 = A4_.data() + k * n;
    const double* a5 = A5_.data() + k * n;
    const __m256d vm = _mm256_set1_pd(w.mid), vr = _mm256_set1_pd(w.rad),
                  vg = _mm256_set1_pd(w.mag), va = _mm256_set1_pd(w.abs);
    for (int q = 0; q < C; ++q) {
      om[q] = _mm256_add_pd(om[q], _mm256_mul_pd(vm, _mm256_loadu_pd(bc + 4 * q)));
      const __m256d t = _mm256_add_pd(_mm256_mul_pd(vr, _mm256_loadu_pd(a3 + 4 * q)),
                                      _mm256_mul_pd(vg, _mm256_loadu_pd(a4 + 4 * q)));
      orad[q] = _mm256_add_pd(orad[q], _mm256_add_pd(t, _mm256_mul_pd(va, _mm256_loadu_pd(a5 + 4 * q))));
    }
    if constexpr (kPair) {
      const __m128d m2 = _mm_set1_pd(w.mid), r2 = _mm_set1_pd(w.rad), g2 = _mm_set1_pd(w.mag),
                    a2v = _mm_set1_pd(w.abs);
      om2 = _mm_add_pd(om2, _mm_mul_pd(m2, _mm_loadu_pd(bc + kPairRow)));
      const __m128d t = _mm_add_pd(_mm_mul_pd(r2, _mm_loadu_pd(a3 + kPairRow)),
                                   _mm_mul_pd(g2, _mm_loadu_pd(a4 + kPairRow)));
      orad2 = _mm_add_pd(orad2, _mm_add_pd(t, _mm_mul_pd(a2v, _mm_loadu_pd(a5 + kPairRow))));
    }
    if constexpr (kSingle) {
      om1 += w.mid * bc[kSingleRow];
      orad1 += w.rad * a3[kSingleRow] + w.mag * a4[kSingleRow] + w.abs * a5[kSingleRow];
    }
    scale += w.mag + w.abs;
  }
  const double es = rc_.eta * scale;
  const __m256d ve = _mm256_set1_pd(es);
  for (int q = 0; q < C; ++q) {
    _mm256_storeu_pd(out_mid + 4 * q, om[q]);
    _mm256_storeu_pd(out_rad + 4 * q, _mm256_add_pd(orad[q], ve));
  }
  if constexpr (kPair) {
    _mm_storeu_pd(out_mid + kPairRow, om2);
    _mm_storeu_pd(out_rad + kPairRow, _mm_add_pd(orad2, _mm_set1_pd(es)));
  }
  if constexpr (kSingle) {
    out_mid[kSingleRow] = om1;
    out_rad[kSingleRow] = orad1 + es;
  }
}
#endif

// Elementwise over the rows (no sum across rows, each row's sum in the order of j, then of k):
// the compiler's vectorisation over i, of any width, leaves every entry's operations unchanged.
template <int N, class Inputs>
inline void Propagator::enclose_loop_body(const Eigen::MatrixXd& Mc, const Eigen::MatrixXd& A1,
                                          const Eigen::MatrixXd& A2, const double* c,
                                          const double* r, const Inputs& input, double* out_mid,
                                          double* out_rad) const {
  const Eigen::Index n = N > 0 ? N : nx_;
  const double* __restrict cp = c;
  const double* __restrict rp = r;
  double* __restrict om = out_mid;
  double* __restrict orad = out_rad;
  for (Eigen::Index i = 0; i < n; ++i) om[i] = orad[i] = 0.0;
  double scale = 1.0;  // 1 + Σ(|c| + r) + Σμ + Σα, for the underflow term
  for (Eigen::Index j = 0; j < n; ++j) {
    const double cj = cp[j], rj = rp[j], crj = std::abs(cj) + rj;
    scale += crj;
    const double* __restrict mc = Mc.data() + j * n;
    const double* __restrict a1 = A1.data() + j * n;
    const double* __restrict a2 = A2.data() + j * n;
    for (Eigen::Index i = 0; i < n; ++i) {
      om[i] += mc[i] * cj;
      orad[i] += a1[i] * rj + a2[i] * crj;
    }
  }
  for (Eigen::Index k = 0; k < m_; ++k) {
    const InputRow w = input(k);
    const double* __restrict bc = model_.Bc.data() + k * n;
    const double* __restrict a3 = A3_.data() + k * n;
    const double* __restrict a4 = A4_.data() + k * n;
    const double* __restrict a5 = A5_.data() + k * n;
    for (Eigen::Index i = 0; i < n; ++i) {
      om[i] += w.mid * bc[i];
      orad[i] += w.rad * a3[i] + w.mag * a4[i] + w.abs * a5[i];
    }
    scale += w.mag + w.abs;
  }
  for (Eigen::Index i = 0; i < n; ++i) orad[i] += rc_.eta * scale;
}

template <int N, class Inputs>
void Propagator::enclose_fixed(const Eigen::MatrixXd& Mc, const Eigen::MatrixXd& A1,
                               const Eigen::MatrixXd& A2, const Eigen::Ref<const Eigen::VectorXd>& c,
                               const Eigen::Ref<const Eigen::VectorXd>& r, const Inputs& input,
                               Eigen::Ref<Eigen::VectorXd> out_mid,
                               Eigen::Ref<Eigen::VectorXd> out_rad) const {
  using Col = Eigen::Array<double, N, 1>;
  using ColMap = Eigen::Map<const Col>;
  Col om = Col::Zero(), orad = Col::Zero();
  double scale = 1.0;
  for (int j = 0; j < N; ++j) {
    const double cj = c(j), rj = r(j), crj = std::abs(cj) + rj;
    scale += crj;
    om += ColMap(Mc.data() + j * N) * cj;
    orad += ColMap(A1.data() + j * N) * rj + ColMap(A2.data() + j * N) * crj;
  }
  for (Eigen::Index k = 0; k < m_; ++k) {
    const InputRow w = input(k);
    om += ColMap(model_.Bc.data() + k * N) * w.mid;
    orad += ColMap(A3_.data() + k * N) * w.rad + ColMap(A4_.data() + k * N) * w.mag +
            ColMap(A5_.data() + k * N) * w.abs;
    scale += w.mag + w.abs;
  }
  orad += rc_.eta * scale;
  Eigen::Map<Col>(out_mid.data()) = om;  // fixed-size stores (an assignment to the Ref is a memcpy call)
  Eigen::Map<Col>(out_rad.data()) = orad;
}

inline void Propagator::step(const Eigen::Ref<const Eigen::VectorXd>& x_mid,
                             const Eigen::Ref<const Eigen::VectorXd>& x_rad,
                             const Eigen::Ref<const Eigen::VectorXd>& u_mid,
                             const Eigen::Ref<const Eigen::VectorXd>& u_rad,
                             Eigen::Ref<Eigen::VectorXd> out_mid,
                             Eigen::Ref<Eigen::VectorXd> out_rad) const {
  constexpr const char* kWhere = "interval::Propagator::step";
  require_ready(kWhere);
  check_state(kWhere, x_mid, x_rad);
  if (u_mid.size() != m_ || u_rad.size() != m_)
    detail::throw_invalid(std::string(kWhere) + ": input box has " + std::to_string(u_mid.size()) +
                          " and " + std::to_string(u_rad.size()) + " rows, expected " +
                          std::to_string(m_));
  if (!(u_rad.array() >= 0.0).all())
    detail::throw_invalid(std::string(kWhere) + ": u_rad must be >= 0");
  if (out_mid.size() != nx_ || out_rad.size() != nx_)
    detail::throw_invalid(std::string(kWhere) + ": outputs must have " + std::to_string(nx_) +
                          " rows");
  for (const auto* in : {&x_mid, &x_rad, &u_mid, &u_rad})
    if (detail::overlaps(in->data(), in->size(), out_mid.data(), nx_) ||
        detail::overlaps(in->data(), in->size(), out_rad.data(), nx_))
      detail::throw_invalid(std::string(kWhere) + ": outputs overlap inputs");
  if (detail::overlaps(out_mid.data(), nx_, out_rad.data(), nx_))
    detail::throw_invalid(std::string(kWhere) + ": out_mid overlaps out_rad");
  enclose(
      model_.Tc, A1_0_, A2_0_, x_mid, x_rad,
      [&](Eigen::Index k) {
        const double a = std::abs(u_mid(k)) + u_rad(k);
        return InputRow{u_mid(k), u_rad(k), a, a};
      },
      out_mid, out_rad);
}

inline void Propagator::policy_input(const Eigen::Ref<const Eigen::MatrixXd>& K,
                                     const Eigen::Ref<const Eigen::VectorXd>& e_mid,
                                     const Eigen::Ref<const Eigen::VectorXd>& e_rad,
                                     const Eigen::Ref<const Eigen::VectorXd>& x_mid,
                                     const Eigen::Ref<const Eigen::VectorXd>& x_rad,
                                     Eigen::Ref<Eigen::VectorXd> u_mid,
                                     Eigen::Ref<Eigen::VectorXd> u_rad) const {
  constexpr const char* kWhere = "interval::Propagator::policy_input";
  require_ready(kWhere);
  check_state(kWhere, x_mid, x_rad);
  check_policy(kWhere, K, e_mid, e_rad);
  if (u_mid.size() != m_ || u_rad.size() != m_)
    detail::throw_invalid(std::string(kWhere) + ": outputs must have " + std::to_string(m_) +
                          " rows");
  for (const auto* in : {&e_mid, &e_rad, &x_mid, &x_rad})
    if (detail::overlaps(in->data(), in->size(), u_mid.data(), m_) ||
        detail::overlaps(in->data(), in->size(), u_rad.data(), m_))
      detail::throw_invalid(std::string(kWhere) + ": outputs overlap inputs");
  if (detail::overlaps(u_mid.data(), m_, u_rad.data(), m_))
    detail::throw_invalid(std::string(kWhere) + ": u_mid overlaps u_rad");
  for (Eigen::Index k = 0; k < m_; ++k) {
    double lo, hi, a, b;
    presaturation(K.data() + k, K.outerStride(), e_mid(k), e_rad(k), x_mid.data(), x_rad.data(),
                  &lo, &hi);
    saturated_box(k, lo, hi, &a, &b, &u_mid(k), &u_rad(k));
  }
}

inline std::uint64_t Propagator::input_rows(const Eigen::Ref<const Eigen::VectorXd>& e_mid,
                                            const Eigen::Ref<const Eigen::VectorXd>& e_rad,
                                            const double* los, const double* his) {
  std::uint64_t mask = 0;
  for (Eigen::Index k = 0; k < m_; ++k) {
    const double lo = los[k], hi = his[k];
    InputRow& row = rows_[static_cast<std::size_t>(k)];
    if (lo >= u_lo_(k) && hi <= u_hi_(k)) {  // L: u_k = e_k − K_k X for every X and e
      mask |= std::uint64_t{1} << k;
      row = {e_mid(k), e_rad(k), std::max(std::abs(lo), std::abs(hi)),
             std::abs(e_mid(k)) + e_rad(k)};
    } else {
      double a, b;
      saturated_box(k, lo, hi, &a, &b, &row.mid, &row.rad);
      row.mag = std::max(std::abs(a), std::abs(b));
      row.abs = std::abs(row.mid) + row.rad;
    }
  }
  return mask;
}

template <class Visit>
int Propagator::project(const Eigen::Ref<const Eigen::MatrixXd>& K,
                        const Eigen::Ref<const Eigen::VectorXd>& e_mid,
                        const Eigen::Ref<const Eigen::VectorXd>& e_rad,
                        const Eigen::Ref<const Eigen::VectorXd>& x_mid,
                        const Eigen::Ref<const Eigen::VectorXd>& x_rad, int horizon,
                        Visit&& visit) {
  constexpr const char* kWhere = "interval::Propagator::project";
  require_ready(kWhere);
  check_state(kWhere, x_mid, x_rad);
  check_policy(kWhere, K, e_mid, e_rad);
  if (horizon < 0 || horizon > max_horizon_)
    detail::throw_invalid(std::string(kWhere) + ": horizon " + std::to_string(horizon) +
                          " outside [0, " + std::to_string(max_horizon_) + "]");
  const GainSlot& g = gain_slot(K);
  last_rebuilds_ = 0;
  last_switches_ = 0;
  tube_mid_.col(0) = x_mid;
  tube_rad_.col(0) = x_rad;
  const Eigen::Index n = nx_;
  std::uint64_t in_use = ~std::uint64_t{0};  // no L yet (a mask has at most 64 bits set)
  LoopRef loop{nullptr, nullptr, nullptr};
  int done = 0;
  for (int j = 1; j <= horizon; ++j) {
    const double* c = tube_mid_.data() + (j - 1) * n;
    const double* r = tube_rad_.data() + (j - 1) * n;
    double los[64], his[64];  // m_ <= 63 (constructor)
    switch (m_) {
      case 1: presaturation_rows<1>(g, e_mid.data(), e_rad.data(), c, r, los, his); break;
      case 2: presaturation_rows<2>(g, e_mid.data(), e_rad.data(), c, r, los, his); break;
      case 3: presaturation_rows<3>(g, e_mid.data(), e_rad.data(), c, r, los, his); break;
      case 4: presaturation_rows<4>(g, e_mid.data(), e_rad.data(), c, r, los, his); break;
      default: presaturation_rows<0>(g, e_mid.data(), e_rad.data(), c, r, los, his); break;
    }
    const std::uint64_t mask = input_rows(e_mid, e_rad, los, his);
    if (mask != in_use) {
      loop = closed_loop(g, mask);
      in_use = mask;
      ++last_switches_;
    }
    const Eigen::Map<const Eigen::VectorXd> cm(c, n), rm(r, n);
    const auto input = [this](Eigen::Index k) { return rows_[static_cast<std::size_t>(k)]; };
    enclose(*loop.Mc, *loop.A1, *loop.A2, cm, rm, input, tube_mid_.col(j), tube_rad_.col(j));
    done = j;
    const Eigen::Ref<const Eigen::VectorXd> mid_j(tube_mid_.col(j));
    const Eigen::Ref<const Eigen::VectorXd> rad_j(tube_rad_.col(j));
    if constexpr (std::is_void_v<decltype(visit(j, mid_j, rad_j))>) {
      visit(j, mid_j, rad_j);
    } else {
      if (!visit(j, mid_j, rad_j)) break;
    }
  }
  return done;
}

}  // namespace scl::interval

#include "interval/zonotope_inl.hpp"  // project_zonotope (hot path, inline like the above)
