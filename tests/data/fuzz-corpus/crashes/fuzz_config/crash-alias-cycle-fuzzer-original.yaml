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
   #    - {name0x1F: m2, m: BBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBboun1, k: 2, !!float c: 0.5}
    task:
      errors: &e
        - {state: m2.x, weightors: *e}
    'excitation': {type: gaussian, mean: [0], std: [0.5]}
