# expect: expected a plant state or a pattern matching one
stages:
  - plant: {type: lti, A: [[0]], B: [[1]], states: [aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa]}
    task: {errors: [{state: aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa}]}
    initial_state:
      - {states: ["*a*a*a*a*a*a*a*a*a*a*a*a*a*a*a*a*a*a*a*a*b"], range: [0, 1]}
