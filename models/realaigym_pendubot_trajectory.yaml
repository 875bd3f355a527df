# RealAIGym double pendulum as a pendubot, imported by modelgen's RealAIGym importer, with the
# swing-up modelgen plans itself (law trajectory) instead of models/realaigym_pendubot.yaml's PFL.
# Made by: modelgen import realaigym tests/data/realaigym_model_1.1/model_parameters.yml --robot pendubot --torque-limit 6 -o models/realaigym_pendubot.yaml
# Their conventions: q1 from the downward vertical, q2 relative to link 1; q = 0 hangs
# down, q1 = pi is upright. I1, I2 are inertias ABOUT THE JOINT AXES; their mass matrix
#   M11 = I1 + I2 + m2 l1^2 + 2 m2 l1 r2 cos q2 + gr^2 Ir + Ir
#   M12 = I2 + m2 l1 r2 cos q2 - gr Ir,  M22 = I2 + gr^2 Ir
# (a rotor Ir behind gear gr on each joint, as their plant has, whichever is actuated).
# Friction b_i*q_i_dot + cf_i*atan(100*q_i_dot) (their smoothed Coulomb term).
# The pendubot actuates joint 1 (q1); torque limit 6 N m (given on import).
name: realaigym_pendubot_trajectory
description: >
  RealAIGym double pendulum (dfki-ric-underactuated-lab) as a pendubot: motor at joint 1. q1 is the angle of link 1 from the downward vertical, q2 the angle of link 2 relative to link 1; q = 0 hangs down.
coordinates: [q1, q2]
inputs: [tau]
parameters:
  m1: 0.5234602302310271    # kg, link 1
  m2: 0.6255677234174437    # kg, link 2
  l1: 0.2    # m, link 1 length (joint 1 to joint 2)
  l2: 0.3    # m, link 2 length
  r1: 0.2    # m, joint 1 to the centre of mass of link 1
  r2: 0.25569305436052964    # m, joint 2 to the centre of mass of link 2
  I1: 0.031887199591513114    # kg m^2, link 1 about the joint-1 axis (not its centre of mass)
  I2: 0.05086984812807257    # kg m^2, link 2 about the joint-2 axis (not its centre of mass)
  Ir: 0    # kg m^2, motor rotor inertia
  gr: 6    # gear ratio
  b1: 0    # N m s, viscous friction, joint 1
  b2: 0    # N m s, viscous friction, joint 2
  cf1: 0    # N m, Coulomb friction, joint 1
  cf2: 0    # N m, Coulomb friction, joint 2
  g: 9.81    # m/s^2
kinetic: >-
  0.5*(I1 + I2 + m2*l1**2 + 2*m2*l1*r2*cos(q2) + gr**2*Ir + Ir)*q1_dot**2
  + (I2 + m2*l1*r2*cos(q2) - gr*Ir)*q1_dot*q2_dot
  + 0.5*(I2 + gr**2*Ir)*q2_dot**2
potential: -m1*g*r1*cos(q1) - m2*g*(l1*cos(q1) + r2*cos(q1 + q2))
forces:
  q1: "tau - b1*q1_dot - cf1*atan(100*q1_dot)"
  q2: "-b2*q2_dot - cf2*atan(100*q2_dot)"
draw:                            # the joints and the tip, for the animation
  points:
    joint1: [0, 0]
    joint2: [l1*sin(q1), -l1*cos(q1)]
    tip: [l1*sin(q1) + l2*sin(q1 + q2), -l1*cos(q1) - l2*cos(q1 + q2)]
equilibria:
  down: {}
  upright: {q1: pi}
control:
  sample_time: 0.002    # s, their leaderboards' dt
  limits: {tau: 6}
  # Balance: a discrete LQR at the sample time, on the ZOH model at upright (add a
  # swing-up law and switch to start from hanging: docs/model-format.md).
  balance:
    equilibrium: upright
    method: dlqr
    Q: [10, 10, 1, 1]
    R: 1
  # The generated EKF: velocity process noise 0.02 rad/s/sqrt(s) (default 2e-3), as
  # pendubot.yaml's, so that it follows an arm that is not its nominal model (the Monte Carlo
  # with the estimator, benchmarks/monte_carlo.py).
  estimator:
    process_noise: {q1_dot: 0.02, q2_dot: 0.02}
  # Swing-up: planned by modelgen (law trajectory) and tracked by a time-varying LQR, with
  # the joint speeds bounded (unbounded, the plan reaches 12 and 19 rad/s and is more
  # sensitive to model error and delay: docs/realaigym.md).
  swingup:
    law: trajectory
    bounds: {q1_dot: [-6, 6], q2_dot: [-10, 10]}
# The robustness sweep's tops (docs/robustness.md), the ones every seed model is scored with so
# that the scores stay comparable: the pendubot's specified joint friction (pendubot_friction),
# 0.5 rad/s (m/s) of velocity noise, 20 ms of actuator lag and 40 ms of measurement delay.
robustness:
  friction: {q1: 0.007, q2: 0.002}
  velocity_noise: 0.5
  lag: 0.02
  delay: 0.04
