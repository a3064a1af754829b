#include "experiment/stage_runner.hpp"

#include <spdlog/spdlog.h>

#include <chrono>

#include "experiment/model_handoff.hpp"
#include "experiment/model_prior.hpp"
#include "experiment/recorder.hpp"
#include "experiment/safety_setup.hpp"

namespace scl::experiment {

Carry carry_from(const StageRecord& rec, const PlantSpec& plant) {
  Carry carry;
  carry.H = rec.final_H;
  carry.kernel_names = rec.kernel_names;
  carry.supervisor_K = rec.supervisor_K;
  carry.supervisor_input_names = rec.supervisor_input_names;
  carry.X_names = rec.state_names;
  carry.X_names.insert(carry.X_names.end(), rec.reference_names.begin(), rec.reference_names.end());
  carry.plant = &plant;
  carry.model = rec.final_model;
  carry.state_names = rec.state_names;
  carry.input_names = rec.input_names;
  return carry;
}

namespace {

// Lap timer of the step loop: lap(part) charges the time since the previous lap to `part`. With
// kProfile false every member is empty and the loop compiles as if it were not there.
template <bool kProfile>
class Laps {
 public:
  explicit Laps(StageProfile* profile) : profile_(profile) {
    if constexpr (kProfile) last_ = std::chrono::steady_clock::now();
  }
  void lap(StageProfile::Part part) {
    if constexpr (kProfile) {
      const auto now = std::chrono::steady_clock::now();
      profile_->seconds[part] += std::chrono::duration<double>(now - last_).count();
      ++profile_->calls[part];
      last_ = now;
    }
  }

 private:
  StageProfile* profile_;
  std::chrono::steady_clock::time_point last_{};
};

// The step loop; returns the number of steps simulated.
template <bool kProfile>
std::int64_t run_steps(const StageSpec& spec, const StageContext& ctx, Environment& env,
                       LearningAgent& agent, safety::SafetyFilter& filter, ModelHandoff& handoff,
                       Recorder& rec) {
  using P = StageProfile;
  Laps<kProfile> laps(ctx.profile);
  const Eigen::Index nx = agent.task().n + agent.task().p;
  // Sized once: the loop does not allocate.
  Eigen::VectorXd y(nx), y_next(nx), u(agent.task().m), u_free(agent.task().m);
  const std::int64_t per_episode = spec.steps(), total = rec.capacity();
  std::int64_t k = 0;
  bool stopped = false;
  laps.lap(P::kSetup);
  for (int ep = 0; ep < spec.episodes && !stopped; ++ep) {
    env.reset(y);
    laps.lap(P::kEnvironment);
    for (std::int64_t s = 0; s < per_episode; ++s, ++k) {
      if (ctx.stop != nullptr && ctx.stop->load(std::memory_order_relaxed)) {
        stopped = true;
        break;
      }
      agent.act(y, u);
      laps.lap(P::kAgentAct);
      filter.observe(y);
      laps.lap(P::kFilter);
      if (agent.holding()) {
        // Hand the held inputs over once the filter would approve the agent's own action.
        u_free = agent.free_proposal();
        env.saturate(u_free);
        if (filter.would_approve(safety::StepInput{y, agent.full_gain(), agent.excitation()},
                                 u_free)) {
          agent.release();
          u = agent.free_proposal();
          rec.hold_released(static_cast<double>(s) * spec.dt);
        } else {
          rec.held();
        }
        laps.lap(P::kFilter);
      }
      rec.proposal(k, u);
      laps.lap(P::kRecorder);
      env.saturate(u);
      laps.lap(P::kEnvironment);
      const safety::Decision decision = filter.filter(
          safety::StepInput{y, agent.applied_gain(), agent.excitation(), &agent.held_gain()}, u);
      // The last resort flew the held policy: it stays with it until the filter would approve
      // the agent again.
      if (decision.backup_source == safety::BackupSource::kHeldPolicy) agent.hold_again();
      laps.lap(P::kFilter);
      const double cost = agent.cost(y, u);
      laps.lap(P::kAgentAct);
      rec.step(k, static_cast<double>(s) * spec.dt, ep, env, y, u, cost, decision);
      laps.lap(P::kRecorder);

      env.step(u, y_next);
      laps.lap(P::kEnvironment);
      const double t_next = static_cast<double>(s + 1) * spec.dt;
      if (handoff.enabled()) {
        const ModelHandoff::Step id_step = handoff.observe(y, u, y_next, agent.excitation(), k);
        laps.lap(P::kIdentifier);
        rec.identification(k, t_next, id_step, handoff.model());
        laps.lap(P::kRecorder);
      }
      const agent::UpdateOutcome outcome = agent.observe(y, cost, y_next);
      laps.lap(outcome.attempted() ? P::kAgentUpdate : P::kAgentStatistics);
      if (outcome.attempted()) {
        rec.update(t_next, outcome, agent);
        laps.lap(P::kRecorder);
      }
      y.swap(y_next);

      if (env.diverged(spec.divergence_limit)) {
        rec.diverged(t_next, ep, spec.divergence_limit);
        ++k;  // this step was simulated
        stopped = true;
        break;
      }
      if (ctx.progress && (k + 1) % ctx.progress_every == 0) ctx.progress(k + 1, total);
      laps.lap(P::kEnvironment);
    }
  }
  if constexpr (kProfile) ctx.profile->steps += k;
  return k;
}

}  // namespace

StageRecord run_stage(const StageSpec& spec, const StageContext& ctx) {
  const auto wall_start = std::chrono::steady_clock::now();
  Environment env(spec, ctx.seed, ctx.stage_index);
  LearningAgent agent(spec, env, ctx.previous, ctx.seed, ctx.stage_index);
  if (ctx.log && agent.transfer())
    ctx.log->info("stage {}: {}", ctx.stage_index, agent.transfer()->note);
  if (ctx.log && !agent.initial_note().empty())
    ctx.log->info("stage {}: {}", ctx.stage_index, agent.initial_note());
  const SafetySetup safety = make_safety_filter(spec, agent.task(), env, ctx.seed, ctx.stage_index);
  safety::SafetyFilter& filter = *safety.filter;
  ModelHandoff handoff(spec, agent.task(), agent.supervisor_K(), filter, ctx.model_solve);
  if (handoff.enabled() && spec.sysid.carry.enabled && ctx.previous != nullptr) {
    const Carry& prev = *ctx.previous;
    handoff.set_prior(carried_prior(spec.sysid.carry, prev.model, prev.state_names,
                                    prev.input_names, env.model().state_names,
                                    env.model().input_names, env.reference().F()));
  }
  // The model-based learner solves the Riccati equation of the same identification the filter
  // gets: one identifier per stage.
  if (agent.model_based()) agent.set_model_source(&handoff.estimate(), ctx.model_solve);
  Recorder rec(spec, ctx.seed, ctx.stage_index, env, agent, safety, handoff, ctx.log, ctx.sink);

  std::int64_t k = 0;
  if (ctx.profile == nullptr) {
    k = run_steps<false>(spec, ctx, env, agent, filter, handoff, rec);
    return rec.finish(k, agent, handoff, wall_start);
  }
  StageProfile& prof = *ctx.profile;
  // Set-up up to here: charged to kSetup by the loop's first lap, from wall_start.
  prof.seconds[StageProfile::kSetup] +=
      std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();
  filter.set_profile(&prof.filter);
  handoff.set_profile(&prof);
  k = run_steps<true>(spec, ctx, env, agent, filter, handoff, rec);
  filter.set_profile(nullptr);
  handoff.set_profile(nullptr);
  const auto finish_start = std::chrono::steady_clock::now();
  StageRecord out = rec.finish(k, agent, handoff, wall_start);
  prof.seconds[StageProfile::kFinish] +=
      std::chrono::duration<double>(std::chrono::steady_clock::now() - finish_start).count();
  ++prof.calls[StageProfile::kFinish];
  return out;
}

}  // namespace scl::experiment
