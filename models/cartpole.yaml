name: cartpole
description: >
  Inverted pendulum on a belt-driven cart (PUC-Rio thesis). theta = 0 is upright; the pole's
  centre of mass is at (x + l sin(theta), l cos(theta)). Viscous cart friction b.
coordinates: [x, theta]
inputs: [f]
parameters:
  M: 0.463      # kg, cart
  m: 0.236      # kg, pole
  l: 0.165      # m, pivot to pole COM
  I: 0.0075     # kg m^2, pole about its COM
  b: 0.1        # N s/m, cart viscous friction
  g: 9.81
gravity: [0, -g]
bodies:
  cart:
    mass: M
    com: [x, 0]
  pole:
    mass: m
    com: [x + l*sin(theta), l*cos(theta)]
    inertia: I
    angle: -theta
forces:
  x: f - b*x_dot
state_order: [x, x_dot, theta, theta_dot]
outputs: [x, theta]
equilibria:
  upright: {x: 0, theta: 0}
  down: {x: 0, theta: pi}
control:
  sample_time: 0.01
  limits: {f: 5}
  # Balance: a discrete LQR, as the thesis's (sec. 2.6: Q = diag(20, 0, 9, 0), R = 1, whose K
  # tests/test_reference.py reproduces), with the velocities weighted and the input cheaper,
  # a stiffer velocity loop: Q = diag(20, 30, 9, 3), R = 0.5 (modelgen robustness, issue #6,
  # picked from 57 variants on the tuning noise seeds 1000+, with the estimator's adapt below;
  # benchmarks/results/robustness_variants_cartpole-adapt-*.json).  A filter alone cannot lift the
  # input-noise criterion past what the gain holds on the exact state (about 0.5 for the
  # thesis's K); this one holds 0.67 on the exact state and 0.57 with the estimator.  Heavier velocity
  # weights or R 0.3 do better on input noise but catch worse (mass and delay sweeps).  The
  # price: from theta = 0.2 rad it saturates at 5 N and settles in 2.42 s (the thesis's K 1.76 s,
  # benchmarks/cartpole_tracking.py).
  balance:
    equilibrium: upright
    method: dlqr
    Q: [20, 30, 9, 3]
    R: 0.5
    poles: [0.95, 0.95, 0.95, 0.95]
  # Swing-up: the thesis's energy shaping (sec. 4), with theta = 0 upright.  Ep is the pole's
  # energy (0.5*(I + m*l^2)*theta_dot^2 + m*g*l*cos(theta); dEp/dt = -m*l*cos(theta)*theta_dot*x_ddot),
  # E_target = m*g*l (upright at rest; the cart's kinetic energy is left out of Ep on purpose),
  # scaled by kT (1: the thesis's target; robustness_tune.py cartpole-local searches 1..1.3).
  # Added to the thesis's -kB*x^11 rail term: a cart spring/damper -kx*x - kv*x_dot, without which
  # the 5 N swing needs ~0.9 m of rail.  kick: 1 N when the law's output is exactly 0 (at rest
  # hanging, sign(0) = 0).  Gains from benchmarks/tune_cartpole.py (random search, then a local
  # search: 88 % of +-15 % neighbours also pass with |x| < 0.45 m; that was with the thesis's
  # 0.5 rad switch, since replaced by the cost switch below).  kB was 85000 from that search; it
  # is 700000 since (modelgen robustness): the delay sweep's failures were the *swing* leaving
  # the rail (mode SWINGUP, beyond 26 ms the x^11 wall acts too late on a delayed x), and a
  # wall further in keeps it on (the term reaches 1 N at 0.29 m and the 5 N limit at 0.34 m;
  # with 85000 at 0.36 m and 0.41 m): delay 0.71 -> 0.86 alone, 0.67 -> 0.81 with the
  # estimator; means 0.824 -> 0.838 and 0.890 -> 0.914 (tuning seeds 1000+: 0.810 -> 0.824,
  # 0.895 -> 0.919); 300000 to 1000000 all give 0.900 to 0.914 with the estimator. The wall is
  # written on sat(x, -1, 1), flat beyond 1 m where the 0.5 m rail ends anyway: 700000 x^11
  # alone overflows float from |x| = 930 m, and the float controller would then FAULT on
  # absurd states where the double one does not (tests/test_controller_safety.py).
  # From rest at down: balance from 1.53 s, settled at 4.17 s, |f| <= 5 N, |x| <= 0.334 m
  # (with the thesis's K and a cost switch at 500: 1.43 s and 3.26 s; with kB 85000 3.21 s; with
  # the thesis's angle switch: 1.66 s and 3.41 s; see switch below).
  swingup:
    law: expression
    expression:
      f: -kE*(kT*E_target - (0.5*(I + m*l**2)*theta_dot**2 + m*g*l*cos(theta)))*sign(theta_dot*cos(theta))
         - kB*sat(x, -1, 1)**11 - kx*x - kv*x_dot
    gains: {kE: 5.0, kT: 1, kB: 700000, kx: 15.5, kv: 0.6}
    kick: 1
  # Switch: on the LQR cost-to-go dx' S dx (as the pendubot's), not the thesis's |theta| < 0.5.
  # The angle alone hands over a pole that is still fast or a cart already running towards the
  # rail, and the catch then leaves the 0.5 m rail under lag or delay; the cost measures the
  # whole state the catch must absorb.  500 from a scan of 88 (the linear rail guarantee
  # 0.45^2/(S^-1)_xx = 111: the swing rarely gets that deep) to 1200, each threshold with and
  # without the angle condition, on the reported and the tuning noise seeds: actuator lag
  # 0.52 -> 1.00, delay 0.29 -> 0.71, mass and length sweeps 0.62..0.86 -> 0.90..1.00
  # (controller alone).
  # (500 was for the thesis's K; 1064 = 500 times the new S[theta, theta] over the old one, the
  # same catch region in angle.)
  switch:
    balance_when: cost < 1064
  # The generated EKF: the actuator's noise, 0.69 N std per tick (the top of the robustness
  # sweep's input noise), in its covariance through Bd at upright (control.estimator.input_noise),
  # so that it follows a force kick at once; and its measurement noise tuned online by the
  # whiteness of the innovations (adapt), so that the same fast filter smooths outputs noisier
  # than the encoders' resolution instead of passing that noise into the velocities.  A fixed
  # filter must choose: told 0.05 N (as before), measurement noise 1.00 but input noise 0.38;
  # told more, the reverse (benchmarks/noise_screen.py).  With both, and the gain above: input
  # noise 0.38 -> 0.57, measurement noise 1.00, mean 0.905 -> 0.929 (tuning seeds: 0.910 ->
  # 0.929; seeds 2000+: 0.900 -> 0.924).
  estimator:
    input_noise: {f: 0.69}
    adapt: true
