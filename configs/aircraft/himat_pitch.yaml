# Primary flight control of a published aircraft model beyond the thesis: the pitch axis of NASA's
# HiMAT (Highly Maneuverable Aircraft Technology) remotely piloted research vehicle, a generic-LTI
# example learned online (docs/own-plant.md).
#
# Source of the numbers (read through the project's search tool, not typed from memory):
# - MathWorks Robust Control Toolbox demo hmatdemo.m, "H-Infinity Fighter Design Demonstration
#   (HIMAT)", R. Y. Chiang & M. G. Safonov 3/88, Copyright 1988-2004 The MathWorks: the matrices
#   ag, bg below, every digit, and "State-Space of the fighter pitch axis (trimmed @ 25000 ft,
#   0.9 mach)"; the same demo series' sltrdemo.m has the same ag, bg.
# - MathWorks documentation, Robust Control Toolbox, "Loop-Shaping Controller Design"
#   (mathworks.com/help/robust/gs/loop-shaping-controller-synthesis.html), "the two-input,
#   two-output NASA HiMAT aircraft model [1]": the same A (the rows we could read agree) and the
#   states below. It cites the model's origin as its reference [1], which we have not read.
# Flight condition: trimmed at 25 000 ft, Mach 0.9 (hmatdemo.m). Inputs: elevon and canard
# commands (the demo's δe, δc; rad), each through a first-order actuator 30/(s + 30). The
# documentation lists the states x = [x1 … x6] with x2 = α (angle of attack), x3 = θ̇ (pitch
# rate), x4 = θ (attitude angle), x5, x6 = x_e, x_c the elevator and canard actuator states (the
# outputs are C = [x2; x4]); the symbol of x1 is garbled in the copy we read. Its row has −32.09
# (ft/s²) on θ, the gravity term of a forward-speed equation, so scl calls it `v` (ft/s; our
# reading, not the source's words).
# Open loop (eig of A): 0.6898 ± 0.2488j (unstable, Mα = 11.72 > 0: statically unstable),
# −0.2578, −5.6757, −30, −30. So online learning cannot start from the open loop (K0 = 0).
#
# Choices scl makes (none comes from the source):
# - Task: θ tracks a 0.02 rad (1.1°) sinusoid at 0.5 rad/s (weight 100); α and q are regulated
#   (weights 10 and 1), v lightly (1e-3); R = 1 per input. dt = 0.01 s, γ = 0.995 (a 2 s horizon,
#   dt/(1 − γ)): the discounted K* stabilises the true plant (`scl optimum`: no warning).
# - Stabilising start: policy iteration from the LQT gain of a stated prior model, the published A
#   with its three aerodynamic rows (v, α, q) scaled by 0.8 (a 20 % error in every aerodynamic
#   derivative, an assumption of this example) and the published B. Its gain stabilises the true
#   plant (`scl validate` would warn otherwise); the learner never sees the true model.
# - Excitation N(0, 0.02 rad) on both inputs; x0: v ∈ [−1, 1] ft/s, α, q, θ ∈ [−0.02, 0.02];
#   60 s online, all-data estimator (noise free), bounds ±0.5 rad, divergence_limit 1e3 (1000 ft/s
#   or rad is far beyond this linear model's validity).
name: aircraft/himat_pitch
description: "NASA HiMAT pitch axis (25 000 ft, Mach 0.9; MathWorks hmatdemo.m), theta tracking, online PI from a prior model's LQT gain"
seed: 1
stages:
  - name: himat_pitch
    dt: 0.01
    duration: 60
    divergence_limit: 1.0e3
    plant:
      type: lti
      states: [v, alpha, q, theta, x_e, x_c]
      inputs: [elevon, canard]
      A:
        - [-2.2567e-02, -3.6617e+01, -1.8897e+01, -3.2090e+01, 3.2509e+00, -7.6257e-01]
        - [9.2572e-05, -1.8997e+00, 9.8312e-01, -7.2562e-04, -1.7080e-01, -4.9652e-03]
        - [1.2338e-02, 1.1720e+01, -2.6316e+00, 8.7582e-04, -3.1604e+01, 2.2396e+01]
        - [0, 0, 1, 0, 0, 0]
        - [0, 0, 0, 0, -30, 0]
        - [0, 0, 0, 0, 0, -30]
      B:
        - [0, 0]
        - [0, 0]
        - [0, 0]
        - [0, 0]
        - [30, 0]
        - [0, 30]
    reference:
      - {name: theta_ref, amplitude: 0.02, frequency: 0.5, unit: rad/s, phase: [0, 6.283185307179586]}
    agent:
      inputs: [elevon, canard]
      algorithm: pi
      discount: 0.995
      sample_factor: 2
      initial_policy:
        type: prior_model
        A:  # the published A, rows v, alpha, q times 0.8
          - [-1.80536e-02, -2.92936e+01, -1.51176e+01, -2.56720e+01, 2.60072e+00, -6.10056e-01]
          - [7.40576e-05, -1.51976e+00, 7.86496e-01, -5.80496e-04, -1.36640e-01, -3.97216e-03]
          - [9.87040e-03, 9.37600e+00, -2.10528e+00, 7.00656e-04, -2.52832e+01, 1.79168e+01]
          - [0, 0, 1, 0, 0, 0]
          - [0, 0, 0, 0, -30, 0]
          - [0, 0, 0, 0, 0, -30]
        B: [[0, 0], [0, 0], [0, 0], [0, 0], [30, 0], [0, 30]]
    task:
      errors:
        - {state: theta, reference: theta_ref, weight: 100}
        - {state: alpha, weight: 10}
        - {state: q, weight: 1}
        - {state: v, weight: 1.0e-3}
      input_weight: 1
    excitation: {type: gaussian, mean: 0, std: 0.02}
    noise: {mean: 0, std: 0}
    bounds: {lower: -0.5, upper: 0.5}
    initial_state:
      - {states: [v], range: [-1, 1]}
      - {states: [alpha, q, theta], range: [-0.02, 0.02]}
