#include "agent/lqt_task.hpp"

#include <cmath>
#include <stdexcept>

#include "linalg/eig.hpp"
#include "signal/excitation.hpp"

namespace scl::agent {

std::vector<std::string> LqtTask::Z_names() const {
  std::vector<std::string> out = X_names;
  for (int i : agent_inputs) out.push_back(input_names[static_cast<std::size_t>(i)]);
  return out;
}

Eigen::MatrixXd LqtTask::B1_columns(const std::vector<int>& inputs) const {
  Eigen::MatrixXd out(B1.rows(), static_cast<Eigen::Index>(inputs.size()));
  B1_columns(inputs, out);
  return out;
}

void LqtTask::B1_columns(const std::vector<int>& inputs, Eigen::Ref<Eigen::MatrixXd> out) const {
  if (out.rows() != B1.rows() || out.cols() != static_cast<Eigen::Index>(inputs.size()))
    throw std::invalid_argument("B1_columns: out must be (n+p) x inputs");
  for (std::size_t j = 0; j < inputs.size(); ++j) out.col(static_cast<Eigen::Index>(j)) = B1.col(inputs[j]);
}

LqtTask make_lqt_task(const plant::LtiModel& plant, const signal::Reference& reference,
                      const TaskParams& params) {
  if (!plant.discrete) throw std::invalid_argument("make_lqt_task needs the discrete plant");
  LqtTask t;
  t.n = plant.n();
  t.p = reference.p();
  t.m = plant.m();
  t.gamma = params.discount;
  t.X_names = plant.state_names;
  t.X_names.insert(t.X_names.end(), reference.names().begin(), reference.names().end());
  t.input_names = plant.input_names;
  const Eigen::Index N = t.n + t.p;
  t.T = Eigen::MatrixXd::Zero(N, N);
  t.T.topLeftCorner(t.n, t.n) = plant.A;
  t.T.bottomRightCorner(t.p, t.p) = reference.F();
  t.B1 = Eigen::MatrixXd::Zero(N, t.m);
  t.B1.topRows(t.n) = plant.B;

  for (const auto& name : params.agent_inputs) {
    const int i = plant::index_of(plant.input_names, name);
    if (i < 0) throw std::invalid_argument("agent input '" + name + "' is not an input of the plant");
    for (int j : t.agent_inputs)
      if (j == i) throw std::invalid_argument("agent input '" + name + "' listed twice");
    t.agent_inputs.push_back(i);
  }
  if (t.agent_inputs.empty()) throw std::invalid_argument("the agent must drive at least one input");
  for (int i = 0; i < static_cast<int>(t.m); ++i) {
    bool agent = false;
    for (int j : t.agent_inputs) agent = agent || j == i;
    if (!agent) t.supervisor_inputs.push_back(i);
  }

  const auto E = static_cast<Eigen::Index>(params.errors.size());
  if (E == 0) throw std::invalid_argument("the task needs at least one tracking or regulation error");
  t.C1 = Eigen::MatrixXd::Zero(E, N);
  t.Q = Eigen::MatrixXd::Zero(E, E);
  for (Eigen::Index e = 0; e < E; ++e) {
    const ErrorTerm& term = params.errors[static_cast<std::size_t>(e)];
    const int s = plant::index_of(plant.state_names, term.state);
    if (s < 0) throw std::invalid_argument("error state '" + term.state + "' is not a plant state");
    t.C1(e, s) = 1.0;
    if (!term.reference.empty()) {
      const int r = plant::index_of(reference.names(), term.reference);
      if (r < 0)
        throw std::invalid_argument("error reference '" + term.reference + "' is not a reference signal");
      t.C1(e, t.n + r) = -1.0;
    }
    if (!(term.weight >= 0.0)) throw std::invalid_argument("error weight must be >= 0");
    t.Q(e, e) = term.weight;
  }
  t.Q1 = t.C1.transpose() * t.Q * t.C1;
  const Eigen::VectorXd r = signal::broadcast(params.input_weight, t.m_a(), "input_weight");
  if (!(r.array() > 0.0).all()) throw std::invalid_argument("input weights must be positive");
  t.R = r.asDiagonal();
  return t;
}

Eigen::MatrixXd full_gain(const LqtTask& task, const Eigen::MatrixXd& K_agent,
                          const Eigen::MatrixXd& K_supervisor) {
  Eigen::MatrixXd K(task.m, task.n + task.p);
  full_gain(task, K_agent, K_supervisor, K);
  return K;
}

void full_gain(const LqtTask& task, const Eigen::MatrixXd& K_agent,
               const Eigen::MatrixXd& K_supervisor, Eigen::Ref<Eigen::MatrixXd> K) {
  if (K.rows() != task.m || K.cols() != task.n + task.p)
    throw std::invalid_argument("full_gain: K must be m x (n+p)");
  K.setZero();
  for (std::size_t i = 0; i < task.agent_inputs.size(); ++i)
    K.row(task.agent_inputs[i]) = K_agent.row(static_cast<Eigen::Index>(i));
  for (std::size_t i = 0; i < task.supervisor_inputs.size(); ++i)
    K.row(task.supervisor_inputs[i]) = K_supervisor.row(static_cast<Eigen::Index>(i));
}

double closed_loop_radius(const LqtTask& task, const Eigen::MatrixXd& K_full) {
  return ClosedLoopRadius(task)(K_full);
}

ClosedLoopRadius::ClosedLoopRadius(const LqtTask& task)
    : n_(task.n),
      A_(task.T.topLeftCorner(task.n, task.n)),
      B_(task.B1.topRows(task.n)),
      BK_(task.n, task.n),
      A_cl_(task.n, task.n),
      radius_(task.n) {}

void ClosedLoopRadius::set_plant(const LqtTask& task) {
  if (task.n != n_ || task.B1.cols() != B_.cols())
    throw std::invalid_argument("ClosedLoopRadius::set_plant: a task of other sizes");
  A_ = task.T.topLeftCorner(n_, n_);
  B_ = task.B1.topRows(n_);
}

double ClosedLoopRadius::operator()(const Eigen::MatrixXd& K_full) {
  if (K_full.rows() != B_.cols() || K_full.cols() < n_)
    throw std::invalid_argument("closed_loop_radius: K must be m x (n+p)");
  // A − B K_x, evaluated as the expression A - B * K would be (product first, then the
  // difference), into preallocated matrices.
  BK_.noalias() = B_ * K_full.leftCols(n_);
  A_cl_ = A_ - BK_;
  return radius_(A_cl_);
}

Optimum lqt_optimum(const LqtTask& task, const Eigen::MatrixXd& K_supervisor) {
  LqtOptimum optimum(task);
  return optimum(task, K_supervisor);
}

LqtOptimum::LqtOptimum(const LqtTask& task)
    : nx_(task.n + task.p),
      ma_(task.m_a()),
      ms_(static_cast<Eigen::Index>(task.supervisor_inputs.size())),
      dare_(nx_, ma_),
      T_eff_(nx_, nx_),
      Bs_(nx_, ms_),
      BsKs_(nx_, nx_),
      Ba_(nx_, ma_),
      sgT_(nx_, nx_),
      sgBa_(nx_, ma_),
      gTtP_(nx_, nx_),
      gBtP_(ma_, nx_),
      H_XX_(nx_, nx_),
      H_Xu_(nx_, ma_),
      H_uu_(ma_, ma_),
      H_uu_ldlt_(ma_) {
  out_.H.resize(nx_ + ma_, nx_ + ma_);
  out_.K.resize(ma_, nx_);
}

// The temporaries the plain expressions had are named (see linalg::DareSolver::solve): a block
// assigned `Y + P * Q` or a product is evaluated by Eigen into a plain temporary first, and a
// product's inner factor too, so each is one here. γ T_effᵀ P is in both H_XX and H_Xu, once.
const Optimum& LqtOptimum::operator()(const LqtTask& task, const Eigen::MatrixXd& K_supervisor) {
  if (task.n + task.p != nx_ || task.m_a() != ma_ ||
      static_cast<Eigen::Index>(task.supervisor_inputs.size()) != ms_)
    throw std::invalid_argument("LqtOptimum: a task of other sizes than the workspace's");
  Optimum& out = out_;
  T_eff_ = task.T;
  if (ms_ > 0) {
    task.B1_columns(task.supervisor_inputs, Bs_);
    BsKs_.noalias() = Bs_ * K_supervisor;
    T_eff_ -= BsKs_;  // T − B_s K_s
  }
  task.B1_columns(task.agent_inputs, Ba_);
  const double sg = std::sqrt(task.gamma);
  sgT_ = sg * T_eff_;
  sgBa_ = sg * Ba_;
  out.dare = dare_.solve(sgT_, sgBa_, task.Q1, task.R);
  if (out.dare.X.size() == 0) {
    out.H.resize(0, 0);
    out.K.resize(0, 0);
    return out;
  }
  const Eigen::MatrixXd& P = out.dare.X;
  const Eigen::Index nx = nx_;
  const Eigen::Index ma = ma_;
  out.H.resize(nx + ma, nx + ma);
  gTtP_.noalias() = task.gamma * T_eff_.transpose() * P;
  H_XX_.noalias() = task.Q1 + gTtP_ * T_eff_;  // Q1 + γ T_effᵀ P T_eff
  out.H.topLeftCorner(nx, nx) = H_XX_;
  H_Xu_.noalias() = gTtP_ * Ba_;  // γ T_effᵀ P B_a
  out.H.topRightCorner(nx, ma) = H_Xu_;
  out.H.bottomLeftCorner(ma, nx) = out.H.topRightCorner(nx, ma).transpose();
  gBtP_.noalias() = task.gamma * Ba_.transpose() * P;
  H_uu_.noalias() = task.R + gBtP_ * Ba_;  // R + γ B_aᵀ P B_a
  out.H.bottomRightCorner(ma, ma) = H_uu_;
  H_uu_ldlt_.compute(out.H.bottomRightCorner(ma, ma));
  out.K = H_uu_ldlt_.solve(out.H.bottomLeftCorner(ma, nx));
  return out;
}

Optimum prior_model_optimum(const LqtTask& task, const plant::LtiParams& prior, double dt,
                            const Eigen::MatrixXd& K_supervisor) {
  if (prior.A.rows() != task.n || prior.A.cols() != task.n || prior.B.rows() != task.n ||
      prior.B.cols() != task.m)
    throw std::invalid_argument("prior model: A must be n x n and B n x m for the task's plant");
  plant::LtiParams p = prior;
  p.state_names.clear();
  p.input_names.clear();
  const plant::LtiModel model = plant::discretise(plant::make_lti(p), dt);
  LqtTask prior_task = task;
  prior_task.T.topLeftCorner(task.n, task.n) = model.A;
  prior_task.B1.topRows(task.n) = model.B;
  return lqt_optimum(prior_task, K_supervisor);
}

Eigen::MatrixXd kernel_of_gain(const Eigen::MatrixXd& K0, const Eigen::MatrixXd& R) {
  if (R.rows() != K0.rows() || R.cols() != K0.rows())
    throw std::invalid_argument("kernel_of_gain: R must be m_a x m_a for K0's m_a rows");
  const Eigen::Index nx = K0.cols(), ma = K0.rows();
  Eigen::MatrixXd H(nx + ma, nx + ma);
  const Eigen::MatrixXd RK = R * K0;
  H.topLeftCorner(nx, nx) = Eigen::MatrixXd::Identity(nx, nx) + K0.transpose() * RK;
  H.topRightCorner(nx, ma) = RK.transpose();
  H.bottomLeftCorner(ma, nx) = RK;
  H.bottomRightCorner(ma, ma) = R;
  return H;
}

linalg::DareResult supervisor_lqr(const LqtTask& task, const Eigen::MatrixXd& Qx,
                                  const Eigen::MatrixXd& R, Eigen::MatrixXd* K_supervisor) {
  const auto ms = static_cast<Eigen::Index>(task.supervisor_inputs.size());
  *K_supervisor = Eigen::MatrixXd::Zero(ms, task.n + task.p);
  if (ms == 0) {
    linalg::DareResult ok;
    ok.status = linalg::DareStatus::kOk;
    return ok;
  }
  const Eigen::MatrixXd A = task.T.topLeftCorner(task.n, task.n);
  const Eigen::MatrixXd B = task.B1.topRows(task.n);
  auto res = linalg::solve_dare(A, B, Qx, R);
  if (res.K.size() != 0)
    for (Eigen::Index i = 0; i < ms; ++i)
      K_supervisor->row(i).head(task.n) = res.K.row(task.supervisor_inputs[static_cast<std::size_t>(i)]);
  return res;
}

}  // namespace scl::agent
