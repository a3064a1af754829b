// The identifier's hot loop does not allocate (STYLE "Hot loops"; SPEC §5): this binary compiles
// lib/sysid with EIGEN_RUNTIME_NO_MALLOC and NDEBUG undefined, so any Eigen heap allocation while
// allocation is forbidden aborts the test.
#include <catch2/catch.hpp>

#include <limits>

#include "common/rng.hpp"
#include "sysid/least_squares_identifier.hpp"
#include "sysid_test_util.hpp"

#ifndef EIGEN_RUNTIME_NO_MALLOC
#error "build this test with EIGEN_RUNTIME_NO_MALLOC"
#endif

namespace t = scl::sysid::test;
using scl::sysid::IdentifierOptions;
using scl::sysid::LeastSquaresIdentifier;
using scl::sysid::Window;

TEST_CASE("observe() does not allocate, for every window", "[sysid][no_malloc]") {
  scl::Rng rng(91);
  const t::System sys = t::random_system(rng, 6, 3);
  t::SimOptions sim;
  sim.process_noise = 0.05;
  const t::Data d = t::simulate(sys, 1600, rng, sim);
  const Eigen::VectorXd zero_u = Eigen::VectorXd::Zero(3);
  Eigen::VectorXd bad = d.X.col(0);
  bad(2) = std::numeric_limits<double>::quiet_NaN();
  for (Window w : {Window::kGrowing, Window::kSliding, Window::kForgetting}) {
    IdentifierOptions o;
    o.window = w;
    o.window_length = 300;
    o.sample_factor = 1.0;
    LeastSquaresIdentifier id(o, 6, 3, 2);
    Eigen::internal::set_is_malloc_allowed(false);
    for (Eigen::Index k = 0; k < 1200; ++k) {
      id.observe(d.X.col(k), d.U.col(k), d.X_next.col(k), d.R.col(k), d.R_next.col(k));
    }
    id.observe(bad, d.U.col(0), d.X_next.col(0), d.R.col(0), d.R_next.col(0));  // rejected
    for (Eigen::Index k = 1200; k < 1600; ++k) {  // singular: failed solves
      id.observe(d.X.col(k), zero_u, d.X_next.col(k), d.R.col(k), d.R_next.col(k));
    }
    id.reset();
    Eigen::internal::set_is_malloc_allowed(true);
    CHECK(id.model().samples == 0);
  }
}
