name: pendubot
description: >
  Pendubot (UFSC report): two-link planar arm, motor at the shoulder. theta1 is the shoulder
  angle from the horizontal, theta2 the elbow angle relative to link 1. Derived physically from
  the bodies (the report's appendix mass matrix adds a spurious m2*L2^2; see pendubot_report.yaml).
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
  theta1: tau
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
  # Swing-up: the report's collocated PFL of theta1 (tau = beta*v - alpha,
  # v = kp*(target - theta1) - kd*theta1_dot), but its gains (kp = 90, kd = 12, target pi/2) and
  # its theta1-only switcher (22/23 deg) do not balance this physically derived arm.  Found by
  # benchmarks/tune_pendubot.py (python benchmarks/tune_pendubot.py 1000 0): a random search of
  # 1000 candidates over kp 20..400, kd 2..40, target pi/2 +- 0.4 and a switcher on the LQR
  # cost-to-go (cost = dx' S dx: the region of attraction is far better described by the cost
  # than by theta1 alone): balance when cost < c, coast when cost < r*c; 406 pass, the chosen one
  # (kp = 74.56, kd = 14.56, target = 1.461, c = 33.49, r = 2.02, rounded here) settles fastest
  # among the top ten with all of 40 neighbours (+-10 % gains, target +-0.05) also passing.
  # From rest at down: one swing, balance from 0.28 s, settled at 1.02 s, |tau| <= 0.8 N m.
  # (With the cost switcher even the report's kp = 90, kd = 12 balance here, but only after
  # ~4 s of chaotic spinning, sensitive to the third digit of the thresholds.)
  swingup:
    law: collocated_pfl_pd
    coordinate: theta1
    target: pi/2 - 0.11
    kp: 75
    kd: 14.5
  switch:
    balance_when: cost < 33.5
    coast_when: cost < 67.5
