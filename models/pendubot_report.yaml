name: pendubot_report
description: >
  The UFSC pendubot report's appendix equations taken literally (equations form), including its
  m11 term m2*(l2^2 + L2^2), to show that the report's published A, B and K follow from them.
  theta1 from the horizontal, theta2 relative. The report's swing-up (collocated PFL + PD,
  Kp = 90, Kd = 12) and its switcher (22 and 23 degrees, table read the right way round).
coordinates: [theta1, theta2]
inputs: [tau]
parameters:
  m1: 0.0555
  m2: 0.0416
  mp: 0
  L1: 0.168
  L2: 0.14
  l1: 0.0973
  l2: 0.07
  I1: 1.97e-4
  I2: 9.58e-5
  g: 9.8
gravity: [0, -g]
mass_matrix:
  - [I1 + I2 + m1*l1**2 + (m2 + mp)*L1**2 + m2*(l2**2 + L2**2) + 2*L1*(m2*l2 + mp*L2)*cos(theta2),
     I2 + m2*l2**2 + mp*L2**2 + L1*(m2*l2 + mp*L2)*cos(theta2)]
  - [I2 + m2*l2**2 + mp*L2**2 + L1*(m2*l2 + mp*L2)*cos(theta2),
     I2 + m2*l2**2 + mp*L2**2]
bias:
  - -L1*(m2*l2 + mp*L2)*sin(theta2)*(2*theta1_dot*theta2_dot + theta2_dot**2)
    + (m1*l1 + (m2 + mp)*L1)*g*cos(theta1) + (m2*l2 + mp*L1)*g*cos(theta1 + theta2)
  - L1*(m2*l2 + mp*L2)*sin(theta2)*theta1_dot**2 + (m2*l2 + mp*L1)*g*cos(theta1 + theta2)
forces:
  theta1: tau
# What the animation draws (the equations form has no geometry): shoulder, elbow, tip.
draw:
  points:
    shoulder: [0, 0]
    elbow: [L1*cos(theta1), L1*sin(theta1)]
    tip: [L1*cos(theta1) + L2*cos(theta1 + theta2), L1*sin(theta1) + L2*sin(theta1 + theta2)]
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
  swingup:
    law: collocated_pfl_pd
    coordinate: theta1
    target: pi/2
    kp: 90
    kd: 12
  switch:
    balance_when: abs(wrap(theta1 - pi/2)) < 22*pi/180
    coast_when: abs(wrap(theta1 - pi/2)) < 23*pi/180
# The robustness sweep's tops (docs/robustness.md), the ones every seed model is scored with so
# that the scores stay comparable: the pendubot's specified joint friction (pendubot_friction),
# 0.5 rad/s (m/s) of velocity noise, 20 ms of actuator lag and 40 ms of measurement delay.
robustness:
  friction: {theta1: 0.007, theta2: 0.002}
  velocity_noise: 0.5
  lag: 0.02
  delay: 0.04
