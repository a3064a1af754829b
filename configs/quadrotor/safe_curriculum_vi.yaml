# Quadrotor safe curriculum with the thesis' value iteration (issue 17): configs/quadrotor/
# safe_curriculum.yaml (see there for the plant, supervisor, references, PE, SHERPA settings)
# with `agent.algorithm: vi` and two scl options of issue 17:
#  - transfer.hold: policy — each stage flies the previous stage's policy (the LQR supervisor's
#    row on the input handed over: τx in stage 2, τy in stage 3, f_t in stage 4; the previous
#    agent's final gain on the inputs it already drove) until SHERPA would approve the agent's
#    own action (its successor inside the safe set and the agent's full gain certified as the
#    backup from there), and again after every accepted kernel update. VI learns off-policy from
#    the held policy's excited data meanwhile. Stage 4 has no filter, so it flies the held
#    policy throughout; "stabilising" judges the agent's learned gain. `hold: new_inputs` holds
#    only the handed-over input; `--set defaults.transfer.hold=none` flies the agent from the
#    first step (the VI behaviour of R21/R22).
#  - sysid.carry: every stage identifies (sysid.enabled, also the unfiltered yaw stage) and
#    hands its final interval model to the next, so SHERPA has a model from the first step of
#    stages 2 and 3 instead of after 9·(p² + n(n+m)) samples (~10 s). The plant is the same in
#    stages 1–4 (only the task changes), so the carried entries need no allowance for a plant
#    change, only for the estimate's own error: the noise-free σ̂ bounds are rounding-level
#    while the estimate is accurate to about κ·ε. margin 1e-6; measured on seeds 1–20 (runs with
#    φ or θ in the FSS in stages 2–3 / stabilising after stage 4): 1e-9 10/20, 11/20 (the data
#    solves of stage 3 conflict with the prior in 3750 solves); 1e-6 2/20, 18/20; 1e-4 3/20,
#    16/20 (stage 2 certifies 75 % instead of 95 % of its steps).
#  - safety.last_resort: held_policy — when nothing certifies, the filter flies the held policy
#    (not the last certified backup gain, which was certified from another state for a finite
#    horizon: with it, 6 of 30 runs put θ in the FSS about 1.5 s after the pitch stage handed
#    over), and the stage holds again until the filter would approve the agent.
#  - safety.last_resort_search_every: 4 — in a run of last-resort steps only every 4th step
#    searches for a certificate (the pitch stage spends ~27 % of its steps there, each failed
#    search up to 101 projections of up to 120 steps). Seeds 1–10, one thread: 1 → 49.0 s wall
#    for the 10 runs (35 simulated s per wall s), certified share 94.7 / 64.0 % (roll / pitch);
#    4 → 15.1 s (112), 94.3 / 64.5 %; 10 → 10.7 s, 94.1 / 62.5 %.
#  - safety.excite_last_resort: the uncertified last resort adds the agent's excitation, as in
#    the MSD safe curriculum; without it the agent rows are unexcited through long runs of last
#    resorts, the VI epochs are rejected as rank-deficient and VI stalls far from K*.
name: quadrotor_safe_curriculum_vi
description: "Quadrotor safe curriculum with value iteration, new inputs held with the supervisor until certified"
seed: 1
defaults:
  dt: 0.01
  plant: {type: quadrotor, reduced: true}
  # scl's all-data estimator with 5 VI sweeps per update (docs/method.md, "Learning under measurement
  # noise"); the thesis' epoch estimator (`--set defaults.agent.estimator=epoch --set
  # defaults.agent.sweeps=1`) ends the roll stage with gain errors of 0.02–5.6 (30 seeds: 4
  # non-stabilising), and the next stage's held policy then carries that gain.
  agent: {algorithm: vi, discount: 0.8, sample_factor: 2, estimator: all_data, sweeps: 5}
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
  transfer: {enabled: true, new_entries: identity, new_inputs_from_supervisor: true, hold: policy}
  sysid: {enabled: true, carry: {enabled: true, margin: 1.0e-6}}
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
      excite_last_resort: true
      include_supervisor: true
      last_resort: held_policy
      last_resort_search_every: 4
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
      excite_last_resort: true
      include_supervisor: true
      last_resort: held_policy
      last_resort_search_every: 4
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
