# expect: stages[0].plant.A: expected a square non-empty matrix, got 2x3
stages:
  - dt: 0.01
    duration: 10
    plant: {type: lti, A: [[1, 2, 3], [4, 5, 6]], B: [[1], [1]]}
    task: {errors: [{state: x0}]}
