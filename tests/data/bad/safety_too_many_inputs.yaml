# expect: stages[0].safety: the sherpa filter supports at most 63 plant inputs, got 64
# (the SHERPA propagator keeps the set of unsaturated inputs as a 64-bit mask)
stages:
  - dt: 0.01
    duration: 10
    plant: {type: lti, A: [[0.5]], B: [[1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1]]}
    task: {errors: [{state: x0}]}
    agent: {inputs: [u0]}
    bounds: {lower: -5, upper: 5}
    fatal_bounds:
      - {state: x0, range: [-0.5, 0.5]}
    safety:
      type: sherpa
      restricted: [x0]
      closeness:
        - {states: [x0], delta: 0.2}
