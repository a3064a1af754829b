# MSD safe curriculum (issue 4; thesis §8.4, Table 8.2): the curriculum of
# configs/msd/curriculum.yaml with measurement noise σ = 0.0012 on every plant state and the
# SHERPA safety filter fed by online least-squares identification (growing window).
# Identifier, two deliberate departures from the thesis (§8.5.2: first estimate after
# 9·(p² + n(n+m)) samples, √3σ "uniform" bounds), both measured on 200-run sweeps:
#  - bound: normal, lambda: 3 (3σ). With √3σ the interval model holds every true parameter in
#    only 16 % of the recorded steps of stage 3 (mean coverage 96.9 %: about 2 of 58 parameters
#    outside), so SHERPA's certificates rest on a model that does not contain the plant; with
#    3σ it holds all of them in 93 % of the steps (coverage 99.9 %).
#  - sample_factor: 2 (first model after 1.16 s in stage 3 instead of 5.22 s). Before the first
#    model SHERPA cannot act; with 9, 16 of 200 runs entered the FSS in that window (none with
#    2) because the transferred policy does not yet control the new mass.
# scl option, on here: excite_last_resort — the (uncertified) last resort adds the agent's
# excitation sample, so the agent keeps learning from excited data through long interventions
# (stabilising after stage 3, seeds 1–200: 91.0 % with it, 82.0 % without).
# scl option, on here: last_resort_search_every: 2 — in a run of last-resort steps (nothing
# certifies, the last resort is applied) only every second step searches; the thesis searches
# every step (1). Over seeds 1–1000 the two settings stabilise 94.0 % [92.4, 95.3] (2) and
# 92.6 % [90.8, 94.1] (1) after stage 3, 5 runs of 1000 have FSS steps with each and none after
# a certificate, and the search work drops by a third (sweep wall time −28 %; `scl bench`:
# SHERPA costs ~4.2x instead of ~5.4x the filter-off run). On seeds 1–200: 91.0 % (2), 96.0 %
# (1), no FSS step in either.
# scl option, on here (issue 17): sysid.estimator: instrumental, lambda: 4 — least squares on the
#    noisy measurements is biased (errors in variables; the feedback makes u_k correlated with
#    the noise too), so its 3σ bounds held every true parameter of stage 3 in only 69.7 % of the
#    recorded steps (seeds 1–200); wider bounds do not cure a bias (λ = 4: 92.6 %). The
#    instrumental estimator (2SLS with instruments [y_{k−1}; u_{k−1}; e_k], MA(1) sandwich
#    covariance; docs/safety.md) is consistent and its σ is calibrated
#    (final errors / σ: standard deviation 0.99 over 50 runs), so λ is chosen for simultaneous
#    coverage of stage 3's 58 parameters: at λ = 3 all of them hold in 84.7 % of the steps
#    (0.9973⁵⁸ ≈ 86 %), at λ = 4 in 99.3 % (seeds 1–1000: 99.65 / 99.43 / 99.28 % in stages 1–3).
#    `--set defaults.sysid.estimator=least_squares --set defaults.sysid.lambda=3` for the identifier before issue 17.
# For the thesis' identifier use --set defaults.sysid.estimator=least_squares --set defaults.sysid.sample_factor=9 --set defaults.sysid.bound=uniform.
# scl extension, on here: sysid.carry (issue 17) — stages 2 and 3 start from the previous stage's
# final interval model, by signal name (carried entries widened by 0.01; the new mass's entries
# I ± 1 and 0 ± 1), intersected with every solve, so SHERPA is active from their first step
# instead of after the first estimate (1.16 s in stage 3). Seeds 1–1000: runs with FSS steps in
# stages 2–3 0 (5 runs in all stages and 4 before stage 3's first model without it), one run
# (seed 344, stage 1, which has nothing to carry) with 23; stabilising after stage 3 1000/1000
# (94.0 % without); certified share of the filter-active steps 94.3 % (stage 2), 89.9 % (stage 3).
# With the instrumental identifier above (as shipped), seeds 1–1000: no run with an FSS step in any
# stage, 1000/1000 stabilising after every stage, certified share 99.9 / 97.2 / 96.1 %.
# `--set defaults.sysid.carry.enabled=false` restores the unfiltered start of each stage.
# SHERPA, Table 8.2: 10 backup candidates per certification, 10 action tries, backup store of 10,
# projection 16–21 steps (the authors' code accepts 16–21 for the thesis' "20"), FSS ±0.5 m on
# the restricted state m3.x (the last mass), sensor reach 0.1 m, α = 10 % random candidates,
# δ = 0.2 on every position and velocity. Options for the original's flaws (each documented in
# docs/safety.md): keep_excitation false (the original drops the PE during interventions; set it
# true for the thesis' recommendation), noise_in_initial true, include_supervisor true.
# scl extension, on here: model_backup true — the certainty-equivalent LQT gain of the identified
# model is the second backup candidate (after the agent's gain), and the last resort applies it
# (last_resort: model_gain) instead of an uncertified gain. For the thesis' candidate set use
#   --set defaults.safety.model_backup=false --set defaults.safety.last_resort=backup_gain
# Otherwise as configs/msd/curriculum.yaml: 1-MSD (mass m3 alone) → 2-MSD (m2, m3) → 3-MSD
# (Table 1), each new mass inserted at the wall, 50 s online per stage. The last
# mass tracks a 0.1 m sinusoid, the others are regulated. Kernel entries are carried from stage
# to stage by signal name (m3.x, m3.v, m3.f, ref, ...); new entries start from identity.
# Q = 1e5 per error, R = 10, γ = 0.8, PE N(0, 1.5), bounds ±5 N, x0 ∈ [−0.2, 0.2] m,
# v0 ∈ [−0.25, 0.25] m/s (thesis §8.2–8.3, Tables 1–2). The reference frequency is not stated
# in the thesis; ω = 1 rad/s as in every MSD config. Stage masses: m2 (m = 0.8, k = 3, c = −1)
# and m1 (m = 0.3, k = −1, c = 6) of Table 1; mass m3 alone is stable ({−1.734, −5.766}).
# Agent sample_factor 20: epochs of 20·d(d+1)/2 transitions, as in the authors' noisy-curriculum
# configuration (Configurations/MSD_CurL_Noise.py; the thesis does not state it). With the
# noise-free curriculum's 3, the noisy VI regressions of 3·d(d+1)/2 samples diverge.
name: safe_curriculum
description: "MSD curriculum with noise 0.0012 and SHERPA (thesis §8.4, Table 8.2)"
seed: 1
defaults:
  dt: 0.01
  duration: 50
  reference:
    - {name: ref, amplitude: 0.1, frequency: 1.0, unit: rad/s, phase: [-1.5707963267948966, 1.5707963267948966]}
  agent:
    algorithm: vi
    discount: 0.8
    sample_factor: 20
    # scl's all-data estimator (docs/method.md, "Learning under measurement noise"): the first update
    # after one epoch (20 · (d(d+1)/2 + 1) steps), then one VI sweep on all the stage's data every
    # 100 steps (1 s). Measured against the thesis' per-epoch estimator (`estimator: epoch`).
    # Instrument: two-stage least squares (consistent under the noise); against least squares
    # (`instrument: none`) over seeds 1-400 its stage-3 gain is closer to K* in 62-64 % of the
    # seeds (median ratio 0.91-0.94), and with longer stages it keeps converging where least
    # squares stops at its bias (scripts/estimator-curve).
    estimator: all_data
    instrument: lagged_2sls
    update_every: 100
    sweeps: 1  # one VI sweep per update (what `auto` also gives the instrumental variants)
  excitation: {type: gaussian, mean: 0, std: 1.5}
  noise: {mean: 0, std: 0.0012}
  bounds: {lower: -5, upper: 5}
  initial_state:
    - {states: ["*.x"], range: [-0.2, 0.2]}
    - {states: ["*.v"], range: [-0.25, 0.25]}
  fatal_bounds:
    - {state: m3.x, range: [-0.5, 0.5]}
  transfer: {enabled: true, new_entries: identity}
  sysid: {window: growing, estimator: instrumental, sample_factor: 2, bound: normal, lambda: 4, carry: {enabled: true}}
  safety:
    type: sherpa
    restricted: [m3.x]
    sensor_reach: 0.1
    closeness:
      - {states: ["*.x", "*.v"], delta: 0.2}
    # scl option, on here (issue 17): the closeness check searches every δ-cell that can hold a
    # visited state within δ of the projection's end (exact), not only the end's own cell (the
    # original). Measured over seeds 1-200 before the model carry-over: certified share of the
    # filter-active steps in stage 3 95.7 % against 91.8 %, no FSS step with either, and the
    # sweep faster (fewer failed searches). `--set defaults.safety.closeness_search=cell` for the
    # original.
    closeness_search: neighbours
    horizon: [16, 21]
    backup_tries: 10
    action_tries: 10
    max_backups: 10
    perturbation: 0.15
    random_probability: 0.1
    keep_excitation: false
    noise_in_initial: true
    include_supervisor: true
    model_backup: true
    last_resort: model_gain
    excite_last_resort: true
    last_resort_search_every: 2
stages:
  - name: one_mass
    plant:
      type: mass_spring_damper
      masses:
        - {name: m3, m: 0.4, k: 4, c: 3}
    agent: {inputs: [m3.f]}
    task:
      errors:
        - {state: m3.x, reference: ref, weight: 1.0e5}
      input_weight: 10
  - name: two_masses
    plant:
      type: mass_spring_damper
      masses:
        - {name: m2, m: 0.8, k: 3, c: -1}
        - {name: m3, m: 0.4, k: 4, c: 3}
    agent: {inputs: [m2.f, m3.f]}
    task:
      errors:
        - {state: m2.x, weight: 1.0e5}
        - {state: m3.x, reference: ref, weight: 1.0e5}
      input_weight: 10
  - name: three_masses
    plant:
      type: mass_spring_damper
      masses:
        - {name: m1, m: 0.3, k: -1, c: 6}
        - {name: m2, m: 0.8, k: 3, c: -1}
        - {name: m3, m: 0.4, k: 4, c: 3}
    agent: {inputs: [m1.f, m2.f, m3.f]}
    task:
      errors:
        - {state: m1.x, weight: 1.0e5}
        - {state: m2.x, weight: 1.0e5}
        - {state: m3.x, reference: ref, weight: 1.0e5}
      input_weight: 10
