# A cart-pole written as its equations of motion, M(q) q_ddot + h(q, q_dot) = B u, worked out
# by hand: the cart on a 0.8 m rail, a 0.6 m aluminium pole on a bearing on the cart. The
# swing-up is planned by modelgen (law trajectory, its defaults) within the rail, the balance
# is a discrete LQR at the upright.
#   T = 1/2 (mc + m) x_dot^2 + m l cos(theta) x_dot theta_dot + 1/2 (J + m l^2) theta_dot^2
#   V = m g l cos(theta)
name: cartpole_equations
description: >
  Cart-pole in the equations form; x the cart on its rail, theta the pole from the upward
  vertical, f the belt's force on the cart.
coordinates: [x, theta]            # m, rad
inputs: [f]                        # N
parameters:
  mc: 0.6          # kg, cart
  m: 0.2           # kg, pole
  l: 0.3           # m, pivot to the pole's COM
  J: 6.0e-3        # kg m^2, pole about its COM (m (2 l)^2/12)
  bc: 0.4          # N s/m, cart viscous friction
  bp: 5.0e-4       # N m s/rad, pole bearing
  g: 9.81          # m/s^2
travel: {x: [-0.4, 0.4]}           # m, the rail between its end stops
mass_matrix:                       # kg, kg m, kg m^2
  - [mc + m, m*l*cos(theta)]
  - [m*l*cos(theta), J + m*l**2]
bias:                              # N, N m: centrifugal, gravity and friction
  - -m*l*sin(theta)*theta_dot**2 + bc*x_dot
  - -m*g*l*sin(theta) + bp*theta_dot
forces:                            # B u: the belt pulls the cart only
  x: f
equilibria:
  upright: {}
  down: {theta: pi}
control:
  sample_time: 0.005               # s, 200 Hz
  limits: {f: 6}                   # N, the belt motor's peak force
  balance:
    equilibrium: upright
    method: dlqr
    Q: [10, 40, 1, 1]              # x, theta, x_dot, theta_dot
    R: 0.2
  swingup:
    law: trajectory                # no knots, horizon or bounds: the tool's defaults
