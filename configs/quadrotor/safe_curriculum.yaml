# Quadrotor safe curriculum (issue 4; thesis article §IV.B): configs/quadrotor/curriculum.yaml
# with the SHERPA filter on φ in stage 2 (roll) and on φ and θ in stage 3 (pitch): FSS ±30°,
# sensor reach 7.5°, closeness (ergodicity) on the states of the filtered torques only — φ, p
# and φ's references in stage 2, and θ, q, θ's references besides in stage 3 (thesis §IV.B) —
# with δ 5° on angles and 7.5° on rates and references, projection 10–120 steps;
# identification as in the MSD safe curriculum. (With ψ, r and every reference in the closeness
# test as well, the excited supervisor inputs keep those enclosures wide, and stage 2 never
# certified a backup: every step was a last resort.) Input bounds (needed by the filter, not
# given in the thesis): |f_t| <= 1000 N, |τ| <= 50 N m, wide enough not to bind the supervisor.
# Quadrotor curriculum (thesis §IV.B, Table 3, Table 5; SPEC §7): the agent takes over one
# input per stage from an LQR supervisor — τz (tracks ψ and r), then τx (φ, p), τy (θ, q) and
# f_t (z, w) — and stage 5 maps the learned force/torque policy exactly to rotor speeds,
# K_Ω = ξ⁻¹ K (kernel congruence H_Ω = diag(I, ξ)ᵀ H diag(I, ξ)), and only evaluates it.
# Plant: 8-state linearised quadrotor, thesis Table 4 (b = 2.04366e-3 N/RPM, d = 2.78893e-4 N m/RPM).
# Supervisor: LQR on the true model with thesis Eq. 16 (Q = diag(1e5 1e5 1e5 3 3 3 10 1e3),
# R = I) — prior knowledge of the model, as in the thesis. New agent inputs start from the
# supervisor's gain row (transfer.new_inputs_from_supervisor).
# Weights: Eq. 16 (angles 1e5, rates 3, w 10, z 1e3; R = 1); γ = 0.8.
# References and PE: Table 5. Choices where the sources are open or disagree:
#  - Table 5 labels reference frequencies and PE bands "Hz"; a ±90° yaw reference at 3 Hz is
#    not a task for this model, so scl reads both as rad/s, like the authors' code; the PE
#    band [50, 100] rad/s is [7.96, 15.92] Hz. scl uses one band for all inputs, so τx's
#    [50, 200] of stages 2–3 is narrowed to [50, 100].
#  - Table 5 gives φ and θ the same frequency (3) in stage 4; two oscillators of one frequency
#    are linearly dependent along every trajectory, so their gains are not identifiable from
#    data; θ uses 5 rad/s there (its stage-3 value).
#  - Durations: 40 s per learning stage and 10 s of evaluation (170 s in all, the flat
#    quadrotor config's time); dt = 0.01 s (not stated in the thesis).
#  - PE amplitude is the multisine amplitude (RMS = amplitude/√2).
#  - Policy iteration: with value iteration the first update of stage 2 (from the carried,
#    supervisor-seeded kernel) is not stabilising and the quadrotor diverges within 0.5 s;
#    PI from the stabilising supervisor-seeded policy stays stabilising and reaches K* in every
#    stage (`--set defaults.agent.algorithm=vi` shows the VI behaviour).
#  - z is weighted 1e5 like the angles (Eq. 16's 1e3 is the supervisor's weight; with it the
#    agent barely tracks z under γ = 0.8 at dt = 0.01 s).
name: quadrotor_safe_curriculum
description: "Quadrotor curriculum with SHERPA on phi (stage 2) and phi, theta (stage 3)"
seed: 1
defaults:
  dt: 0.01
  plant: {type: quadrotor, reduced: true}
  agent: {algorithm: pi, discount: 0.8, sample_factor: 2, estimator: epoch}  # noise free: the thesis' estimator
  supervisor:
    type: lqr
    Q: [1.0e5, 1.0e5, 1.0e5, 3, 3, 3, 10, 1.0e3]
    R: [1, 1, 1, 1]
  noise: {mean: 0, std: 0}
  initial_state:
    - {states: [phi, theta, psi], range: [-0.05, 0.05]}
  fatal_bounds:
    - {state: phi, range: [-0.5235987755982988, 0.5235987755982988]}
    - {state: theta, range: [-0.5235987755982988, 0.5235987755982988]}
  transfer: {enabled: true, new_entries: identity, new_inputs_from_supervisor: true}
stages:
  - name: yaw
    duration: 40
    agent: {inputs: [tau_z]}
    # PE amplitudes for [f_t, tau_x, tau_y, tau_z]
    excitation: {type: multisine, amplitude: [10.5, 10.5, 10.5, 90.0], f_lo: 7.957747154594767, f_hi: 15.915494309189533, tones: 10}
    reference:
      - {name: psi_ref, amplitude: 1.5707963267948966, frequency: 3, unit: rad/s, phase: [-1.5707963267948966, 1.5707963267948966]}
    task:
      errors:
        - {state: psi, reference: psi_ref, weight: 1.0e5}
        - {state: r, reference: psi_ref.rate, weight: 3}
      input_weight: 1
  - name: roll
    duration: 40
    bounds: {lower: [-1.0e3, -50, -50, -50], upper: [1.0e3, 50, 50, 50]}
    safety:
      type: sherpa
      restricted: [phi]
      sensor_reach: 0.1308996938995747
      # Ergodicity on the states of τx only, as in the thesis (§IV.B): φ ±5°, p and φ's
      # reference states ±7.5°.
      closeness:
        - {states: [phi], delta: 0.08726646259971647}
        - {states: [p, phi_ref, phi_ref.rate], delta: 0.1308996938995747}
      horizon: [10, 120]
      keep_excitation: false
      include_supervisor: true
    agent: {inputs: [tau_z, tau_x]}
    # PE amplitudes for [f_t, tau_x, tau_y, tau_z]
    excitation: {type: multisine, amplitude: [13.0, 5.0, 5.0, 15.0], f_lo: 7.957747154594767, f_hi: 15.915494309189533, tones: 10}
    reference:
      - {name: psi_ref, amplitude: 0.17453292519943295, frequency: 2, unit: rad/s, phase: [-1.5707963267948966, 1.5707963267948966]}
      - {name: phi_ref, amplitude: 0.2243994752564138, frequency: 5, unit: rad/s, phase: [-1.5707963267948966, 1.5707963267948966]}
    task:
      errors:
        - {state: psi, reference: psi_ref, weight: 1.0e5}
        - {state: r, reference: psi_ref.rate, weight: 3}
        - {state: phi, reference: phi_ref, weight: 1.0e5}
        - {state: p, reference: phi_ref.rate, weight: 3}
      input_weight: 1
  - name: pitch
    duration: 40
    bounds: {lower: [-1.0e3, -50, -50, -50], upper: [1.0e3, 50, 50, 50]}
    safety:
      type: sherpa
      restricted: [phi, theta]
      sensor_reach: 0.1308996938995747
      # Ergodicity on the states of τx and τy (§IV.B): φ, θ ±5°, p, q and their references ±7.5°.
      closeness:
        - {states: [phi, theta], delta: 0.08726646259971647}
        - {states: [p, q, phi_ref, phi_ref.rate, theta_ref, theta_ref.rate], delta: 0.1308996938995747}
      horizon: [10, 120]
      keep_excitation: false
      include_supervisor: true
    agent: {inputs: [tau_z, tau_x, tau_y]}
    # PE amplitudes for [f_t, tau_x, tau_y, tau_z]
    excitation: {type: multisine, amplitude: [13.0, 5.0, 5.0, 15.0], f_lo: 7.957747154594767, f_hi: 15.915494309189533, tones: 10}
    reference:
      - {name: psi_ref, amplitude: 0.17453292519943295, frequency: 2, unit: rad/s, phase: [-1.5707963267948966, 1.5707963267948966]}
      - {name: phi_ref, amplitude: 0.1308996938995747, frequency: 3, unit: rad/s, phase: [-1.5707963267948966, 1.5707963267948966]}
      - {name: theta_ref, amplitude: 0.2243994752564138, frequency: 5, unit: rad/s, phase: [-1.5707963267948966, 1.5707963267948966]}
    task:
      errors:
        - {state: psi, reference: psi_ref, weight: 1.0e5}
        - {state: r, reference: psi_ref.rate, weight: 3}
        - {state: phi, reference: phi_ref, weight: 1.0e5}
        - {state: p, reference: phi_ref.rate, weight: 3}
        - {state: theta, reference: theta_ref, weight: 1.0e5}
        - {state: q, reference: theta_ref.rate, weight: 3}
      input_weight: 1
  - name: altitude
    duration: 40
    agent: {inputs: [tau_z, tau_x, tau_y, f_t]}
    # PE amplitudes for [f_t, tau_x, tau_y, tau_z]
    excitation: {type: multisine, amplitude: [21.0, 21.0, 21.0, 21.0], f_lo: 7.957747154594767, f_hi: 15.915494309189533, tones: 10}
    reference:
      - {name: psi_ref, amplitude: 0.17453292519943295, frequency: 2, unit: rad/s, phase: [-1.5707963267948966, 1.5707963267948966]}
      - {name: phi_ref, amplitude: 0.1308996938995747, frequency: 3, unit: rad/s, phase: [-1.5707963267948966, 1.5707963267948966]}
      - {name: theta_ref, amplitude: 0.1308996938995747, frequency: 5, unit: rad/s, phase: [-1.5707963267948966, 1.5707963267948966]}
      - {name: z_ref, amplitude: 1.0, frequency: 1, unit: rad/s, phase: [-1.5707963267948966, 1.5707963267948966]}
    task:
      errors:
        - {state: psi, reference: psi_ref, weight: 1.0e5}
        - {state: r, reference: psi_ref.rate, weight: 3}
        - {state: phi, reference: phi_ref, weight: 1.0e5}
        - {state: p, reference: phi_ref.rate, weight: 3}
        - {state: theta, reference: theta_ref, weight: 1.0e5}
        - {state: q, reference: theta_ref.rate, weight: 3}
        - {state: z, reference: z_ref, weight: 1.0e5}
        - {state: w, reference: z_ref.rate, weight: 10}
      input_weight: 1
  - name: rotor_speeds
    duration: 10
    # The reference starts at a random phase while the quadrotor starts near hover, so the
    # first seconds are the transient of a z offset of up to 2 m (RMSE over 0–1 s ≈ 0.57 m,
    # over 2–10 s ≈ 0.011 m); tracking RMSE is measured from t = 2 s on.
    rmse_after: 2
    plant: {type: quadrotor, reduced: true, rotor_inputs: true}
    agent: {inputs: [Omega1, Omega2, Omega3, Omega4], learning: false}
    supervisor: {type: none}
    excitation: {type: none}
    transfer: {enabled: true, new_entries: identity, map_rotor_speeds: true}
    reference:
      - {name: psi_ref, amplitude: 0.7853981633974483, frequency: 6, unit: rad/s, phase: [-1.5707963267948966, 1.5707963267948966]}
      - {name: phi_ref, amplitude: 0.1308996938995747, frequency: 8, unit: rad/s, phase: [-1.5707963267948966, 1.5707963267948966]}
      - {name: theta_ref, amplitude: 0.10471975511965977, frequency: 11, unit: rad/s, phase: [-1.5707963267948966, 1.5707963267948966]}
      - {name: z_ref, amplitude: 2.0, frequency: 0.8, unit: rad/s, phase: [-1.5707963267948966, 1.5707963267948966]}
    task:
      errors:
        - {state: psi, reference: psi_ref, weight: 1.0e5}
        - {state: r, reference: psi_ref.rate, weight: 3}
        - {state: phi, reference: phi_ref, weight: 1.0e5}
        - {state: p, reference: phi_ref.rate, weight: 3}
        - {state: theta, reference: theta_ref, weight: 1.0e5}
        - {state: q, reference: theta_ref.rate, weight: 3}
        - {state: z, reference: z_ref, weight: 1.0e5}
        - {state: w, reference: z_ref.rate, weight: 10}
      input_weight: 1
