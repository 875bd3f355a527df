name: acrobot
description: >
  Acrobot: planar two-link arm with a passive shoulder and a motor at the elbow.
  theta1 is the absolute angle of link 1 measured from the DOWNWARD vertical
  (counter-clockwise positive), theta2 is the elbow angle of link 2 relative to link 1.
  theta1 = 0, theta2 = 0 hangs straight down; theta1 = pi, theta2 = 0 is straight up.
  Links are uniform bars; viscous friction at both joints.
coordinates: [theta1, theta2]
inputs: [tau]
parameters:
  m1: 0.9       # kg, link 1
  m2: 0.6       # kg, link 2
  l1: 0.3       # m, shoulder-to-elbow length
  l2: 0.32      # m, link 2 length
  lc1: 0.15     # m, shoulder to COM of link 1
  lc2: 0.16     # m, elbow to COM of link 2
  b1: 0.005     # N m s/rad, shoulder friction
  b2: 0.004     # N m s/rad, elbow friction
  g: 9.81
gravity: [0, -g]
bodies:
  link1:
    mass: m1
    com: [lc1*sin(theta1), -lc1*cos(theta1)]
    inertia: m1*l1**2/12
    angle: theta1
  link2:
    mass: m2
    com: [l1*sin(theta1) + lc2*sin(theta1 + theta2), -l1*cos(theta1) - lc2*cos(theta1 + theta2)]
    inertia: m2*l2**2/12
    angle: theta1 + theta2
forces:
  theta1: -b1*theta1_dot
  theta2: tau - b2*theta2_dot
equilibria:
  down: {theta1: 0, theta2: 0}
  upright: {theta1: pi, theta2: 0}
control:
  limits: {tau: 4}
  balance:
    equilibrium: upright
    method: lqr
    Q: [100, 50, 5, 5]
    R: 1
