# A reaction-wheel pendulum: an aluminium rod on a bearing, a brass wheel on a small brushless
# motor at its tip. The motor turns the wheel against the rod; its torque is far too weak to
# hold the rod out of the vertical, so the rod is swung up by pumping (planned by modelgen,
# law trajectory with its defaults), then balanced by a discrete LQR.
name: reaction_wheel_lab
description: >
  Reaction-wheel pendulum (planar bodies); theta the rod from the downward vertical,
  phi the wheel relative to the rod, tau the motor torque between them.
coordinates: [theta, phi]          # rad, rad
inputs: [tau]                      # N m, the wheel motor's torque
parameters:
  mr: 0.12         # kg, rod with the motor's stator
  lr: 0.09         # m, pivot to the rod's COM
  Jr: 4.0e-4       # kg m^2, rod about its COM
  L: 0.16          # m, pivot to the wheel's axle
  mw: 0.2          # kg, wheel with the motor's rotor
  Jw: 3.6e-4       # kg m^2, wheel about its axle (0.5 mw r^2, r = 0.06 m)
  br: 2.0e-4       # N m s/rad, pivot bearing
  bw: 3.0e-5       # N m s/rad, wheel bearing and motor drag
  g: 9.81          # m/s^2
gravity: [0, -g]
bodies:
  rod:
    mass: mr
    com: [lr*sin(theta), -lr*cos(theta)]
    inertia: Jr
    angle: theta
  wheel:
    mass: mw
    com: [L*sin(theta), -L*cos(theta)]
    inertia: Jw
    angle: theta + phi
forces:
  theta: -br*theta_dot             # N m (the motor's torque acts between rod and wheel: on phi)
  phi: tau - bw*phi_dot            # N m
equilibria:
  down: {}
  upright: {theta: pi}
control:
  sample_time: 0.004               # s, 250 Hz
  limits: {tau: 0.1}               # N m, the motor's peak torque (holding the rod level needs 0.42)
  balance:
    equilibrium: upright
    method: dlqr
    Q: [50, 0.001, 1, 0.01]        # theta, phi, theta_dot, phi_dot (phi weighed only lightly)
    R: 100
  swingup:
    law: trajectory                # no knots, horizon or bounds: the tool's defaults
