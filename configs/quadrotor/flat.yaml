# Flat learning on the 8-state linearised quadrotor (thesis §IV.B, ch. 9): the agent drives all
# four inputs [f_t τx τy τz] from the start for 170 s (the total of the curriculum's stages),
# tracking ψ, φ, θ and z (and their rates r, p, q, w against the reference rates); thesis: no
# stabilising policy, roll/pitch in the FSS.
# Parameters: thesis Table 4. Weights: thesis Eq. 16 (angles 1e5, rates 3, w 10, z 1e3; R = 1).
# References and PE: thesis Table 5, column 4 (full authority). Table 5 labels both the reference
# frequencies and the PE band "Hz"; a 3 Hz, ±90° yaw reference is physically absurd for this
# task, so scl reads them, like the authors' code, as rad/s: the PE band [50, 100] rad/s is
# [7.96, 15.92] Hz. dt = 0.01 s (the thesis does not state it for the quadrotor).
# Table 5 column 4 gives φ and θ the same reference frequency (3): two oscillators of one
# frequency are linearly dependent along every trajectory, so the gains on them cannot be told
# apart from data (scl rejects such epochs as rank-deficient in the policy entries; a
# pseudo-inverse would silently pick the minimum-norm gain). θ uses 5 rad/s (its stage-3 value).
name: quadrotor_flat
description: "8-state quadrotor, flat online VI on all four inputs, 170 s (thesis §IV.B)"
seed: 1
stages:
  - name: flat
    dt: 0.01
    duration: 170
    plant:
      type: quadrotor
      reduced: true
    reference:
      - {name: psi_ref, amplitude: 0.17453292519943295, frequency: 2, unit: rad/s, phase: [-1.5707963267948966, 1.5707963267948966]}
      - {name: phi_ref, amplitude: 0.1308996938995747, frequency: 3, unit: rad/s, phase: [-1.5707963267948966, 1.5707963267948966]}
      - {name: theta_ref, amplitude: 0.1308996938995747, frequency: 5, unit: rad/s, phase: [-1.5707963267948966, 1.5707963267948966]}
      - {name: z_ref, amplitude: 1.0, frequency: 1, unit: rad/s, phase: [-1.5707963267948966, 1.5707963267948966]}
    agent:
      inputs: [f_t, tau_x, tau_y, tau_z]
      algorithm: vi
      discount: 0.8
      sample_factor: 2
      estimator: epoch  # the thesis' per-epoch least squares (noise free: exact)
    task:
      errors:
        - {state: psi, reference: psi_ref, weight: 1.0e5}
        - {state: r, reference: psi_ref.rate, weight: 3}
        - {state: phi, reference: phi_ref, weight: 1.0e5}
        - {state: p, reference: phi_ref.rate, weight: 3}
        - {state: theta, reference: theta_ref, weight: 1.0e5}
        - {state: q, reference: theta_ref.rate, weight: 3}
        - {state: z, reference: z_ref, weight: 1.0e3}
        - {state: w, reference: z_ref.rate, weight: 10}
      input_weight: 1
    excitation: {type: multisine, amplitude: 21.0, f_lo: 7.957747154594767, f_hi: 15.915494309189533, tones: 10}
    noise: {mean: 0, std: 0}
    initial_state:
      - {states: [phi, theta, psi], range: [-0.05, 0.05]}
    fatal_bounds:
      - {state: phi, range: [-0.5235987755982988, 0.5235987755982988]}
      - {state: theta, range: [-0.5235987755982988, 0.5235987755982988]}
