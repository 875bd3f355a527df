# The Pendubot of pendubot.yaml for the optimal swing-up (law trajectory): the same
# mechanics, torque limit (0.8 N m), balance design and estimator; what differs is that
# the collocated PFL swing-up and the cost-to-go switch are left out, for a planned
# trajectory tracked by a time-varying LQR to replace.
name: pendubot_trajectory
description: >
  Pendubot (UFSC report), for the optimal swing-up: two-link planar arm, motor at the
  shoulder. theta1 is the shoulder angle from the horizontal, theta2 the elbow angle relative
  to link 1. Derived physically from the bodies (the report's appendix mass matrix adds a
  spurious m2*L2^2; see pendubot_report.yaml).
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
  # Balance: a discrete LQR at the 1 ms sample time, weights chosen by the robustness sweep
  # (research/robustness_tune.py; the document's Q = diag(20, 30, 5, 1), R = 3 is still checked
  # by tests/test_reference.py, but its closed-loop pole at -1817 1/s is too fast for 1 kHz).
  # K = -1.072 -1.077 -0.184 -0.110; closed loop |z| <= 0.9967.
  balance:
    equilibrium: upright
    method: dlqr
    Q: [0.6428, 4.615, 4.681, 24.99]
    R: 2.178e+04
  # The generated EKF: velocity process noise 0.02 rad/s/sqrt(s) (default 2e-3) so that it
  # follows a plant that is not its nominal model; larger values no longer settle in the
  # firmware loop with one count of encoder noise and a tick of delay (tests/test_firmware.py).
  estimator:
    process_noise: {theta1_dot: 0.02, theta2_dot: 0.02}
  # Swing-up: planned by modelgen (law trajectory) instead of the base model's PFL. The
  # velocity bounds keep the plan gentle: unbounded, the elbow reaches 31 rad/s, where the
  # specified elbow friction (0.002 N m s/rad) outweighs link 2's gravity torque, and the
  # joint-friction criterion drops from 0.57 to 0.19 (benchmarks/swingup_laws.py).
  swingup:
    law: trajectory
    bounds: {theta1_dot: [-12, 12], theta2_dot: [-15, 15]}
# The robustness sweep's tops (docs/robustness.md), the ones every seed model is scored with so
# that the scores stay comparable: the pendubot's specified joint friction (pendubot_friction),
# 0.5 rad/s (m/s) of velocity noise, 20 ms of actuator lag and 40 ms of measurement delay.
robustness:
  friction: {theta1: 0.007, theta2: 0.002}
  velocity_noise: 0.5
  lag: 0.02
  delay: 0.04
