name: double_cartpole
description: >
  Double inverted pendulum on a cart. x is the cart position (m, positive to the right);
  theta1 and theta2 are the ABSOLUTE angles of the lower and upper links measured from the
  UPWARD vertical, positive clockwise (towards +x). All zero is balanced upright.
  Force f on the cart, viscous cart friction bc, viscous friction at both pivots.
coordinates: [x, theta1, theta2]
inputs: [f]
parameters:
  mc: 0.8       # kg, cart
  m1: 0.2       # kg, lower link
  m2: 0.15      # kg, upper link
  l1: 0.3       # m, lower link length (pivot to pivot)
  lc1: 0.15     # m, cart pivot to lower COM
  lc2: 0.15     # m, middle pivot to upper COM
  J1: 0.0015    # kg m^2, lower link about its COM
  J2: 0.001125  # kg m^2, upper link about its COM
  bc: 0.5       # N s/m, cart friction
  b1: 0.001     # N m s/rad, cart pivot friction
  b2: 0.001     # N m s/rad, middle pivot friction
  g: 9.81
gravity: [0, -g]
bodies:
  cart:
    mass: mc
    com: [x, 0]
  lower:
    mass: m1
    com: [x + lc1*sin(theta1), lc1*cos(theta1)]
    inertia: J1
    angle: pi/2 - theta1
  upper:
    mass: m2
    com: [x + l1*sin(theta1) + lc2*sin(theta2), l1*cos(theta1) + lc2*cos(theta2)]
    inertia: J2
    angle: -theta2
forces:
  x: f - bc*x_dot
  theta1: -b1*theta1_dot + b2*(theta2_dot - theta1_dot)
  theta2: -b2*(theta2_dot - theta1_dot)
state_order: [x, x_dot, theta1, theta1_dot, theta2, theta2_dot]
equilibria:
  upright: {x: 0, theta1: 0, theta2: 0}
  down: {x: 0, theta1: pi, theta2: pi}
  folded: {theta1: pi, theta2: 0}
control:
  sample_time: 0.005
  limits: {f: 20}
  balance:
    equilibrium: upright
    method: lqr
    Q: [10, 1, 100, 1, 100, 1]
    R: 0.1
