#pragma once
// Linear quadratic tracking task (Kiumarsi et al. 2014; thesis §3.3; SPEC §4):
//   X = [x; r],  T = blkdiag(A_d, F_d),  B1 = [B_d; 0],  e = C1 X,  Q1 = C1ᵀ Q C1,
// with tracking rows (plant state − reference state) and regulation rows (plant state alone).
// The agent drives a subset of the plant inputs; the others belong to the supervisor.
#include <Eigen/Dense>
#include <string>
#include <vector>

#include "linalg/dare.hpp"
#include "linalg/eig.hpp"
#include "plant/lti.hpp"
#include "signal/reference.hpp"

namespace scl::agent {

/// One row of C1: `state` minus `reference` (tracking) or `state` alone (regulation, empty
/// reference), weighted by `weight` in Q.
struct ErrorTerm {
  std::string state;
  std::string reference;
  double weight{1.0};
};

struct TaskParams {
  std::vector<ErrorTerm> errors;
  std::vector<std::string> agent_inputs;  ///< names of the plant inputs the agent drives
  std::vector<double> input_weight{1.0};  ///< diagonal of R (one value or one per agent input)
  double discount{0.8};                   ///< γ
};

struct LqtTask {
  Eigen::MatrixXd T;   ///< (n+p) x (n+p)
  Eigen::MatrixXd B1;  ///< (n+p) x m, every plant input
  Eigen::MatrixXd C1;  ///< errors x (n+p)
  Eigen::MatrixXd Q;   ///< errors x errors, diagonal
  Eigen::MatrixXd Q1;  ///< C1ᵀ Q C1
  Eigen::MatrixXd R;   ///< m_a x m_a
  double gamma{0.8};
  Eigen::Index n{0}, p{0}, m{0};
  std::vector<int> agent_inputs;       ///< plant input indices driven by the agent
  std::vector<int> supervisor_inputs;  ///< the others, in plant order
  std::vector<std::string> X_names;    ///< plant state names then reference names
  std::vector<std::string> input_names;  ///< all plant input names
  Eigen::Index m_a() const { return static_cast<Eigen::Index>(agent_inputs.size()); }
  Eigen::Index d() const { return n + p + m_a(); }
  /// Names of Z = [X; u_a] (the kernel's rows and columns).
  std::vector<std::string> Z_names() const;
  /// Columns of B1 for the given plant input indices.
  Eigen::MatrixXd B1_columns(const std::vector<int>& inputs) const;
  /// The same into `out` ((n+p) x inputs.size()); does not allocate.
  void B1_columns(const std::vector<int>& inputs, Eigen::Ref<Eigen::MatrixXd> out) const;
};

/// @throws std::invalid_argument naming the unknown signal or the inconsistent size.
LqtTask make_lqt_task(const plant::LtiModel& discrete_plant, const signal::Reference& reference,
                      const TaskParams& params);

/// The optimum of the discounted LQT for the true model (SPEC §4), with the supervisor's rows
/// (gain K_s, m_s x (n+p)) closed into the dynamics the agent sees.
struct Optimum {
  linalg::DareResult dare;  ///< P of (√γ T_eff, √γ B1_a, Q1, R)
  Eigen::MatrixXd H;        ///< H*
  Eigen::MatrixXd K;        ///< K* = H*_uu⁻¹ H*_uX
  bool ok() const { return dare.ok(); }
};
Optimum lqt_optimum(const LqtTask& task, const Eigen::MatrixXd& K_supervisor);

/// lqt_optimum for many models of one task's sizes (T and B1 change, as an identified model
/// does; the safety filter's model gain solves one every few steps), with its temporaries, its
/// decompositions and the DARE's workspace (linalg::DareSolver) sized once: a call whose DARE
/// ends kOk after one that did does not allocate. lqt_optimum is this with a fresh workspace, so
/// the results are bit for bit the same.
class LqtOptimum {
 public:
  /// Sized for tasks with `task`'s n, p and agent and supervisor inputs.
  explicit LqtOptimum(const LqtTask& task);
  /// lqt_optimum(task, K_supervisor); the result lives until the next call.
  /// @throws std::invalid_argument for a task of other sizes than the constructor's.
  const Optimum& operator()(const LqtTask& task, const Eigen::MatrixXd& K_supervisor);

 private:
  Eigen::Index nx_, ma_, ms_;
  Optimum out_;
  linalg::DareSolver dare_;
  Eigen::MatrixXd T_eff_, Bs_, BsKs_, Ba_;  // T − B_s K_s, B1's supervisor and agent columns
  Eigen::MatrixXd sgT_, sgBa_;              // √γ T_eff, √γ B_a
  Eigen::MatrixXd gTtP_, gBtP_;             // γ T_effᵀ P, γ B_aᵀ P
  Eigen::MatrixXd H_XX_, H_Xu_, H_uu_;      // H's blocks
  Eigen::LDLT<Eigen::MatrixXd> H_uu_ldlt_;
};

/// lqt_optimum for a stated prior model of the plant instead of the true one: the task's
/// reference, weights, γ and supervisor rows with T's plant block and B1's plant rows from
/// `prior` (A n x n, B n x m in the plant's state and input order; continuous, discretised by
/// ZOH with `dt`, or discrete with that dt). Its H is a stage's initial kernel for
/// `agent.initial_policy: {type: prior_model}`.
/// @throws std::invalid_argument if the shapes do not match the task.
Optimum prior_model_optimum(const LqtTask& task, const plant::LtiParams& prior, double dt,
                            const Eigen::MatrixXd& K_supervisor);

/// The kernel of a given agent gain K0 (m_a x (n+p)) for `agent.initial_policy: {type: gain}`:
/// q(X, u) = XᵀX + (u + K0 X)ᵀ R (u + K0 X), i.e. H0 = [[I + K0ᵀRK0, K0ᵀR], [RK0, R]], positive
/// definite, whose policy H_uu⁻¹ H_uX is K0.
Eigen::MatrixXd kernel_of_gain(const Eigen::MatrixXd& K0, const Eigen::MatrixXd& R);

/// Full plant gain (m x (n+p), plant input order) from agent rows and supervisor rows.
Eigen::MatrixXd full_gain(const LqtTask& task, const Eigen::MatrixXd& K_agent,
                          const Eigen::MatrixXd& K_supervisor);
/// The same into `K` (m x (n+p)); does not allocate.
void full_gain(const LqtTask& task, const Eigen::MatrixXd& K_agent,
               const Eigen::MatrixXd& K_supervisor, Eigen::Ref<Eigen::MatrixXd> K);

/// ρ(A_d − B_d K_x): spectral radius of the true plant's closed loop under the full gain
/// (the reference oscillator is exogenous and not part of it).
double closed_loop_radius(const LqtTask& task, const Eigen::MatrixXd& K_full);

/// closed_loop_radius of one task with its workspace sized once: a call does not allocate.
class ClosedLoopRadius {
 public:
  explicit ClosedLoopRadius(const LqtTask& task);
  /// Takes `task`'s A_d and B_d (a changed model of the same sizes) instead of the
  /// constructor's; does not allocate.
  void set_plant(const LqtTask& task);
  double operator()(const Eigen::MatrixXd& K_full);

 private:
  Eigen::Index n_;
  Eigen::MatrixXd A_, B_, BK_, A_cl_;
  linalg::SpectralRadius radius_;
};

/// LQR supervisor (thesis Eq. 16): DARE of the true plant (A_d, B_d, Q_x, R) over every input,
/// of which the rows of the inputs not driven by the agent are kept, padded with zeros on the
/// reference columns (m_s x (n+p)). This is prior knowledge of the true model, stated as such in
/// every config that uses it.
linalg::DareResult supervisor_lqr(const LqtTask& task, const Eigen::MatrixXd& Qx,
                                  const Eigen::MatrixXd& R, Eigen::MatrixXd* K_supervisor);

}  // namespace scl::agent
