name: cartpole_sine
description: >
  The cart-pole of cartpole.yaml tracking the thesis's sinusoidal cart trajectory (sec.
  5.2.2): x_ref = 0.3 sin(2t), with the thesis's discrete LQR (Q1 = diag(20, 0, 9, 0),
  Q2 = 1), u = -K (x - x_ref). Balance only: start upright
  (modelgen simulate models/cartpole_sine.yaml --x0 theta=0).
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
  balance:
    equilibrium: upright
    method: dlqr
    Q: [20, 0, 9, 0]
    R: 1
    # The thesis's X_d(t) = 0.3 sin(2t) as a whole state trajectory plus the input that makes
    # the linearised model follow it (feedforward, u = f_ref - K (x - x_ref)); the coefficients
    # are the steady state at 2 rad/s of the linearisation at upright, printed by
    # `python3 research/cartpole_tracking.py --sine-reference`. With x alone as the reference
    # the RMS error is ~0.32 m.
    reference:
      x: 0.3*sin(2*t)
      x_dot: 0.6*cos(2*t)
      theta: (-0.1067576144306466)*sin(2*t)
      theta_dot: (-0.21351522886129326)*cos(2*t)
      f: (-0.8221714339762826)*sin(2*t) + (0.06000000000000003)*cos(2*t)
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
