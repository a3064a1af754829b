# expect: stages[0].plant.type: expected one of mass_spring_damper, lti, quadrotor, got "msd"
stages:
  - dt: 0.01
    duration: 10
    plant: {type: msd}
    reference:
      - {name: ref, amplitude: 0.1, frequency: 0.2, unit: Hz}
    task:
      errors:
        - {state: m3.x, reference: ref, weight: 1e5}
        - {state: m2.x, weight: 1e5}
