# Hand-written seed: every section of the schema once (an LTI plant, a reference, a gain
# supervisor, multisine excitation, bounds, glob initial state, fatal bounds, transfer) and the
# "#set" override lines that fuzz_config passes as --set values.
#set stages[0].episodes=2
#set defaults.agent.discount=0.9
name: lti_gains
description: "seed"
seed: 7
defaults:
  dt: 0.05
  duration: 2
stages:
  - name: s0
    plant:
      type: lti
      A: [[0, 1], [-2, -0.5]]
      B: [[0, 0], [1, 0.5]]
      discrete: false
      states: [pos, vel]
      inputs: [f1, f2]
    reference:
      - {name: r, amplitude: 0.5, frequency: 0.2, unit: Hz, phase: 0}
    agent: {inputs: [f1], algorithm: pi, discount: 0.95, sample_factor: 2, max_condition: 1e12, learning: true, initial_kernel: zero}
    task:
      errors:
        - {state: pos, reference: r, weight: 10}
        - {state: vel, weight: 0.1}
      input_weight: [1]
    excitation: {type: multisine, amplitude: [0.1, 0.2], f_lo: 0.1, f_hi: 2, tones: 5}
    noise: {mean: [0, 0], std: [0.001, 0]}
    bounds: {lower: [-3, -1], upper: [3, 1]}
    initial_state:
      - {states: ["p*", "?el"], range: [-0.1, 0.1]}
    supervisor: {type: gains, K: [[0.5, 0.1, 0, 0]]}
    fatal_bounds:
      - {state: pos, range: [-2, 2]}
    transfer: {enabled: false, new_entries: zero, new_inputs_from_supervisor: true, map_rotor_speeds: false}
  - name: s1
    dt: 0.1
    plant: {type: lti, A: [[0.9]], B: [[0.1]], discrete: true}
    agent: {algorithm: vi}
    task: {errors: [{state: x0}]}
    excitation: {type: none}
    supervisor: {type: lqr, Q: 1, R: [2]}
