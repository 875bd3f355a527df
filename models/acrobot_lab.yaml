# A lab acrobot: a passive shoulder, a geared motor at the elbow (tests/data/acrobot_lab.urdf).
# Made by `modelgen import urdf tests/data/acrobot_lab.urdf -o models/acrobot_lab.yaml`; the
# import writes the dynamics (the links' lengths and offsets as parameters) and the torque
# limit only, so the sample time, the balance at the upright and the planned swing-up (law
# trajectory, its defaults) under `control` were added by hand, with the comments on units.
# The elbow cannot lift the arm statically at any torque: the links' combined COM can be held
# over the shoulder only while the upper link is within 10 degrees of the vertical.
# Imported from the URDF acrobot_lab.urdf by `modelgen import urdf` (docs/importers.md).
# Coordinates are the joints (angles in rad, prismatic positions in m), named after them;
# masses and inertias are parameters named after the links, taken as URDF centre-of-mass
# values; gravity along -z of the URDF's world frame; fixed joints merged into their parent.
# Forces: inputs of the transmission (or the chosen actuated) joints, -damping*q_dot and
# -friction*sign(q_dot) from <dynamics>; limits from <limit effort>.
# down / upright: minimum / maximum of the potential over the revolute joints at 0 or pi,
# refined to the exact stationary point.
name: acrobot_lab
description: >
  Lab acrobot imported from a URDF (planar bodies); shoulder the passive upper link from the
  downward vertical, elbow the driven lower link relative to it, tau_elbow the elbow torque.
coordinates: [shoulder, elbow]   # rad: the upper link from the downward vertical, the lower link relative to it
inputs: [tau_elbow]              # N m, the elbow motor
parameters:
  m_upper: 0.25    # kg, link upper
  I_upper: 0.00094    # kg m^2, about the centre of mass, about the plane normal
  m_lower: 0.08    # kg, link lower
  I_lower: 0.000417    # kg m^2, about the centre of mass, about the plane normal
  l_world: 0.6    # m, shoulder's origin in link world's frame, along +z
  l_upper: 0.2    # m, elbow's origin in link upper's frame, along -z
  lc_upper: 0.16    # m, the centre of mass of upper in its frame, along -z
  lc_lower: 0.125    # m, the centre of mass of lower in its frame, along -z
  b_shoulder: 0.0005    # N m s, viscous damping
  b_elbow: 0.001    # N m s, viscous damping
  g: 9.81    # m/s^2
gravity: [0, "-g"]
# plane: e1 = (-1, 0, 0), e2 = (0, 0, 1) of the URDF world; angles positive about n = (0, 1, 0)
bodies:
  upper:
    mass: m_upper
    com: [lc_upper*sin(shoulder), l_world - lc_upper*cos(shoulder)]
    inertia: I_upper
    angle: shoulder
  lower:
    mass: m_lower
    com: [l_upper*sin(shoulder) + lc_lower*sin(elbow + shoulder), "-l_upper*cos(shoulder) + l_world - lc_lower*cos(elbow + shoulder)"]
    inertia: I_lower
    angle: elbow + shoulder
forces:
  shoulder: "-b_shoulder*shoulder_dot"
  elbow: tau_elbow - b_elbow*elbow_dot
equilibria:
  down: {}
  upright: {shoulder: pi}
control:
  sample_time: 0.004               # s, 250 Hz
  limits: {tau_elbow: 0.6}         # N m, the elbow motor's peak torque (the URDF's effort)
  balance:
    equilibrium: upright
    method: dlqr
    Q: [10, 10, 1, 1]              # shoulder, elbow, shoulder_dot, elbow_dot
    R: 100
  swingup:
    law: trajectory                # no knots, horizon or bounds: the tool's defaults
  estimator:
    encoder_counts: 20000          # counts per turn: 5000-line optical encoders in quadrature
