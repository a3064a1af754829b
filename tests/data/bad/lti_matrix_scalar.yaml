# expect: stages[0].plant.A: expected a matrix (a list of rows), got "1"
stages:
  - dt: 0.01
    duration: 10
    plant: {type: lti, A: 1, B: [[1]]}
    task: {errors: [{state: x0}]}
