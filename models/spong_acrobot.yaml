# Acrobot: the textbook two-link arm with a passive shoulder and a motor at the elbow.
# Numbers: M. W. Spong, "The swing up control problem for the Acrobot", IEEE Control Systems
# Magazine 15(1), 1995: m1 = m2 = 1 kg, l1 = l2 = 1 m, lc1 = lc2 = 0.5 m, uniform bars
# (I = m l^2/12 about the centre of mass; the paper rounds it to 0.083), g = 9.8, no friction.
# Conventions as in pendubot.yaml: theta1 from the horizontal, theta2 relative to
# link 1; theta1 = -pi/2 hangs down, theta1 = pi/2 is upright.
# The torque limit, 4 N m, is below m2 g lc2 = 4.9 N m, the torque that holds link 2
# horizontal, so a swing-up has to pump the passive shoulder over several swings.
name: spong_acrobot
description: >
  Acrobot (Spong 1995): two-link planar arm, passive shoulder, motor at the elbow. theta1 is
  the shoulder angle from the horizontal, theta2 the elbow angle relative to link 1; uniform
  1 kg, 1 m links, no friction.
coordinates: [theta1, theta2]
inputs: [tau]
parameters:
  m1: 1           # kg, link 1
  m2: 1           # kg, link 2
  l1: 1           # m, link 1 length (shoulder to elbow)
  lc1: 0.5        # m, shoulder to link-1 COM
  lc2: 0.5        # m, elbow to link-2 COM
  I1: 1/12        # kg m^2, link 1 about its COM (m1 l1^2/12)
  I2: 1/12        # kg m^2, link 2 about its COM (m2 l2^2/12, l2 = 1 m)
  g: 9.8          # m/s^2
gravity: [0, -g]
bodies:
  link1:
    mass: m1
    com: [lc1*cos(theta1), lc1*sin(theta1)]
    inertia: I1
    angle: theta1
  link2:
    mass: m2
    com: [l1*cos(theta1) + lc2*cos(theta1 + theta2), l1*sin(theta1) + lc2*sin(theta1 + theta2)]
    inertia: I2
    angle: theta1 + theta2
forces:
  theta2: tau
equilibria:
  upright: {theta1: pi/2, theta2: 0}
  down: {theta1: -pi/2, theta2: 0}
control:
  sample_time: 0.005
  limits: {tau: 4}
  # Balance: a discrete LQR at the 5 ms sample time, the angles weighted most, the passive
  # shoulder above the elbow. K = -274 -68.8 -100 -29.6: close to the least gain that holds
  # the unstable shoulder (R = 10 to 1000 give K within about 20 % of it), so the limit is reached
  # 0.015 rad from upright whatever R; the catch is left to the trajectory's TVLQR.
  balance:
    equilibrium: upright
    method: dlqr
    Q: [10, 5, 1, 1]
    R: 1
  # Swing-up: planned by modelgen (law trajectory). The elbow has 4 N m, less than m2 g lc2,
  # so the plan pumps for about 10 s; the whips of the elbow need the finer mesh. Bounded
  # joint speeds make a gentler plan that model error perturbs less.
  swingup:
    law: trajectory
    horizon: 10
    knots: 150
    bounds: {theta1_dot: [-6, 6], theta2_dot: [-12, 12]}
