# expect: stages[0].plant.states: expected 2 names (one per row of A), got 3
stages:
  - dt: 0.01
    duration: 10
    plant: {type: lti, A: [[0, 1], [-1, 0]], B: [[0], [1]], states: [a, b, c]}
    task: {errors: [{state: x0}]}
