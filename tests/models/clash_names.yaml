name: clash_names
description: >
  Cart-pole in the energies form whose names are those of the Python reference's own
  namespace: the cart position e (Euler's number in numpy), the pole angle sin (from the
  upward vertical), the force array; parameters E (pivot to pole COM), I (pole inertia about its
  COM), np (cart mass), math (pole mass), numpy (cart viscous friction), x0 (gravitational
  acceleration, also the first name sympy's common subexpressions take), tan and w (a soft rail
  wall tan*exp(1 + e^2/w^2), whose expansion holds Euler's number). The design and
  the C must be those of the same model with ordinary names.
coordinates: [e, sin]
inputs: [array]
parameters:
  I: 0.0075
  E: 0.165
  np: 0.463
  math: 0.236
  numpy: 0.1
  x0: 9.81
  tan: 0.002
  w: 0.5
gravity: [0, -x0]
kinetic: 0.5*(np + math)*e_dot**2 + math*E*e_dot*sin_dot*cos(sin) + 0.5*(I + math*E**2)*sin_dot**2
potential: math*x0*E*cos(sin) + tan*exp(1 + e**2/w**2)
forces:
  e: array - numpy*e_dot
equilibria:
  upright: {e: 0, sin: 0}
  down: {e: 0, sin: pi}
control:
  sample_time: 0.01
  limits: {array: 10}
  balance:
    equilibrium: upright
    method: lqr
    Q: [20, 0, 9, 0]
    R: 1
