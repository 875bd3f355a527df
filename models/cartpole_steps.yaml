name: cartpole_steps
description: >
  The cart-pole of cartpole.yaml tracking the thesis's point-to-point cart trajectory (sec.
  5.2.1, eq. 5-1): x_ref = 0.25 m for 0-5 s, -0.25 m for 5-10 s, 0.15 m from 10 s, with the
  thesis's discrete LQR (Q1 = diag(20, 0, 9, 0), Q2 = 1), u = -K (x - x_ref). Balance only:
  start upright (modelgen simulate models/cartpole_steps.yaml --x0 theta=0).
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
    reference: {x: 0.25 - 0.5*step(t - 5) + 0.4*step(t - 10)}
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
