# Stage 1 of the MSD curriculum on its own (SPEC §7, thesis §8.3): mass 3 of the Table 1 system
# alone on the wall (stable 1-MSD), its position tracking a 0.1 m sinusoid, 50 s online.
# Weights Q = 1e5, R = 10, γ = 0.8, PE N(0, 1.5), bounds ±5 N, x0 ∈ [−0.2, 0.2] m,
# v0 ∈ [−0.25, 0.25] m/s (thesis §8.2, Table 2). The thesis does not state the reference
# frequency of the MSD task; scl uses ω = 1 rad/s (the authors' configs label rad/s as "Hz").
# Noise free: the learned gain must reach the DARE optimum K* of this task.
# sample_factor 3: epochs of 3·d(d+1)/2 transitions (the thesis' sensitivity study uses 5, which
# gives fewer updates per stage; `--set` it to compare).
name: one_mass
description: "1-MSD (mass m3 alone), online VI, 50 s, no noise (thesis ch. 8, SPEC §7 stage 1)"
seed: 1
stages:
  - name: one_mass
    dt: 0.01
    duration: 50
    plant:
      type: mass_spring_damper
      masses:
        - {name: m3, m: 0.4, k: 4, c: 3}
    reference:
      - {name: ref, amplitude: 0.1, frequency: 1.0, unit: rad/s, phase: [-1.5707963267948966, 1.5707963267948966]}
    agent:
      inputs: [m3.f]
      algorithm: vi
      discount: 0.8
      sample_factor: 3
      estimator: epoch  # the thesis' per-epoch least squares (noise free: exact)
    task:
      errors:
        - {state: m3.x, reference: ref, weight: 1.0e5}
      input_weight: 10
    excitation: {type: gaussian, mean: 0, std: 1.5}
    noise: {mean: 0, std: 0}
    bounds: {lower: -5, upper: 5}
    initial_state:
      - {states: ["*.x"], range: [-0.2, 0.2]}
      - {states: ["*.v"], range: [-0.25, 0.25]}
    fatal_bounds:
      - {state: m3.x, range: [-0.5, 0.5]}
