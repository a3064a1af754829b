# Hand-written seed: anchors and aliases (expanded by the loader), block scalars, quoted keys.
name: &n aliases
description: |
  a block
  scalar
stages:
  - name: *n
    dt: &dt 0.01
    duration: 1
    plant:
      type: mass_spring_damper
      masses:
        - &m {name: m1, m: 1, k: 2, c: 0.5}
        - {name: m2, m: 1, k: 2, c: 0.5}
    task:
      errors: &e
        - {state: m1.x, weight: 1}
    noise: {mean: 0, std: 0}
  - name: "second stage"
    dt: *dt
    duration: 1
    plant:
      type: mass_spring_damper
      masses: [*m]
    task: {errors: *e}
    'excitation': {type: gaussian, mean: [0], std: [0.5]}
