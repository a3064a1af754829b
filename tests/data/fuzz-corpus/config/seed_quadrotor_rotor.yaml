# Hand-written seed: a full (12-state) rotor-input quadrotor with an LQR supervisor.
seed: 0
stages:
  - dt: 0.02
    duration: 0.5
    plant: {type: quadrotor, reduced: false, rotor_inputs: true, Ixx: 0.01, Iyy: 0.01, Izz: 0.02, mass: 1.2, g: 9.81, arm_length: 0.2, arm_angle_deg: 45, b: 1e-5, d: 1e-7}
    agent: {inputs: [Omega1, Omega2]}
    task: {errors: [{state: z, weight: 1}, {state: phi}]}
    supervisor: {type: lqr, Q: 1, R: 1}
    transfer: {map_rotor_speeds: true}
