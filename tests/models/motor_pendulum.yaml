name: motor_pendulum
description: >
  Single pendulum driven through a gearbox (ratio n) by a DC motor whose armature current i
  is a state; the input is the armature voltage V. theta is the pendulum angle from the
  DOWNWARD vertical (theta = pi upright). The rotor turns at n*theta_dot; motor torque
  Kt*i at the rotor is n*Kt*i at the pendulum; back-EMF Ke*n*theta_dot.
coordinates: [theta]
inputs: [V]
parameters:
  m: 0.1        # kg, pendulum
  l: 0.15       # m, pivot to COM
  J: 0.0002     # kg m^2, pendulum about its COM
  mr: 0.05      # kg, rotor (on the pivot axis)
  Jr: 1.0e-6    # kg m^2, rotor inertia
  n: 20         # gear ratio
  Kt: 0.02      # N m/A
  Ke: 0.02      # V s/rad
  Ra: 2.5       # ohm
  La: 0.001     # H
  b: 0.0005     # N m s/rad, pivot friction
  g: 9.81
gravity: [0, -g]
bodies:
  pendulum:
    mass: m
    com: [l*sin(theta), -l*cos(theta)]
    inertia: J
    angle: theta
  rotor:
    mass: mr
    com: [0, 0]
    inertia: Jr
    angle: n*theta
forces:
  theta: n*Kt*i - b*theta_dot
extra_states:
  i: (V - Ra*i - Ke*n*theta_dot)/La
outputs: [theta]
equilibria:
  down: {theta: 0}
  upright: {theta: pi}
control:
  limits: {V: 12}
  balance:
    equilibrium: upright
    method: lqr
    Q: [50, 1, 0]
    R: 0.1
