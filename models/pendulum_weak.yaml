# Torque-limited simple pendulum: one rigid link on a motor shaft, the motor too weak to lift
# it straight up, so a swing-up has to pump energy over several swings.
# Numbers: an illustrative lab-size link, not a measured one: a 0.3 m, 60 g aluminium rod with
# a 140 g bob at its end (together 0.2 kg, the COM 0.255 m from the shaft, 1.4e-3 kg m^2 about
# the COM), light viscous friction in the bearing and motor.
# theta is the angle from the downward vertical (theta = pi is upright).
# The torque limit, 0.2 N m, is 0.4 of m g l = 0.50 N m, the torque that holds it horizontal.
name: pendulum_weak
description: >
  Simple pendulum with a weak motor at the pivot (illustrative lab-size numbers): one rigid
  link, theta from the downward vertical (pi upright); the torque limit is 0.4 m g l, so it
  must pump to swing up.
coordinates: [theta]
inputs: [tau]
parameters:
  m: 0.2          # kg, rod and bob
  l: 0.255        # m, pivot to the COM
  I: 1.4e-3       # kg m^2, about the COM
  b: 5.0e-4       # N m s/rad, viscous friction at the pivot
  g: 9.81         # m/s^2
gravity: [0, -g]
bodies:
  link:
    mass: m
    com: [l*sin(theta), -l*cos(theta)]
    inertia: I
    angle: theta
forces:
  theta: tau - b*theta_dot
equilibria:
  down: {theta: 0}
  upright: {theta: pi}
control:
  sample_time: 0.002
  limits: {tau: 0.2}
  # Balance: a discrete LQR at the 2 ms sample time. K = 1.59 0.374: the angle gain is about
  # three times the gravity stiffness m g l, so the limit is reached 0.13 rad from upright.
  balance:
    equilibrium: upright
    method: dlqr
    Q: [10, 1]
    R: 10
  # Swing-up: planned by modelgen (law trajectory); 0.4 m g l of torque, so it pumps.
  swingup:
    law: trajectory
