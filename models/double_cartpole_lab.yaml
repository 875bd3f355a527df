# A double inverted pendulum on a belt-driven lab cart: two aluminium rods in series, the lower
# one on a bearing on the cart, the upper one on a bearing at the lower rod's tip. Only the cart
# is driven (a force from the belt motor); the swing-up is planned by modelgen
# (law trajectory, its defaults), the balance is a discrete LQR at the upright.
name: double_cartpole_lab
description: >
  Double inverted pendulum on a cart (planar bodies); x the cart on its 1.2 m rail,
  theta1 the lower rod from the upward vertical, theta2 the upper rod relative to the lower one.
coordinates: [x, theta1, theta2]   # m, rad, rad
inputs: [f]                        # N, the belt's force on the cart
parameters:
  mc: 0.9          # kg, cart with the belt clamp
  m1: 0.12         # kg, lower rod
  L1: 0.3          # m, lower rod's length (its pivot to the upper rod's pivot)
  l1: 0.15         # m, cart pivot to the lower rod's COM
  J1: 9.0e-4       # kg m^2, lower rod about its COM (m1 L1^2/12)
  m2: 0.08         # kg, upper rod
  l2: 0.15         # m, upper pivot to the upper rod's COM
  J2: 6.0e-4       # kg m^2, upper rod about its COM (m2 (2 l2)^2/12)
  bc: 0.5          # N s/m, cart viscous friction (belt and linear bearings)
  b1: 2.0e-4       # N m s/rad, lower bearing
  b2: 1.0e-4       # N m s/rad, upper bearing
  g: 9.81          # m/s^2
gravity: [0, -g]
travel: {x: [-0.6, 0.6]}           # m, the rail between its end stops
bodies:
  cart:
    mass: mc
    com: [x, 0]
  rod1:
    mass: m1
    com: [x + l1*sin(theta1), l1*cos(theta1)]
    inertia: J1
    angle: theta1
  rod2:
    mass: m2
    com: [x + L1*sin(theta1) + l2*sin(theta1 + theta2), L1*cos(theta1) + l2*cos(theta1 + theta2)]
    inertia: J2
    angle: theta1 + theta2
forces:
  x: f - bc*x_dot                  # N
  theta1: -b1*theta1_dot           # N m (the upper bearing's torque acts on the relative theta2 only)
  theta2: -b2*theta2_dot           # N m
equilibria:
  upright: {}                      # both rods up
  down: {theta1: pi}               # both rods hanging
control:
  sample_time: 0.005               # s, 200 Hz
  limits: {f: 20}                  # N, the belt motor's peak force
  balance:
    equilibrium: upright
    method: dlqr
    Q: [20, 100, 100, 1, 1, 1]     # x, theta1, theta2, then their velocities
    R: 0.05
  swingup:
    law: trajectory                # no knots, horizon or bounds: the tool's defaults
