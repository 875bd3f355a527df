name: reaction_wheel
description: >
  Reaction-wheel pendulum. theta is the pendulum angle from the DOWNWARD vertical
  (counter-clockwise positive; theta = pi is upright); phi is the ABSOLUTE angle of the wheel
  (relative to the world, not to the pendulum). The motor on the pendulum drives the wheel with
  torque tau: +tau on the wheel, -tau on the pendulum. Viscous friction at the pivot (bp) and in
  the wheel bearing (bw, on the relative speed phi_dot - theta_dot).
coordinates: [theta, phi]
inputs: [tau]
parameters:
  mp: 0.2       # kg, pendulum rod (with motor stator)
  lp: 0.12      # m, pivot to pendulum COM
  Jp: 0.001     # kg m^2, pendulum about its COM
  mw: 0.15      # kg, wheel
  lw: 0.2       # m, pivot to wheel axle
  Iw: 0.0006    # kg m^2, wheel about its axle
  bp: 0.0005    # N m s/rad
  bw: 0.00005   # N m s/rad
  g: 9.81
gravity: [0, -g]
bodies:
  pendulum:
    mass: mp
    com: [lp*sin(theta), -lp*cos(theta)]
    inertia: Jp
    angle: theta
  wheel:
    mass: mw
    com: [lw*sin(theta), -lw*cos(theta)]
    inertia: Iw
    angle: phi
forces:
  theta: -tau - bp*theta_dot + bw*(phi_dot - theta_dot)
  phi: tau - bw*(phi_dot - theta_dot)
equilibria:
  down: {theta: 0, phi: 0}
  upright: {theta: pi, phi: 0}
control:
  limits: {tau: 0.5}
  balance:
    equilibrium: upright
    method: lqr
    Q: [100, 0.1, 1, 0.05]
    R: 10
