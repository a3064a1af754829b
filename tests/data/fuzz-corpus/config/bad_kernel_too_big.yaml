# expect: stages[0]: kernel dimension d = n + p + m_a = 44 + 2 + 22 = 68, more than the limit of 64
stages:
  - dt: 0.01
    duration: 10
    plant:
      type: mass_spring_damper
      masses:
        - {name: m1, m: 1, k: 1, c: 1}
        - {name: m2, m: 1, k: 1, c: 1}
        - {name: m3, m: 1, k: 1, c: 1}
        - {name: m4, m: 1, k: 1, c: 1}
        - {name: m5, m: 1, k: 1, c: 1}
        - {name: m6, m: 1, k: 1, c: 1}
        - {name: m7, m: 1, k: 1, c: 1}
        - {name: m8, m: 1, k: 1, c: 1}
        - {name: m9, m: 1, k: 1, c: 1}
        - {name: m10, m: 1, k: 1, c: 1}
        - {name: m11, m: 1, k: 1, c: 1}
        - {name: m12, m: 1, k: 1, c: 1}
        - {name: m13, m: 1, k: 1, c: 1}
        - {name: m14, m: 1, k: 1, c: 1}
        - {name: m15, m: 1, k: 1, c: 1}
        - {name: m16, m: 1, k: 1, c: 1}
        - {name: m17, m: 1, k: 1, c: 1}
        - {name: m18, m: 1, k: 1, c: 1}
        - {name: m19, m: 1, k: 1, c: 1}
        - {name: m20, m: 1, k: 1, c: 1}
        - {name: m21, m: 1, k: 1, c: 1}
        - {name: m22, m: 1, k: 1, c: 1}
    reference:
      - {name: ref, amplitude: 0.1, frequency: 0.2, unit: Hz}
    task:
      errors:
        - {state: m3.x, reference: ref, weight: 1e5}
        - {state: m2.x, weight: 1e5}
