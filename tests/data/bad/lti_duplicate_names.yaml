# expect: stages[0].plant.inputs[1]: duplicate name "u"
stages:
  - dt: 0.01
    duration: 10
    plant: {type: lti, A: [[0, 1], [-1, 0]], B: [[0, 1], [1, 0]], inputs: [u, u]}
    task: {errors: [{state: x0}]}
