# expect: stages[0].plant.masses: expected at most 31 masses
stages:
  - plant:
      type: mass_spring_damper
      masses:
        - {name: m0, m: 1, k: 1, c: 1}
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
        - {name: m23, m: 1, k: 1, c: 1}
        - {name: m24, m: 1, k: 1, c: 1}
        - {name: m25, m: 1, k: 1, c: 1}
        - {name: m26, m: 1, k: 1, c: 1}
        - {name: m27, m: 1, k: 1, c: 1}
        - {name: m28, m: 1, k: 1, c: 1}
        - {name: m29, m: 1, k: 1, c: 1}
        - {name: m30, m: 1, k: 1, c: 1}
        - {name: m31, m: 1, k: 1, c: 1}
    task: {errors: [{state: m0.x}]}
