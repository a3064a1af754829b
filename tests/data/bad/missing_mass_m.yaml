# expect: stages[0].plant.masses[0].m: required key is missing
stages:
  - dt: 0.01
    duration: 10
    plant: {type: mass_spring_damper, masses: [{name: m3, k: 1, c: 1}]}
    reference:
      - {name: ref, amplitude: 0.1, frequency: 0.2, unit: Hz}
    task:
      errors:
        - {state: m3.x, reference: ref, weight: 1e5}
        - {state: m2.x, weight: 1e5}
