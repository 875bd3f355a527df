# The cart-pole of cartpole.yaml for the optimal swing-up (law trajectory): the same
# mechanics, force limit (5 N), balance design and estimator; what differs is that the
# energy-shaping swing-up (with its rail wall) and the cost-to-go switch are left out, for a
# planned trajectory tracked by a time-varying LQR to replace.
name: cartpole_trajectory
description: >
  Inverted pendulum on a belt-driven cart (PUC-Rio thesis), for the optimal swing-up.
  theta = 0 is upright; the pole's centre of mass is at (x + l sin(theta), l cos(theta)).
  Viscous cart friction b.
coordinates: [x, theta]
inputs: [f]
parameters:
  M: 0.463      # kg, cart
  m: 0.236      # kg, pole
  l: 0.165      # m, pivot to pole COM
  I: 0.0075     # kg m^2, pole about its COM
  b: 0.1        # N s/m, cart viscous friction
  g: 9.81
gravity: [0, -g]
bodies:
  cart:
    mass: M
    com: [x, 0]
  pole:
    mass: m
    com: [x + l*sin(theta), l*cos(theta)]
    inertia: I
    angle: -theta
forces:
  x: f - b*x_dot
state_order: [x, x_dot, theta, theta_dot]
outputs: [x, theta]
equilibria:
  upright: {x: 0, theta: 0}
  down: {x: 0, theta: pi}
control:
  sample_time: 0.01
  limits: {f: 5}
  # Balance: a discrete LQR as the thesis's (sec. 2.6: Q = diag(20, 0, 9, 0), R = 1, whose K
  # tests/test_reference.py reproduces), with the velocities weighted and the input cheaper
  # for robustness to input noise and delay (chosen by the robustness sweep; see
  # docs/robustness.md). Also Ackermann poles at 0.95 (reported in analysis.json).
  balance:
    equilibrium: upright
    method: dlqr
    Q: [20, 30, 9, 3]
    R: 0.5
    poles: [0.95, 0.95, 0.95, 0.95]
  # The generated EKF: the actuator's noise (0.69 N std per tick, the top of the robustness
  # sweep's input noise) in its covariance, so that it follows a force kick at once, and its
  # measurement noise tuned online by the whiteness of the innovations (adapt).
  estimator:
    input_noise: {f: 0.69}
    adapt: true
  # Swing-up: planned by modelgen (law trajectory) instead of the base model's energy law,
  # the cart kept 0.05 m inside its 0.5 m rail.
  swingup:
    law: trajectory
    horizon: 6
    knots: 60
    bounds: {x: [-0.45, 0.45]}
# The rail: the cart may travel 0.5 m either side of the centre (the bench's rail ends in limit
# switches). The controller faults beyond it, and a robustness run that leaves it fails "rail".
travel: {x: 0.5}
# The robustness sweep's tops (docs/robustness.md), the ones every seed model is scored with so
# that the scores stay comparable: the pendubot's specified joint friction (pendubot_friction),
# 0.5 rad/s (m/s) of velocity noise, 20 ms of actuator lag and 40 ms of measurement delay.
robustness:
  friction: {x: 0.007, theta: 0.002}
  velocity_noise: 0.5
  lag: 0.02
  delay: 0.04
