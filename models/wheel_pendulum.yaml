# Reaction-wheel pendulum: a rod on a passive pivot with a motor at its tip that spins a wheel;
# the motor torque between rod and wheel is the only input, and its reaction on the rod is what
# swings it up and balances it (the system of D. J. Block, K. J. Astrom and M. W. Spong, "The
# Reaction Wheel Pendulum", Morgan & Claypool, 2007).
# Numbers: an illustrative lab-size rig, not a measured one: a 0.2 m aluminium rod (with the
# motor's stator at its tip) and a 0.12 kg, 100 mm rim wheel (its mass mostly at r = 50 mm:
# I = m r^2 = 3e-4 kg m^2) on a small gimbal motor of 0.15 N m peak torque; bearing friction
# small.
# Coordinates: theta, the rod's angle from the downward vertical (theta = pi is upright);
# phi, the wheel's angle relative to the rod (what the motor's encoder reads). The motor
# torque tau does work on phi alone; its reaction on the rod is in the Lagrangian.
# The torque limit, 0.15 N m, is about a third of the 0.43 N m that holds the rod horizontal
# ((mp lp + mw lw) g), so a swing-up has to pump.
name: wheel_pendulum
description: >
  Reaction-wheel pendulum (illustrative lab-size numbers): a 0.2 m rod with a motor-driven
  wheel at its tip. theta is the rod angle from the downward vertical (pi upright), phi the
  wheel angle relative to the rod; the input is the motor torque between rod and wheel.
coordinates: [theta, phi]
inputs: [tau]
parameters:
  mp: 0.15        # kg, rod with the motor stator
  lp: 0.13        # m, pivot to the rod's COM (stator included)
  Jp: 8.0e-4      # kg m^2, rod with stator about its COM
  mw: 0.12        # kg, wheel (with the motor rotor)
  lw: 0.2         # m, pivot to the wheel axle
  Iw: 3.0e-4      # kg m^2, wheel about its axle
  bp: 1.0e-4      # N m s/rad, pivot viscous friction
  bw: 2.0e-5      # N m s/rad, motor bearing viscous friction (on the relative speed)
  g: 9.81         # m/s^2
gravity: [0, -g]
bodies:
  rod:
    mass: mp
    com: [lp*sin(theta), -lp*cos(theta)]
    inertia: Jp
    angle: theta
  wheel:
    mass: mw
    com: [lw*sin(theta), -lw*cos(theta)]
    inertia: Iw
    angle: theta + phi
forces:
  theta: -bp*theta_dot
  phi: tau - bw*phi_dot
equilibria:
  down: {theta: 0, phi: 0}
  upright: {theta: pi, phi: 0}
control:
  sample_time: 0.002
  limits: {tau: 0.15}
  # Balance: a discrete LQR at the 2 ms sample time. The wheel angle is free (any phi is an
  # equilibrium), so it gets a small weight: the loop brings the wheel back slowly instead of
  # keeping a mode on the stability boundary; the rod angle is weighted most.
  balance:
    equilibrium: upright
    method: dlqr
    Q: [10, 1.0e-3, 1, 1.0e-3]
    R: 10
  # Swing-up: planned by modelgen (law trajectory); the wheel must pump the rod up.
  swingup:
    law: trajectory
    horizon: 6
    knots: 80
