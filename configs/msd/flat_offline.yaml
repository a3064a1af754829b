# Flat offline learning on the unstable 3-MSD of thesis Table 1 (§8.2): three episodes of 10 s,
# the plant reset to a fresh random initial state at each episode while the kernel is kept
# (thesis: 96 % stabilising). Everything else as configs/msd/flat_online.yaml.
# Q = 1e5 per error, R = 10, γ = 0.8, PE N(0, 1.5), bounds ±5 N (thesis §8.2, Tables 1–2).
# Reference frequency: not stated in the thesis; ω = 1 rad/s as in every MSD config.
# Measurement noise: off; `--set stages[0].noise.std=0.0012` turns it on.
# sample_factor 3: epochs of 3·d(d+1)/2 transitions (the thesis' sensitivity study uses 5, which
# gives fewer updates per stage; `--set` it to compare).
name: flat_offline
description: "3-MSD (Table 1), flat offline VI, 3 x 10 s episodes (thesis §8.2)"
seed: 1
stages:
  - name: flat_offline
    dt: 0.01
    duration: 10
    episodes: 3
    plant:
      type: mass_spring_damper
      masses:
        - {name: m1, m: 0.3, k: -1, c: 6}
        - {name: m2, m: 0.8, k: 3, c: -1}
        - {name: m3, m: 0.4, k: 4, c: 3}
    reference:
      - {name: ref, amplitude: 0.1, frequency: 1.0, unit: rad/s, phase: [-1.5707963267948966, 1.5707963267948966]}
    agent:
      inputs: [m1.f, m2.f, m3.f]
      algorithm: vi
      discount: 0.8
      sample_factor: 3
      estimator: epoch  # the thesis' per-epoch least squares (noise free: exact)
    task:
      errors:
        - {state: m1.x, weight: 1.0e5}
        - {state: m2.x, weight: 1.0e5}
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
