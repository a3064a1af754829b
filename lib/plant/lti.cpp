#include "plant/lti.hpp"

#include <cmath>
#include <set>
#include <stdexcept>

#include "linalg/zoh.hpp"

namespace scl::plant {

int index_of(const std::vector<std::string>& names, const std::string& name) {
  for (std::size_t i = 0; i < names.size(); ++i)
    if (names[i] == name) return static_cast<int>(i);
  return -1;
}

namespace {
std::vector<std::string> default_names(const std::string& prefix, Eigen::Index count) {
  std::vector<std::string> out;
  for (Eigen::Index i = 0; i < count; ++i) out.push_back(prefix + std::to_string(i));
  return out;
}
void check_unique(const std::vector<std::string>& names, const char* what) {
  std::set<std::string> seen(names.begin(), names.end());
  if (seen.size() != names.size())
    throw std::invalid_argument(std::string(what) + " names must be unique");
}
}  // namespace

LtiModel make_lti(const LtiParams& p) {
  const Eigen::Index n = p.A.rows();
  if (n == 0 || p.A.cols() != n) throw std::invalid_argument("A must be square and non-empty");
  if (p.B.rows() != n || p.B.cols() == 0)
    throw std::invalid_argument("B must have as many rows as A and at least one column");
  LtiModel m;
  m.A = p.A;
  m.B = p.B;
  m.discrete = p.discrete;
  m.state_names = p.state_names.empty() ? default_names("x", n) : p.state_names;
  m.input_names = p.input_names.empty() ? default_names("u", p.B.cols()) : p.input_names;
  if (static_cast<Eigen::Index>(m.state_names.size()) != n)
    throw std::invalid_argument("state_names must have one name per row of A");
  if (static_cast<Eigen::Index>(m.input_names.size()) != p.B.cols())
    throw std::invalid_argument("input_names must have one name per column of B");
  check_unique(m.state_names, "state");
  check_unique(m.input_names, "input");
  return m;
}

LtiModel discretise(const LtiModel& model, double dt) {
  if (model.discrete) {
    if (model.dt > 0.0 && std::abs(model.dt - dt) > 1e-12 * dt)
      throw std::invalid_argument("discrete model has a different sample time");
    LtiModel out = model;
    out.dt = dt;
    return out;
  }
  const auto d = linalg::zoh(model.A, model.B, dt);
  LtiModel out = model;
  out.A = d.A;
  out.B = d.B;
  out.discrete = true;
  out.dt = dt;
  return out;
}

Plant::Plant(LtiModel discrete_model)
    : model_(std::move(discrete_model)),
      x_(Eigen::VectorXd::Zero(model_.n())),
      next_(Eigen::VectorXd::Zero(model_.n())) {
  if (!model_.discrete) throw std::invalid_argument("Plant needs a discrete model");
}

}  // namespace scl::plant
