# expect: stages[0].plant.type: required key is missing
stages:
  - dt: 0.01
    duration: 10
    plant: {masses: [{name: m3, m: 1, k: 1, c: 1}]}
    reference:
      - {name: ref, amplitude: 0.1, frequency: 0.2, unit: Hz}
    task:
      errors:
        - {state: m3.x, reference: ref, weight: 1e5}
        - {state: m2.x, weight: 1e5}
