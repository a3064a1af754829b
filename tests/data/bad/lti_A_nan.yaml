# expect: stages[0].plant.A[1][0]: expected a finite number, got .NaN
stages:
  - dt: 0.01
    duration: 10
    plant: {type: lti, A: [[0, 1], [.NaN, 0]], B: [[0], [1]]}
    task: {errors: [{state: x0}]}
