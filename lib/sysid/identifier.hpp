#pragma once
// The online identifier as the experiment layer sees it (SPEC §5): observe a measured transition,
// read the interval model. Implementations: LeastSquaresIdentifier (least_squares_identifier.hpp)
// and InstrumentalIdentifier (instrumental_identifier.hpp); make_identifier picks one from
// IdentifierOptions::estimator.
#include <Eigen/Dense>
#include <cstdint>
#include <memory>

#include "sysid/uncertain_model.hpp"

namespace scl::sysid {

struct IdentifierOptions;

class Identifier {
 public:
  virtual ~Identifier() = default;

  /// Records (x_k, u_k) -> x_{k+1} and r_k -> r_{k+1}; `exogenous` holds signals of step k that
  /// are independent of the measurement noise (the excitation sample; size as constructed, may
  /// be empty), which an instrumental-variable estimator may use as instruments. Returns true if
  /// model() is valid after this sample. Does not allocate.
  virtual bool observe(const Eigen::Ref<const Eigen::VectorXd>& x,
                       const Eigen::Ref<const Eigen::VectorXd>& u,
                       const Eigen::Ref<const Eigen::VectorXd>& x_next,
                       const Eigen::Ref<const Eigen::VectorXd>& r,
                       const Eigen::Ref<const Eigen::VectorXd>& r_next,
                       const Eigen::Ref<const Eigen::VectorXd>& exogenous) = 0;
  virtual const UncertainModel& model() const = 0;
  /// Number of solves attempted so far (changes when the model may have changed).
  virtual std::int64_t updates() const = 0;
  /// Forgets everything (new stage); the options and sizes are kept.
  virtual void reset() = 0;
};

/// The identifier options.estimator names, for n states, m inputs, p reference states and
/// `exogenous` exogenous signals per sample (used by the instrumental estimator only).
/// @throws std::invalid_argument as the chosen identifier's constructor.
std::unique_ptr<Identifier> make_identifier(const IdentifierOptions& options, Eigen::Index n,
                                            Eigen::Index m, Eigen::Index p, Eigen::Index exogenous);

}  // namespace scl::sysid
