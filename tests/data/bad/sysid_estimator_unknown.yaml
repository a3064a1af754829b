# expect: stages[0].sysid.estimator: expected least_squares or instrumental, got "total_least_squares"
stages:
  - dt: 0.01
    duration: 10
    plant:
      type: mass_spring_damper
      masses:
        - {name: m3, m: 0.4, k: 4, c: 3}
    reference:
      - {name: ref, amplitude: 0.1, frequency: 0.2, unit: Hz}
    task:
      errors:
        - {state: m3.x, reference: ref, weight: 1e5}
    sysid: {enabled: true, estimator: total_least_squares}
