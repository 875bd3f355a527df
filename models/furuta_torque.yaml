# A torque-driven Furuta (rotary inverted) pendulum of a desktop lab rig: a horizontal arm on a
# current-controlled DC motor, a pendulum rod on a bearing at the arm's tip. The motor turns the
# arm about the vertical; it cannot lift the pendulum statically at all, so the pendulum is swung
# up (planned by modelgen, law trajectory with its defaults) and balanced by a discrete LQR.
name: furuta_torque
description: >
  Torque-driven Furuta pendulum (spatial bodies, 3-D gravity); theta1 the arm about the
  vertical, theta2 the pendulum about the arm's axis, 0 hanging and pi upright.
coordinates: [theta1, theta2]      # rad, rad
inputs: [tau]                      # N m, the motor's torque on the arm
parameters:
  La: 0.085        # m, motor axis to the pendulum's bearing
  la: 0.0425       # m, motor axis to the arm's COM
  ma: 0.095        # kg, arm
  Ja: 5.7e-5       # kg m^2, arm about its COM, across its length (ma La^2/12)
  Jh: 2.0e-6       # kg m^2, arm about its own axis (the hub)
  lp: 0.0645       # m, bearing to the pendulum's COM
  mp: 0.024        # kg, pendulum rod
  Jp: 3.3e-5       # kg m^2, pendulum about its COM, across its length (mp (2 lp)^2/12)
  ba: 5.0e-4       # N m s/rad, arm: bearing and the motor's back-EMF through the current loop
  bp: 1.0e-5       # N m s/rad, pendulum bearing
  g: 9.81          # m/s^2
gravity: [0, 0, -g]
bodies:
  arm:
    mass: ma
    com: [la*cos(theta1), la*sin(theta1), 0]
    rotation: [[z, theta1]]
    inertia: [Jh, Ja, Ja]          # body x along the arm
  pendulum:
    mass: mp
    com: [La*cos(theta1) - lp*sin(theta1)*sin(theta2),
          La*sin(theta1) + lp*cos(theta1)*sin(theta2),
          -lp*cos(theta2)]
    rotation: [[z, theta1], [x, theta2]]
    inertia: [Jp, Jp, 0]           # body z along the rod
forces:
  theta1: tau - ba*theta1_dot      # N m
  theta2: -bp*theta2_dot           # N m
equilibria:
  down: {}
  upright: {theta2: pi}
control:
  sample_time: 0.004               # s, 250 Hz
  limits: {tau: 0.04}              # N m, the motor's peak torque at its current limit
  balance:
    equilibrium: upright
    method: dlqr
    Q: [1, 20, 0.05, 0.5]          # theta1, theta2, theta1_dot, theta2_dot
    R: 500
  swingup:
    law: trajectory                # no knots, horizon or bounds: the tool's defaults
