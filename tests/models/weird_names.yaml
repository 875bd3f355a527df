name: weird_names
description: >
  Cart-pole written in the energies form with parameter names that collide with sympy
  built-ins. theta is the pole angle from the UPWARD vertical (positive towards +x), x the cart
  position. N: cart mass, S: pole mass, E: pivot to pole COM, I: pole inertia about its COM,
  beta: cart viscous friction, gamma: gravitational acceleration.
coordinates: [x, theta]
inputs: [f]
parameters:
  I: 0.0075
  E: 0.165
  N: 0.463
  S: 0.236
  beta: 0.1
  gamma: 9.81
gravity: [0, -gamma]
kinetic: 0.5*(N + S)*x_dot**2 + S*E*x_dot*theta_dot*cos(theta) + 0.5*(I + S*E**2)*theta_dot**2
potential: S*gamma*E*cos(theta)
forces:
  x: f - beta*x_dot
equilibria:
  upright: {x: 0, theta: 0}
  down: {x: 0, theta: pi}
control:
  sample_time: 0.01
  limits: {f: 10}
  balance:
    equilibrium: upright
    method: lqr
    Q: [20, 0, 9, 0]
    R: 1
