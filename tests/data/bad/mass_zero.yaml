# expect: stages[0].plant.masses[0].m: expected a number > 0, got 0
stages:
  - dt: 0.01
    duration: 10
    plant: {type: mass_spring_damper, masses: [{name: m3, m: 0, k: 1, c: 1}]}
    reference:
      - {name: ref, amplitude: 0.1, frequency: 0.2, unit: Hz}
    task: {errors: [{state: m3.x}]}
