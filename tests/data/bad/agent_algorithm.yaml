# expect: stages[0].agent.algorithm: expected one of vi, pi, model_based, got "q"
stages:
  - dt: 0.01
    duration: 10
    plant:
      type: mass_spring_damper
      masses:
        - {name: m2, m: 0.8, k: 3, c: -1}
        - {name: m3, m: 0.4, k: 4, c: 3}
    reference:
      - {name: ref, amplitude: 0.1, frequency: 0.2, unit: Hz}
    task:
      errors:
        - {state: m3.x, reference: ref, weight: 1e5}
        - {state: m2.x, weight: 1e5}
    agent: {algorithm: q}
