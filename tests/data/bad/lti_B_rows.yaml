# expect: stages[0].plant.B: expected 2 rows (one per row of A), got 1
stages:
  - dt: 0.01
    duration: 10
    plant: {type: lti, A: [[0, 1], [-1, 0]], B: [[1]]}
    task: {errors: [{state: x0}]}
