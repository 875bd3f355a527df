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
  # Balance: a discrete LQR at the 1 ms sample time.  The document's continuous LQR (Q = diag(20,
  # 30, 5, 1), R = 3; REFERENCE.md's K = -30.310 -26.347 -5.190 -2.737, still checked by
  # tests/test_reference.py from this file's bodies) has a closed-loop pole at -1817 1/s: run at
  # 1 kHz its fastest mode has |z| = 0.834 nominally and goes unstable for small plant changes
  # (m1 -25 %: a 30 Hz limit cycle) and from 2 ms of delay.  These weights were found by
  # benchmarks/robustness_tune.py (python3 benchmarks/robustness_tune.py pendubot-dlqr 60 3:
  # a random search of Q x 10^+-2, R x 10^0..4 around the document's, the switch threshold and
  # the estimator's velocity process noise (see below), each candidate scored by the full sweep,
  # both configurations, on noise seeds 1000+, not the reported ones; candidate 11 of 60,
  # benchmarks/results/robustness_tune_pendubot-dlqr.json).  K = -1.072 -1.077 -0.184 -0.110,
  # closed-loop |z| <= 0.9967, fastest pole z = 0.918 (-85 1/s), stable with up to 5 ticks of
  # measurement delay in the linear loop (the document's K: unstable from 1 tick).
  balance:
    equilibrium: upright
    method: dlqr
    Q: [0.6428, 4.615, 4.681, 24.99]
    R: 2.178e+04
  # Swing-up: the report's collocated PFL of theta1 (tau = beta*v - alpha,
  # v = kp*(target - theta1) - kd*theta1_dot), but its gains (kp = 90, kd = 12, target pi/2) and
  # its theta1-only switcher (22/23 deg) do not balance this physically derived arm.  Found by
  # benchmarks/tune_pendubot.py (python benchmarks/tune_pendubot.py 1000 0): a random search of
  # 1000 candidates over kp 20..400, kd 2..40, target pi/2 +- 0.4 and a switcher on the LQR
  # cost-to-go (cost = dx' S dx: the region of attraction is far better described by the cost
  # than by theta1 alone): balance when cost < c, coast when cost < r*c; 406 pass, the chosen one
  # (kp = 74.56, kd = 14.56, target = 1.461, c = 33.49, r = 2.02, rounded here) settles fastest
  # among the top ten with all of 40 neighbours (+-10 % gains, target +-0.05) also passing.
  # (With the cost switcher even the report's kp = 90, kd = 12 balance here, but only after
  # ~4 s of chaotic spinning, sensitive to the third digit of the thresholds.)  These gains were
  # kept with the discrete balance design below; only the switch thresholds changed.  From rest
  # at down (modelgen simulate models/pendubot.yaml): one swing, balance from 0.25 s, settled at
  # 1.53 s, |tau| <= 0.27 N m.
  swingup:
    law: collocated_pfl_pd
    coordinate: theta1
    target: pi/2 - 0.11
    kp: 75
    kd: 14.5
  # Switch (retuned with the discrete design's S, same search as the balance weights): balance
  # when cost < 7.443e5, coast when cost < 1.238e6 (ratio 1.66).  The continuous design's
  # 33.5 / 67.5 were 0.156 S[0,0]; 7.443e5 is 0.305 of this S[0,0] = 2.439e6.
  switch:
    balance_when: cost < 7.443e+05
    coast_when: cost < 1.238e+06
  # The generated EKF (pendubot_estimator.c, run by firmware_sim/ and by the robustness sweep's
  # "controller + generated estimator" configuration): process noise on the velocities 0.02
  # rad/s/sqrt(s) instead of the default 2e-3.  It lets the filter follow the plant when the
  # plant is not its nominal model (the +-25 % sweeps) at the price of a noisier velocity
  # estimate.  The search above picked 0.2072, but with it the firmware loop (8192-count
  # encoders, float; tests/test_firmware.py) no longer settles: the quantised angles make the
  # velocity estimate too noisy.  A scan of this one number on the tuning seeds
  # (python3 benchmarks/robustness_tune.py pv pendubot 0.002 0.02 0.05 0.1 0.2072,
  # benchmarks/results/robustness_tune_pendubot-pv.json) gave estimator-configuration means
  # 0.579, 0.806, 0.825, 0.821, 0.806.  0.05 fails the firmware test with 1 count of encoder
  # noise and a 1-tick delay (tests/test_firmware.py::test_pendubot_with_noise_and_delay; 0.03
  # settles there at 1.86 s, 0.02 at 1.57 s, 0.002 at 1.51 s), so 0.02, the largest value with
  # a margin there.
  estimator:
    process_noise: {theta1_dot: 0.02, theta2_dot: 0.02}
