#pragma once
// Linear time-invariant plant models with named states and inputs (SPEC §2).
#include <Eigen/Dense>
#include <string>
#include <variant>
#include <vector>

namespace scl::plant {

/// Continuous model x' = A x + B u, or discrete x+ = A x + B u (see `discrete`).
struct LtiModel {
  Eigen::MatrixXd A;
  Eigen::MatrixXd B;
  std::vector<std::string> state_names;
  std::vector<std::string> input_names;
  bool discrete{false};
  double dt{0.0};  ///< sample time when discrete
  Eigen::Index n() const { return A.rows(); }
  Eigen::Index m() const { return B.cols(); }
};

/// Generic LTI plant given in the config.
struct LtiParams {
  Eigen::MatrixXd A;
  Eigen::MatrixXd B;
  std::vector<std::string> state_names;  ///< empty: x0, x1, ...
  std::vector<std::string> input_names;  ///< empty: u0, u1, ...
  bool discrete{false};                  ///< A, B already discrete with the stage's dt
};

/// The model described by `p`. @throws std::invalid_argument on inconsistent shapes or names.
LtiModel make_lti(const LtiParams& p);

/// Discrete model with step dt: ZOH of a continuous model, or `model` itself if it is already
/// discrete with the same dt. @throws std::invalid_argument otherwise.
LtiModel discretise(const LtiModel& model, double dt);

/// Index of `name` in `names`, or -1.
int index_of(const std::vector<std::string>& names, const std::string& name);

/// Mutable simulation state of the true plant: x+ = A x + B u. No allocation in step().
class Plant {
 public:
  explicit Plant(LtiModel discrete_model);
  Plant(const Plant&) = delete;
  Plant& operator=(const Plant&) = delete;
  void reset(const Eigen::Ref<const Eigen::VectorXd>& x0) { x_ = x0; }
  void step(const Eigen::Ref<const Eigen::VectorXd>& u) {
    next_.noalias() = model_.A * x_;
    next_.noalias() += model_.B * u;
    x_.swap(next_);
  }
  const Eigen::VectorXd& state() const { return x_; }
  const LtiModel& model() const { return model_; }

 private:
  LtiModel model_;
  Eigen::VectorXd x_;
  Eigen::VectorXd next_;
};

}  // namespace scl::plant
