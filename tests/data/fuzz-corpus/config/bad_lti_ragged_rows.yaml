# expect: stages[0].plant.A[1]: expected 2 numbers (as many as in row 0), got 3
stages:
  - dt: 0.01
    duration: 10
    plant: {type: lti, A: [[1, 2], [4, 5, 6]], B: [[1], [1]]}
    task: {errors: [{state: x0}]}
