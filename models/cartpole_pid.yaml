name: cartpole_pid
description: >
  The cart-pole of cartpole.yaml balanced by the thesis's first controller (sec. 4.3.1): a PID
  on theta and a PID on x, summed, f = -(PID_theta(e_theta) + PID_x(e_x)), e = state - reference,
  the derivative from the measured velocity. It tracks the thesis's steps 0.25 / -0.25 /
  0.15 m at 0 / 5 / 10 s. Balance only: start upright
  (modelgen simulate models/cartpole_pid.yaml --x0 theta=0).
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
    method: pid
    # The thesis gives no PID gains. These are dlqr on the augmented discrete system (ZOH at
    # 10 ms, integrators of x and theta) with Q = diag(20, 0, 9, 0, 20, 0), R = 1, whose
    # state feedback is exactly the two summed PIDs, rounded to 4 digits:
    # `python3 research/cartpole_tracking.py --pid-gains`. The theta integral cannot be
    # moved (theta/f has a zero at s = 0), so ki on theta is 0: that PID is a PD.
    pid:
      theta: {kp: -28.63, ki: 0, kd: -5.238}
      x: {kp: -7.914, ki: -4.132, kd: -5.653}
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
