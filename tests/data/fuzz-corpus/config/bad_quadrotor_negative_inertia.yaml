# expect: stages[0].plant.Izz: expected a number > 0, got -0.09
stages:
  - dt: 0.01
    duration: 10
    plant: {type: quadrotor, Izz: -0.09}
    task: {errors: [{state: psi}]}
