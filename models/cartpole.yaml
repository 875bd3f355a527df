name: cartpole
description: >
  Inverted pendulum on a belt-driven cart (PUC-Rio thesis). theta = 0 is upright; the pole's
  centre of mass is at (x + l sin(theta), l cos(theta)). Viscous cart friction b.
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
  # Swing-up: the thesis's energy shaping (sec. 4), theta = 0 upright. Ep is the pole's energy,
  # E_target = m*g*l upright at rest, kT scales the target. -kB*sat(x, -1, 1)**11 is the thesis's
  # rail wall (1 N at 0.29 m, the 5 N limit at 0.34 m; saturated so that float stays finite);
  # -kx*x - kv*x_dot a cart spring/damper that keeps the swing within the 0.5 m rail.
  # kick: 1 N when the law's output is exactly 0 (at rest hanging, sign(0) = 0).
  # Gains from a random search (research/README.md), kB from the delay sweep.
  swingup:
    law: expression
    expression:
      f: -kE*(kT*E_target - (0.5*(I + m*l**2)*theta_dot**2 + m*g*l*cos(theta)))*sign(theta_dot*cos(theta))
         - kB*sat(x, -1, 1)**11 - kx*x - kv*x_dot
    gains: {kE: 5.0, kT: 1, kB: 700000, kx: 15.5, kv: 0.6}
    kick: 1
  # Switch on the LQR cost-to-go dx' S dx rather than the thesis's |theta| < 0.5: the cost
  # measures the whole state the catch must absorb (a fast pole, a cart running to the rail).
  switch:
    balance_when: cost < 1064
  # The generated EKF: the actuator's noise (0.69 N std per tick, the top of the robustness
  # sweep's input noise) in its covariance, so that it follows a force kick at once, and its
  # measurement noise tuned online by the whiteness of the innovations (adapt).
  estimator:
    input_noise: {f: 0.69}
    adapt: true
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
