# The Furuta pendulum of furuta.yaml for the optimal swing-up (law trajectory): the same
# mechanics and motor electrics, voltage limit (10 V), balance design and estimator; what
# differs is that the energy swing-up and its angle-window switch are left out, for a
# planned trajectory tracked by a time-varying LQR to replace.
name: furuta_trajectory
description: >
  Furuta (rotary) pendulum with DC-motor electrics (UPTC paper), for the optimal swing-up.
  theta1 is the arm angle about the vertical axis, theta2 the pendulum angle (0 hanging down,
  pi upright), i the motor current; the input is the motor voltage V. Spatial bodies: the arm
  rotates by Rz(theta1), the pendulum by Rz(theta1) Rx(theta2), gravity along -z. Only the
  angles are measured.
coordinates: [theta1, theta2]
inputs: [V]
parameters:
  Lm: 1.97e-3     # H, motor inductance
  Rm: 1.85        # ohm, motor resistance
  Km: 0.0424      # N m/A (= V s/rad), motor constant
  b1: 3.7e-6      # N m s, arm viscous friction
  b2: 1.0e-4      # N m s, pendulum viscous friction
  L1: 0.15        # m, arm length (pivot to pendulum joint)
  l1: 0.023       # m, pivot to arm COM
  m1: 0.17        # kg, arm
  j1: 0.0016      # kg m^2, arm about its COM
  l2: 0.0865      # m, joint to pendulum COM
  m2: 0.03        # kg, pendulum
  j2: 2.081e-4    # kg m^2, pendulum about its COM
  g: 9.81
gravity: [0, 0, -g]
bodies:
  arm:
    mass: m1
    com: [l1*cos(theta1), l1*sin(theta1), 0]
    rotation: [[z, theta1]]
    inertia: [0, j1, j1]
  pendulum:
    mass: m2
    com: [L1*cos(theta1) - l2*sin(theta1)*sin(theta2),
          L1*sin(theta1) + l2*cos(theta1)*sin(theta2),
          -l2*cos(theta2)]
    rotation: [[z, theta1], [x, theta2]]
    inertia: [j2, j2, 0]
forces:
  theta1: Km*i - b1*theta1_dot
  theta2: -b2*theta2_dot
extra_states:
  i: (V - Rm*i - Km*theta1_dot)/Lm
outputs: [theta1, theta2]
equilibria:
  upright: {theta2: pi}
  down: {theta2: 0}
control:
  sample_time: 1/150
  limits: {V: 10}
  balance:
    equilibrium: upright
    method: dlqr
    Q: [5, 50, 0.5, 1, 0]
    R: 1
  # The generated EKF: velocity process noise 0.2 rad/s/sqrt(s) (default 2e-3), so that it
  # follows a plant whose friction it does not know, and the measurement noise tuned online by
  # the whiteness of the innovations (adapt).
  estimator:
    process_noise: {theta1_dot: 0.2, theta2_dot: 0.2}
    adapt: true
  # Swing-up: planned by modelgen (law trajectory) instead of the base model's energy law.
  swingup:
    law: trajectory
# The robustness sweep's tops (docs/robustness.md), the ones every seed model is scored with so
# that the scores stay comparable: the pendubot's specified joint friction (pendubot_friction),
# 0.5 rad/s (m/s) of velocity noise, 20 ms of actuator lag and 40 ms of measurement delay.
robustness:
  friction: {theta1: 0.007, theta2: 0.002}
  velocity_noise: 0.5
  lag: 0.02
  delay: 0.04
