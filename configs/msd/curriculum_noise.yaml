# MSD curriculum with measurement noise σ = 0.0012 on every plant state and no safety filter
# (issue 3; the thesis saw unstable learning here, SPEC §8). Otherwise configs/msd/curriculum.yaml:
# MSD curriculum (SPEC §7, thesis §8.3): 1-MSD (mass m3 alone, stable) → 2-MSD (m2, m3) →
# 3-MSD (Table 1), each new mass inserted at the wall, 50 s online per stage, no noise. The last
# mass tracks a 0.1 m sinusoid, the others are regulated. Kernel entries are carried from stage
# to stage by signal name (m3.x, m3.v, m3.f, ref, ...); new entries start from identity.
# Q = 1e5 per error, R = 10, γ = 0.8, PE N(0, 1.5), bounds ±5 N, x0 ∈ [−0.2, 0.2] m,
# v0 ∈ [−0.25, 0.25] m/s (thesis §8.2–8.3, Tables 1–2). The reference frequency is not stated
# in the thesis; ω = 1 rad/s as in every MSD config. Stage masses: m2 (m = 0.8, k = 3, c = −1)
# and m1 (m = 0.3, k = −1, c = 6) of Table 1; mass m3 alone is stable ({−1.734, −5.766}).
# Agent sample_factor 20, as in the authors' noisy-curriculum configuration
# (Configurations/MSD_CurL_Noise.py) and in configs/msd/safe_curriculum.yaml, of which this is the
# no-filter baseline; with the noise-free curriculum's 3 the noisy VI regressions diverge.
name: curriculum_noise
description: "MSD curriculum 1 -> 2 -> 3 masses, 50 s per stage, measurement noise 0.0012, no filter"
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
  # The identifier of `--set defaults.agent.algorithm=model_based` (no filter here, so the
  # model-free learner as shipped runs no identifier): the instrumental estimator, consistent
  # under the noise. Seeds 1-400, stage-3 median gain error 0.029 (least squares: 0.038).
  sysid: {estimator: instrumental}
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
