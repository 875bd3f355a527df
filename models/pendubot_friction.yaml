name: pendubot_friction
description: >
  The physical pendubot of pendubot.yaml with the joint friction its specification gives
  (mu1 = 0.007, mu2 = 0.002 N m s/rad), which the UFSC report leaves out of its design.
coordinates: [theta1, theta2]
inputs: [tau]
parameters:
  m1: 0.0555      # kg, link 1
  m2: 0.0416      # kg, link 2
  L1: 0.168       # m, link 1 length (shoulder to elbow)
  l1: 0.0973      # m, shoulder to link-1 COM
  l2: 0.07        # m, elbow to link-2 COM
  I1: 1.97e-4     # kg m^2, link 1 about its COM
  I2: 9.58e-5     # kg m^2, link 2 about its COM
  g: 9.8          # m/s^2
  mu1: 0.007      # N m s/rad, shoulder viscous friction
  mu2: 0.002      # N m s/rad, elbow viscous friction
gravity: [0, -g]
bodies:
  link1:
    mass: m1
    com: [l1*cos(theta1), l1*sin(theta1)]
    inertia: I1
    angle: theta1
  link2:
    mass: m2
    com: [L1*cos(theta1) + l2*cos(theta1 + theta2), L1*sin(theta1) + l2*sin(theta1 + theta2)]
    inertia: I2
    angle: theta1 + theta2
forces:
  theta1: tau - mu1*theta1_dot
  theta2: -mu2*theta2_dot
equilibria:
  upright: {theta1: pi/2, theta2: 0}
  down: {theta1: -pi/2, theta2: 0}
control:
  sample_time: 0.001
  limits: {tau: 0.8}
  balance:
    equilibrium: upright
    method: lqr
    Q: [20, 30, 5, 1]
    R: 3
# The robustness sweep's tops (docs/robustness.md), the ones every seed model is scored with so
# that the scores stay comparable: the pendubot's specified joint friction (pendubot_friction),
# 0.5 rad/s (m/s) of velocity noise, 20 ms of actuator lag and 40 ms of measurement delay.
robustness:
  friction: {theta1: 0.007, theta2: 0.002}
  velocity_noise: 0.5
  lag: 0.02
  delay: 0.04
