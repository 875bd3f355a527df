name: explicit_pendulum
description: >
  Damped point-mass pendulum given directly as its equation of motion
  m l^2 theta_ddot + c theta_dot + m g l sin(theta) = tau.
  theta is measured from the DOWNWARD vertical; theta = pi is upright.
coordinates: [theta]
inputs: [tau]
parameters:
  m: 0.25       # kg
  l: 0.4        # m
  c: 0.02       # N m s/rad, viscous damping at the pivot
  g: 9.81
gravity: [0, -g]
mass_matrix: [[m*l**2]]
bias: [c*theta_dot + m*g*l*sin(theta)]
forces:
  theta: tau
equilibria:
  down: {theta: 0}
  upright: {theta: pi}
control:
  limits: {tau: 1.5}
  balance:
    equilibrium: upright
    method: lqr
    Q: [10, 1]
    R: 1
