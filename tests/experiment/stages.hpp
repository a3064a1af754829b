#pragma once
// Small stages for the tests of the stage runner's parts.
#include <cmath>

#include "experiment/spec.hpp"

namespace scl_test {

/// 1-MSD (mass 3 alone) tracking a sinusoid, bounded inputs, a fatal bound on its position.
inline scl::experiment::StageSpec one_mass_stage() {
  scl::experiment::StageSpec s;
  s.name = "one_mass";
  s.dt = 0.01;
  s.duration = 5;
  scl::plant::MsdParams msd;
  msd.masses = {{"m3", 0.4, 4, 3}};
  s.plant = msd;
  s.reference.sinusoids = {{"ref", 0.1, 1.0, -M_PI / 2, M_PI / 2}};
  s.task.errors = {{"m3.x", "ref", 1e5}};
  s.task.agent_inputs = {"m3.f"};
  s.task.input_weight = {10};
  s.task.discount = 0.8;
  s.learner.sample_factor = 5;
  s.excitation = scl::signal::GaussianExcitation{{0.0}, {1.5}};
  s.bounds = {{-5}, {5}};
  s.initial_state = {{{"*.x"}, -0.2, 0.2}, {{"*.v"}, -0.25, 0.25}};
  s.fatal_bounds = {{"m3.x", -0.5, 0.5}};
  return s;
}

/// 2-MSD, the agent on the outer mass, an LQR supervisor on the inner one.
inline scl::experiment::StageSpec two_mass_supervised_stage() {
  scl::experiment::StageSpec s = one_mass_stage();
  scl::plant::MsdParams msd;
  msd.masses = {{"m2", 0.8, 3, 1}, {"m3", 0.4, 4, 3}};
  s.plant = msd;
  s.task.errors = {{"m2.x", "", 1e5}, {"m3.x", "ref", 1e5}};
  s.task.agent_inputs = {"m3.f"};
  s.supervisor = scl::experiment::LqrSupervisor{{1e3}, {1.0}};
  return s;
}

/// one_mass_stage with SHERPA (m3.x restricted, closeness 0.2) and measurement noise 0.001.
inline scl::experiment::StageSpec safe_one_mass_stage() {
  scl::experiment::StageSpec spec = one_mass_stage();
  scl::experiment::SherpaSpec sherpa;
  sherpa.restricted = {"m3.x"};
  sherpa.closeness = {{{"m3.*"}, 0.2}};
  spec.safety = sherpa;
  spec.noise.std = {0.001};
  return spec;
}

}  // namespace scl_test
