# expect: stages[0].plant.masses[0].spring: unknown key (allowed: name, m, k, c)
stages:
  - dt: 0.01
    duration: 10
    plant:
      type: mass_spring_damper
      masses:
        - {name: m3, m: 0.4, spring: 4, c: 3}
    reference:
      - {name: ref, amplitude: 0.1, frequency: 0.2, unit: Hz}
    task:
      errors: [{state: m3.x}]
