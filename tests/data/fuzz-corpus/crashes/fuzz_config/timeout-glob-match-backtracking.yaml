# glob_match backtracks exponentially: 20 stars against a 40-character state name that the
# pattern cannot match (scl validate: > 60 s; should be an immediate "expected a plant state").
stages:
  - plant: {type: lti, A: [[0]], B: [[1]], states: [aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa]}
    task: {errors: [{state: aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa}]}
    initial_state:
      - {states: ["*a*a*a*a*a*a*a*a*a*a*a*a*a*a*a*a*a*a*a*a*b"], range: [0, 1]}
