# expect: stages[0].safety.last_resort: expected backup_gain, zero, pass_through or held_policy (model_gain needs model_backup: true), got model_gain
stages:
  - dt: 0.01
    duration: 10
    plant:
      type: mass_spring_damper
      masses:
        - {name: m3, m: 0.4, k: 4, c: 3}
    reference:
      - {name: ref, amplitude: 0.1, frequency: 1, unit: rad/s}
    task:
      errors:
        - {state: m3.x, reference: ref, weight: 1e5}
    bounds: {lower: -5, upper: 5}
    fatal_bounds:
      - {state: m3.x, range: [-0.5, 0.5]}
    safety:
      type: sherpa
      restricted: [m3.x]
      closeness:
        - {states: ["*.x"], delta: 0.2}
      last_resort: model_gain
