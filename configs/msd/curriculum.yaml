# MSD curriculum (SPEC §7, thesis §8.3): 1-MSD (mass m3 alone, stable) → 2-MSD (m2, m3) →
# 3-MSD (Table 1), each new mass inserted at the wall, 50 s online per stage, no noise. The last
# mass tracks a 0.1 m sinusoid, the others are regulated. Kernel entries are carried from stage
# to stage by signal name (m3.x, m3.v, m3.f, ref, ...); new entries start from identity.
# Q = 1e5 per error, R = 10, γ = 0.8, PE N(0, 1.5), bounds ±5 N, x0 ∈ [−0.2, 0.2] m,
# v0 ∈ [−0.25, 0.25] m/s (thesis §8.2–8.3, Tables 1–2). The reference frequency is not stated
# in the thesis; ω = 1 rad/s as in every MSD config. Stage masses: m2 (m = 0.8, k = 3, c = −1)
# and m1 (m = 0.3, k = −1, c = 6) of Table 1; mass m3 alone is stable ({−1.734, −5.766}).
# sample_factor 3: epochs of 3·d(d+1)/2 transitions (the thesis' sensitivity study uses 5, which
# gives fewer updates per stage; `--set` it to compare).
name: curriculum
description: "MSD curriculum 1 -> 2 -> 3 masses, 50 s per stage, no noise (thesis §8.3)"
seed: 1
defaults:
  dt: 0.01
  duration: 50
  reference:
    - {name: ref, amplitude: 0.1, frequency: 1.0, unit: rad/s, phase: [-1.5707963267948966, 1.5707963267948966]}
  agent:
    algorithm: vi
    discount: 0.8
    sample_factor: 3
    estimator: epoch  # the thesis' per-epoch least squares (noise free: exact)
  excitation: {type: gaussian, mean: 0, std: 1.5}
  noise: {mean: 0, std: 0}
  bounds: {lower: -5, upper: 5}
  initial_state:
    - {states: ["*.x"], range: [-0.2, 0.2]}
    - {states: ["*.v"], range: [-0.25, 0.25]}
  fatal_bounds:
    - {state: m3.x, range: [-0.5, 0.5]}
  transfer: {enabled: true, new_entries: identity}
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
