"""Bad model files and bad arguments, through the real command line.

Each case starts from a small valid model written inline (a cart-pole, a single pendulum, a
spatial pendulum, or the cart-pole in the equations or the energies form) and changes one thing.
``modelgen derive`` must then exit with status 2 and one line ``error: FILE:LINE: KEY: what is
wrong`` on stderr, naming the key at fault and its line, with no traceback and nothing written.

Each ``python -m modelgen`` costs 2-3 s of CPU in imports alone (python-control and scipy.signal
are imported before the file is read), which for ~40 cases would blow the suite's time budget. So
a few cases run literally as ``[sys.executable, "-m", "modelgen", ...]`` and the rest run the same
command line in children forked from one pre-imported interpreter (``ZYGOTE``): own process, own
folder, own stdout/stderr and exit status. ``MODELGEN_TEST_SUBPROCESS=1`` runs every case
literally. One module fixture runs them all, before the first test looks at a result.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import textwrap
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from modelgen.cli import main
from modelgen.pipeline import build

TIMEOUT = 20
ERROR_LINE = re.compile(r"^error: (?P<file>.+):(?P<line>\d+): (?P<key>[^:]+): (?P<msg>.+)$")

CARTPOLE = textwrap.dedent("""\
    name: cp
    description: cart-pole, theta = 0 upright
    coordinates: [x, theta]
    inputs: [f]
    parameters:
      M: 0.463
      m: 0.236
      l: 0.165
      I: 0.0075
      b: 0.1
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
    equilibria:
      upright: {x: 0, theta: 0}
    control:
      sample_time: 0.01
      limits: {f: 5}
      balance:
        equilibrium: upright
        method: dlqr
        Q: [20, 0, 9, 0]
        R: 1
      swingup:
        law: expression
        expression: {f: -kE*(E_target - E)*sign(theta_dot*cos(theta)) - kB*x**11}
        gains: {kE: 1.0, kB: 1000}
      switch:
        balance_when: abs(wrap(theta)) < 0.5
    """)

PENDULUM = textwrap.dedent("""\
    name: pend
    coordinates: [theta]
    inputs: [u]
    parameters:
      m: 0.2
      l: 0.3
      b: 0.01
      g: 9.81
    gravity: [0, -g]
    bodies:
      bob:
        mass: m
        com: [l*sin(theta), -l*cos(theta)]
    forces:
      theta: u - b*theta_dot
    equilibria:
      down: {theta: 0}
      upright: {theta: pi}
    control:
      limits: {u: 1}
      balance:
        equilibrium: upright
        method: lqr
        Q: [10, 1]
        R: 1
    """)

CARTPOLE_EQUATIONS = textwrap.dedent("""\
    name: cpeq
    coordinates: [x, theta]
    inputs: [f]
    parameters: {M: 0.463, m: 0.236, l: 0.165, I: 0.0075, b: 0.1, g: 9.81}
    gravity: [0, -g]
    mass_matrix:
      - [M + m, m*l*cos(theta)]
      - [m*l*cos(theta), I + m*l**2]
    bias:
      - -m*l*sin(theta)*theta_dot**2
      - -m*g*l*sin(theta)
    forces:
      x: f - b*x_dot
    equilibria:
      upright: {x: 0, theta: 0}
    control:
      balance: {equilibrium: upright, method: lqr, Q: [20, 0, 9, 0], R: 1}
    """)

#: the cart-pole in the energies form, without ``gravity``: that form gives its potential itself
CARTPOLE_ENERGIES = textwrap.dedent("""\
    name: cpen
    coordinates: [x, theta]
    inputs: [f]
    parameters: {M: 0.463, m: 0.236, l: 0.165, I: 0.0075, b: 0.1, g: 9.81}
    kinetic: (M + m)*x_dot**2/2 + m*l*cos(theta)*x_dot*theta_dot + (I + m*l**2)*theta_dot**2/2
    potential: m*g*l*cos(theta)
    forces:
      x: f - b*x_dot
    equilibria:
      upright: {x: 0, theta: 0}
    control:
      balance: {equilibrium: upright, method: lqr, Q: [20, 0, 9, 0], R: 1}
    """)

#: a rod swinging about the world x axis, a spatial body; its moment about its own axis is 0
SPATIAL_PENDULUM = textwrap.dedent("""\
    name: spend
    coordinates: [theta]
    inputs: [u]
    parameters: {m: 0.2, l: 0.3, j: 0.0015, b: 0.01, g: 9.81}
    gravity: [0, 0, -g]
    bodies:
      rod:
        mass: m
        com: [0, l*sin(theta), -l*cos(theta)]
        rotation: [[x, theta]]
        inertia: [j, j, 0]
    forces:
      theta: u - b*theta_dot
    equilibria:
      down: {theta: 0}
      upright: {theta: pi}
    control:
      balance: {equilibrium: upright, method: lqr, Q: [10, 1], R: 1}
    """)

BASES = {
    "cartpole": CARTPOLE,
    "pendulum": PENDULUM,
    "cartpole_equations": CARTPOLE_EQUATIONS,
    "cartpole_energies": CARTPOLE_ENERGIES,
    "spatial_pendulum": SPATIAL_PENDULUM,
}

INJECTION = "__import__('os').system('touch PWNED')"
BILLION_LAUGHS = "".join(
    f"{a}: &{a} [{', '.join([f'*{p}'] * 9 if p else ['lol'] * 9)}]\n"
    for p, a in zip([None, *"abcdefgh"], "abcdefghi", strict=True)
)


@dataclass(frozen=True)
class Case:
    """``base`` with ``old`` replaced by ``new`` (``old`` must occur once); the error must name
    ``key`` on the first line containing ``marker`` (line 1 when None) and contain ``says``."""

    id: str
    base: str
    old: str
    new: str
    key: str
    marker: str | None
    says: str = ""
    bug: str = ""  # a product bug reported to the lead: the case is xfail(strict=True)

    def text(self) -> str:
        base = BASES[self.base]
        assert base.count(self.old) == 1, f"{self.id}: {self.old!r} is not in the base once"
        return base.replace(self.old, self.new)

    def line(self) -> int:
        if self.marker is None:
            return 1
        for i, line in enumerate(self.text().splitlines(), 1):
            if self.marker in line:
                return i
        raise AssertionError(f"{self.id}: marker {self.marker!r} not found")


FORCE = "  x: f - b*x_dot\n"
POLE_INERTIA_ROW = "  - [m*l*cos(theta), I + m*l**2]"
CASES = [
    Case(
        "yaml_syntax_error",
        "cartpole",
        "  m: 0.236\n",
        "  m: 0.236: 2\n",
        "yaml",
        "  m: 0.236: 2",
        "syntax error",
    ),
    Case(
        "unknown_top_level_key",
        "cartpole",
        "gravity:",
        "colour: red\ngravity:",
        "colour",
        "colour:",
        "unknown key",
    ),
    Case(
        "missing_coordinates",
        "cartpole",
        "coordinates: [x, theta]\n",
        "",
        "coordinates",
        None,
        "missing",
    ),
    Case(
        "undeclared_name",
        "cartpole",
        FORCE,
        "  x: f - c*x_dot\n",
        "forces.x",
        "  x: f",
        "undeclared name 'c'",
    ),
    Case(
        "c_keyword_as_name",
        "cartpole",
        "  b: 0.1\n",
        "  b: 0.1\n  int: 2\n",
        "parameters.int",
        "  int: 2",
        "reserved",
    ),
    Case(
        "c_keyword_as_coordinate",
        "pendulum",
        "coordinates: [theta]",
        "coordinates: [double]",
        "coordinates.0",
        "coordinates:",
        "reserved",
    ),
    Case(
        "parameter_named_like_coordinate",
        "cartpole",
        "  b: 0.1\n",
        "  b: 0.1\n  theta: 2\n",
        "parameters.theta",
        "  theta: 2",
        "already declared",
    ),
    Case(
        "parameter_not_a_number",
        "cartpole",
        "  m: 0.236\n",
        "  m: heavy\n",
        "parameters.m",
        "  m: heavy",
    ),
    Case(
        "parameter_nan",
        "cartpole",
        "  m: 0.236\n",
        "  m: .nan\n",
        "parameters.m",
        "  m: .nan",
        "finite",
    ),
    Case(
        "injection_in_body_com",
        "cartpole",
        "com: [x, 0]",
        f"com: [x + {INJECTION}, 0]",
        "bodies.cart.com.0",
        "PWNED",
    ),
    Case(
        "injection_in_forces",
        "cartpole",
        FORCE,
        f"  x: f - b*x_dot + {INJECTION}\n",
        "forces.x",
        "PWNED",
    ),
    Case(
        "injection_in_switch",
        "cartpole",
        "balance_when: abs(wrap(theta)) < 0.5",
        f"balance_when: {INJECTION} < 0.5",
        "control.switch.balance_when",
        "PWNED",
    ),
    Case(
        "attribute_access",
        "cartpole",
        FORCE,
        "  x: f - b*x_dot + theta.__class__\n",
        "forces.x",
        "  x: f",
        "attribute",
    ),
    Case(
        "power_tower",
        "cartpole",
        FORCE,
        "  x: f - b*x_dot + 2**2**2**2**2**2\n",
        "forces.x",
        "  x: f",
        "exponent",
    ),
    Case(
        "nested_parentheses",
        "cartpole",
        FORCE,
        "  x: " + "(" * 5000 + "f" + ")" * 5000 + "\n",
        "forces.x",
        "  x: (",
        "nested",
    ),
    Case(
        "yaml_alias_bomb",
        "cartpole",
        "gravity:",
        BILLION_LAUGHS + "gravity:",
        "yaml",
        "&a",
        "alias",
    ),
    Case(
        "duplicate_yaml_key",
        "cartpole",
        "  g: 9.81\n",
        "  g: 9.81\n  g: 10\n",
        "parameters.g",
        "  g: 10",
        "duplicate",
    ),
    Case(
        "singular_mass_matrix",
        "cartpole_equations",
        "  - [M + m, m*l*cos(theta)]",
        "  - [0, 0]",
        "mass_matrix",
        "mass_matrix:",
        "singular",
    ),
    Case(
        "not_an_equilibrium",
        "pendulum",
        "  upright: {theta: pi}",
        "  upright: {theta: 3}",
        "equilibria.upright",
        "  upright:",
        "not an equilibrium",
    ),
    Case(
        "wrong_Q_size",
        "cartpole",
        "    Q: [20, 0, 9, 0]",
        "    Q: [20, 0, 9]",
        "control.balance.Q",
        "    Q:",
        "4",
    ),
    Case(
        "not_stabilisable",
        "pendulum",
        "  theta: u - b*theta_dot",
        "  theta: -b*theta_dot",
        "control.balance",
        "  balance:",
        "stabilisable",
    ),
    Case("R_zero", "cartpole", "    R: 1", "    R: 0", "control.balance.R", "    R:"),
    Case("R_negative", "pendulum", "    R: 1", "    R: -2", "control.balance.R", "    R:"),
    Case(
        "sample_time_huge",
        "cartpole",
        "  sample_time: 0.01",
        "  sample_time: 1e300",
        "control.sample_time",
        "  sample_time:",
        "from 1e-06 to 60 s",
    ),
    Case(
        "sample_time_zero",
        "cartpole",
        "  sample_time: 0.01",
        "  sample_time: 0",
        "control.sample_time",
        "  sample_time:",
        "from 1e-06 to 60 s",
    ),
    Case(
        "dlqr_without_sample_time",
        "cartpole",
        "  sample_time: 0.01\n",
        "",
        "control.balance.method",
        "method: dlqr",
        "sample_time",
    ),
    Case(
        "unknown_balance_method",
        "cartpole",
        "method: dlqr",
        "method: lqg",
        "control.balance.method",
        "method: lqg",
        "lqg",
    ),
    Case(
        "limit_lo_above_hi",
        "cartpole",
        "limits: {f: 5}",
        "limits: {f: [5, -5]}",
        "control.limits.f",
        "limits:",
        "lo < hi",
    ),
    Case(
        "limit_lo_equals_hi",
        "pendulum",
        "limits: {u: 1}",
        "limits: {u: [1, 1]}",
        "control.limits.u",
        "limits:",
        "lo < hi",
    ),
    Case(
        "equilibrium_names_a_non_state",
        "cartpole",
        "upright: {x: 0, theta: 0}",
        "upright: {x: 0, phi: 0}",
        "equilibria.upright.phi",
        "upright:",
        "unknown key",
    ),
    Case(
        "file_of_2_MB",
        "pendulum",
        "name: pend\n",
        "name: pend\n#" + "x" * 2_000_000 + "\n",
        "file",
        None,
        "larger",
    ),
    Case(
        "name_not_a_c_identifier",
        "cartpole",
        "  b: 0.1\n",
        "  b: 0.1\n  2x: 1\n",
        "parameters.2x",
        "  2x: 1",
        "C identifier",
    ),
    Case(
        "string_in_gravity",
        "cartpole",
        "gravity: [0, -g]",
        "gravity: [0, downwards]",
        "gravity.1",
        "gravity:",
        "downwards",
    ),
    Case(
        "gravity_a_string",
        "pendulum",
        "gravity: [0, -g]",
        "gravity: down",
        "gravity",
        "gravity:",
        "list",
    ),
    Case(
        "inertia_without_angle",
        "cartpole",
        "    angle: -theta\n",
        "",
        "bodies.pole",
        "  pole:",
        "angle",
    ),
    # time is not one of the names the mechanics, forces and outputs may use (MODEL_FORMAT.md)
    Case(
        "time_in_forces",
        "cartpole",
        FORCE,
        "  x: f - b*x_dot + sin(t)\n",
        "forces.x",
        "  x: f",
    ),
    Case(
        "time_in_body_com",
        "cartpole",
        "com: [x, 0]",
        "com: [x + 0.1*t, 0]",
        "bodies.cart.com.0",
        "com: [x + 0.1*t",
    ),
    Case(
        "time_in_outputs",
        "cartpole",
        "state_order:",
        "outputs: [x, theta + t]\nstate_order:",
        "outputs.1",
        "outputs:",
    ),
    # LQR whose Q leaves the free cart position (a mode at 0, z = 1) unweighted: the Riccati
    # solution exists but the closed loop is not asymptotically stable
    Case(
        "dlqr_not_detectable",
        "cartpole",
        "Q: [20, 0, 9, 0]",
        "Q: [0, 0, 9, 0]",
        "control.balance.Q",
        "    Q:",
        "detectable",
    ),
    Case(
        "lqr_not_detectable",
        "cartpole",
        "method: dlqr\n    Q: [20, 0, 9, 0]",
        "method: lqr\n    Q: [0, 0, 9, 0]",
        "control.balance.Q",
        "    Q:",
        "stability boundary",
    ),
    # physical sanity: masses and inertias positive (a point mass omits its inertia), spatial
    # inertias positive semidefinite, M(q) positive definite at and near every equilibrium
    Case(
        "negative_mass",
        "cartpole",
        "  m: 0.236\n",
        "  m: -0.236\n",
        "bodies.pole.mass",
        "mass: m",
        "mass must be positive, got -0.236 (parameter m)",
    ),
    Case(
        "zero_mass",
        "pendulum",
        "  m: 0.2\n",
        "  m: 0\n",
        "bodies.bob.mass",
        "mass: m",
        "mass must be positive, got 0 (parameter m)",
    ),
    Case(
        "negative_mass_expression",
        "cartpole",
        "mass: M",
        "mass: m - M",
        "bodies.cart.mass",
        "mass: m - M",
        "mass must be positive, got -0.227 (from parameters M, m)",
    ),
    Case(
        "negative_planar_inertia",
        "cartpole",
        "  I: 0.0075\n",
        "  I: -0.0075\n",
        "bodies.pole.inertia",
        "inertia: I",
        "inertia must be positive, got -0.0075 (parameter I)",
    ),
    Case(
        "negative_principal_moment",
        "spatial_pendulum",
        "inertia: [j, j, 0]",
        "inertia: [j, -j, 0]",
        "bodies.rod.inertia.1",
        "inertia:",
        "principal moment of inertia must not be negative, got -0.0015 (from parameter j)",
    ),
    # symmetric, but its principal moments are 3j, 0 and -j
    Case(
        "spatial_inertia_indefinite",
        "spatial_pendulum",
        "inertia: [j, j, 0]",
        "inertia: [[j, 2*j, 0], [2*j, j, 0], [0, 0, 0]]",
        "bodies.rod.inertia",
        "inertia:",
        "must be positive semidefinite, its principal moments are 0.0045, 0, -0.0015",
    ),
    Case(
        "spatial_inertia_zero",
        "spatial_pendulum",
        "inertia: [j, j, 0]",
        "inertia: [0, 0, 0]",
        "bodies.rod.inertia",
        "inertia:",
        "a point mass omits 'inertia'",
    ),
    # the loader leaves a mass that depends on q to the analysis: M = m l^2 cos(theta) is
    # positive at 'down' and around it, negative at 'upright'
    Case(
        "mass_depending_on_q",
        "pendulum",
        "mass: m",
        "mass: m*cos(theta)",
        "bodies",
        "bodies:",
        "not positive definite at equilibrium 'upright' (smallest eigenvalue -0.018)",
    ),
    # the pole's term with the wrong sign: I - m l^2 > 0, but M's determinant is negative
    Case(
        "mass_matrix_indefinite",
        "cartpole_equations",
        POLE_INERTIA_ROW,
        "  - [m*l*cos(theta), I - m*l**2]",
        "mass_matrix",
        "mass_matrix:",
        "not positive definite at equilibrium 'upright' (smallest eigenvalue -0.00109",
    ),
    # positive definite at the equilibrium (only the states near it can tell), but the pole's
    # term vanishes at |theta| = 0.14 rad and M is indefinite from |theta| = 0.13 on either
    # side: over half of the +-0.3 rad the check draws its 8 states from (the fixed draw has
    # all 8 there), so the case does not hang on a lucky draw
    Case(
        "mass_matrix_indefinite_near_equilibrium",
        "cartpole_equations",
        POLE_INERTIA_ROW,
        "  - [m*l*cos(theta), (I + m*l**2)*(1 - 50*theta**2)]",
        "mass_matrix",
        "mass_matrix:",
        "not positive definite near equilibrium 'upright', at x=",
    ),
    Case(
        "kinetic_not_positive_definite",
        "cartpole_energies",
        "kinetic: (M + m)*x_dot**2/2",
        "kinetic: -(M + m)*x_dot**2/2",
        "kinetic",
        "kinetic:",
        "not positive definite at equilibrium 'upright'",
    ),
    # gravity is optional in the energies and equations forms only
    Case(
        "bodies_without_gravity",
        "pendulum",
        "gravity: [0, -g]\n",
        "",
        "gravity",
        None,
        "missing required key",
    ),
    # control.balance.robust: the set of plants a robust balance gain must stabilise
    *(
        Case(
            f"robust_{id_}",
            "cartpole",
            "    R: 1\n",
            f"    R: 1\n    robust:\n{body}",
            key,
            marker,
            says,
        )
        for id_, body, key, marker, says in [
            (
                "unknown_parameter",
                "      parameters: {mass: 0.1}\n",
                "control.balance.robust.parameters.mass",
                "parameters: {mass",
                "'mass' is not a parameter",
            ),
            (
                "negative_span",
                "      parameters: {m: -0.1}\n",
                "control.balance.robust.parameters.m",
                "parameters: {m",
                "above 0 and below 1, got -0.1",
            ),
            (
                "span_one",
                "      parameters: {m: 1}\n",
                "control.balance.robust.parameters.m",
                "parameters: {m",
                "above 0 and below 1, got 1",
            ),
            (
                "unknown_coordinate",
                "      friction: {y: 0.1}\n",
                "control.balance.robust.friction.y",
                "friction: {y",
                "'y' is not a coordinate",
            ),
            (
                "negative_friction",
                "      friction: {x: -0.1}\n",
                "control.balance.robust.friction.x",
                "friction: {x",
                "must be positive, got -0.1",
            ),
            (
                "delay_not_whole_ticks",
                "      delay: 0.015\n",
                "control.balance.robust.delay",
                "delay: 0.015",
                "whole number of sample times (0.01 s)",
            ),
            (
                "delay_too_long",
                "      delay: 0.65\n",
                "control.balance.robust.delay",
                "delay: 0.65",
                "at most 64 sample times",
            ),
            (
                "unknown_key",
                "      spans: {m: 0.1}\n",
                "control.balance.robust.spans",
                "spans:",
                "unknown key 'spans'",
            ),
            (
                "too_many_loops",
                "      parameters: {M: 0.1, m: 0.1, l: 0.1}\n      delay: 0.5\n",
                "control.balance.robust",
                "  robust:",
                "1377 closed loops",
            ),
        ]
    ),
    Case(
        "robust_empty",
        "cartpole",
        "    R: 1\n",
        "    R: 1\n    robust: {}\n",
        "control.balance.robust",
        "  robust:",
        "at least one of parameters, friction, delay",
    ),
    *(
        Case(
            f"travel_{i}",
            "cartpole",
            "state_order:",
            f"travel: {v}\nstate_order:",
            key,
            "travel:",
            says,
        )
        for i, (v, key, says) in enumerate(
            [
                ("[-0.5, 0.5]", "travel", "expected a mapping"),
                ("{y: 0.5}", "travel.y", "'y' is not a coordinate"),
                ("{x: [0.5, -0.5]}", "travel.x", "low end must be below its high end"),
                ("{x: [0.5]}", "travel.x", "expected 2 entries"),
                ("{x: 0}", "travel.x", "needs h > 0"),
                ("{x: [0.1, 0.5]}", "travel.x", "equilibrium 'upright' has x = 0, outside"),
                ("{x: [-0.5, lol]}", "travel.x.1", "lol"),
            ]
        )
    ),
    *(
        Case(
            f"robustness_{i}",
            "cartpole",
            "state_order:",
            f"robustness: {v}\nstate_order:",
            key,
            "robustness:",
            says,
        )
        for i, (v, key, says) in enumerate(
            [
                ("0.5", "robustness", "expected a mapping"),
                ("{noise: 0.5}", "robustness.noise", "unknown key 'noise'"),
                ("{friction: {y: 0.1}}", "robustness.friction.y", "unknown key 'y'"),
                ("{friction: 0.1}", "robustness.friction", "expected a mapping"),
                ("{friction: {x: -0.1}}", "robustness.friction.x", "must not be negative"),
                ("{velocity_noise: -1}", "robustness.velocity_noise", "must not be negative"),
                ("{lag: -0.01}", "robustness.lag", "must not be negative"),
                ("{delay: [0.04]}", "robustness.delay", "expected a number"),
            ]
        )
    ),
    *(
        Case(
            f"codegen_{i}",
            "cartpole",
            "state_order:",
            f"codegen: {v}\nstate_order:",
            key,
            "codegen:",
            says,
        )
        for i, (v, key, says) in enumerate(
            [
                ("runtime", "codegen", "expected a mapping"),
                ("{params: runtime}", "codegen.params", "unknown key 'params'"),
                ("{parameters: fast}", "codegen.parameters", "is not one of literal, runtime"),
            ]
        )
    ),
    *(
        Case(
            f"free_{i}",
            "cartpole",
            "  sample_time: 0.01\n",
            f"  sample_time: 0.01\n  free: {v}\n",
            key,
            "  free:",
            says,
        )
        for i, (v, key, says) in enumerate(
            [
                ("x", "control.free", "must be a list of coordinates"),
                ("[y]", "control.free.0", "'y' is not a coordinate"),
                ("[x, x]", "control.free.1", "listed twice"),
            ]
        )
    ),
    Case(
        "input_in_no_force",
        "cartpole",
        "  x: f - b*x_dot\n",
        "  x: -b*x_dot\n",
        "control.balance",
        "  balance:",
        "input f appears in no force (B is zero)",
    ),
    Case(
        "robust_without_sample_time",
        "pendulum",
        "    R: 1\n",
        "    R: 1\n    robust: {friction: {theta: 0.01}}\n",
        "control.balance.robust",
        "  robust:",
        "needs control.sample_time",
    ),
    # what the generated C cannot carry, refused before any derivation
    Case("name_guard_of_libc", "cartpole", "name: cp\n", "name: _math\n", "name", "name:",
         "underscore"),
    Case("name_prefix_of_m_pi", "cartpole", "name: cp\n", "name: m\n", "name", "name:", "M_PI"),
    Case("coordinates_one_macro", "cartpole", "coordinates: [x, theta]",
         "coordinates: [x, X]", "coordinates.1", "coordinates:", "CP_X_X"),
    # budgets: each refused within TIMEOUT, before the expensive work
    Case("potential_expansion_bomb", "cartpole_energies", "potential: m*g*l*cos(theta)",
         "potential: 1e-30*((theta + 1)**64 + 1)**64", "potential", "potential:",
         "would expand to more than"),
    Case("too_many_coordinates", "pendulum", "coordinates: [theta]",
         "coordinates: [theta, " + ", ".join(f"q{i}" for i in range(12)) + "]",
         "coordinates", "coordinates:", "at most"),
    # numbers double precision cannot carry through the analysis
    Case("subnormal_mass", "pendulum", "  m: 0.2\n", "  m: 1e-308\n", "bodies", "bodies:",
         "singular"),
    Case("tiny_mass", "pendulum", "  m: 0.2\n", "  m: 1e-300\n", "bodies", "bodies:",
         "double precision"),
    Case("huge_friction", "cartpole", "  b: 0.1\n", "  b: 1e300\n", "bodies", "bodies:",
         "double precision"),
    Case("huge_gravity", "cartpole", "  g: 9.81\n", "  g: 1e160\n", "bodies", "bodies:",
         "sampled at 0.01 s"),
]  # fmt: skip


NOT_A_FOLDER = "a file where --out wants a folder\n"

#: These cases always run as ``[sys.executable, "-m", "modelgen", ...]``; the others too when the
#: environment sets MODELGEN_TEST_SUBPROCESS=1 (slow: ~2-3 s of imports each).
LITERAL = {"missing_file", "injection_in_forces"}

#: A fresh interpreter that pays modelgen's imports and first-call costs once (it builds one
#: small valid model, then forks one child per job); the child runs ``python -m modelgen ARGS``
#: as the interpreter would (runpy on the package, exit status from SystemExit, uncaught
#: exceptions printed as a traceback), in its own folder, with its own stdout and stderr files.
#: Children fork from that parent, never from each other.
ZYGOTE = r"""
import json, os, runpy, signal, sys, time, traceback
import modelgen.cli, modelgen.pipeline, modelgen.codegen.report
spec = json.loads(sys.stdin.read())
modelgen.cli.make_parser()  # its lazy imports
modelgen.pipeline.build(spec["warmup"])  # sympy's and python-control's first-call costs
sys.stdout.flush(); sys.stderr.flush()

def child(job):
    os.chdir(job["cwd"])
    os.dup2(os.open(os.devnull, os.O_RDONLY), 0)
    for fd, name in ((1, "stdout"), (2, "stderr")):
        os.dup2(os.open(job[name], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644), fd)
    sys.argv = ["modelgen", *job["args"]]
    try:
        runpy.run_module("modelgen", run_name="__main__", alter_sys=True)
        code = 0
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else int(exc.code is not None)
        if not isinstance(exc.code, int) and exc.code is not None:
            print(exc.code, file=sys.stderr)
    except BaseException:
        traceback.print_exc()
        code = 1
    sys.stdout.flush(); sys.stderr.flush()
    os._exit(code)

pending, running, killed, out = list(spec["jobs"].items()), {}, set(), {}
while pending or running:
    while pending and len(running) < spec["workers"]:
        key, job = pending.pop(0)
        pid = os.fork()
        if pid == 0:
            child(job)
        running[pid] = (key, time.monotonic())
    pid, status = os.waitpid(-1, os.WNOHANG)
    if pid:
        key, _ = running.pop(pid)
        out[key] = "timeout" if pid in killed else os.waitstatus_to_exitcode(status)
        continue
    for p, (key, start) in running.items():
        if p not in killed and time.monotonic() - start > spec["timeout"]:
            os.kill(p, signal.SIGKILL)
            killed.add(p)
    time.sleep(0.005)
print(json.dumps(out))
"""


def _outcome(cwd: Path, rc, stdout: str, stderr: str, how: str) -> dict:
    out = cwd / "out"
    if out.is_file():
        written = [] if out.read_text() == NOT_A_FOLDER else ["out (the file was changed)"]
    else:
        written = sorted(str(q.relative_to(out)) for q in out.rglob("*")) if out.exists() else []
    return {
        "rc": rc,
        "stdout": stdout,
        "stderr": stderr,
        "written": written,
        "how": how,
        "pwned": any(cwd.rglob("PWNED")) or (Path.cwd() / "PWNED").exists(),
    }


def _run_literally(args: list[str], cwd: Path) -> dict:
    """``[sys.executable, "-m", "modelgen", *args, "--out", cwd/out]`` in ``cwd``."""
    try:
        p = subprocess.run(
            [sys.executable, "-m", "modelgen", *args, "--out", str(cwd / "out")],
            cwd=cwd,
            capture_output=True,
            text=True,
            timeout=TIMEOUT,
        )
        rc, stdout, stderr = p.returncode, p.stdout, p.stderr
    except subprocess.TimeoutExpired:
        rc, stdout, stderr = "timeout", "", ""
    return _outcome(cwd, rc, stdout, stderr, "subprocess")


def _run_forked(jobs: dict[str, tuple[list[str], Path]], workers: int) -> dict:
    """The same command lines, each in a child forked from one pre-imported interpreter."""
    if not jobs:
        return {}
    warmup = next(iter(jobs.values()))[1].parent / "warmup.yaml"
    warmup.write_text(PENDULUM)
    spec = {
        "warmup": str(warmup),
        "workers": workers,
        "timeout": TIMEOUT,
        "jobs": {
            k: {
                "args": [*args, "--out", str(cwd / "out")],
                "cwd": str(cwd),
                "stdout": str(cwd.parent / f"{cwd.name}.stdout"),
                "stderr": str(cwd.parent / f"{cwd.name}.stderr"),
            }
            for k, (args, cwd) in jobs.items()
        },
    }
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    p = subprocess.run(
        [sys.executable, "-c", ZYGOTE],
        input=json.dumps(spec),
        text=True,
        capture_output=True,
        env=env,
        timeout=TIMEOUT * (len(jobs) + 3),
    )
    assert p.returncode == 0, f"the forking runner failed: {p.stderr}"
    codes = json.loads(p.stdout.splitlines()[-1])
    return {
        k: _outcome(
            cwd,
            codes[k],
            Path(spec["jobs"][k]["stdout"]).read_text(),
            Path(spec["jobs"][k]["stderr"]).read_text(),
            "forked",
        )
        for k, (_, cwd) in jobs.items()
    }


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    """Every case (and the argument errors) run through the command line, concurrently."""
    jobs = {}
    for case in CASES:
        d = tmp_path_factory.mktemp(case.id)
        (d / "model.yaml").write_text(case.text())
        jobs[case.id] = (["derive", str(d / "model.yaml")], d)
    d = tmp_path_factory.mktemp("missing_file")
    jobs["missing_file"] = (["derive", str(d / "no_such_model.yaml")], d)
    d = tmp_path_factory.mktemp("bad_scalar")
    (d / "model.yaml").write_text(PENDULUM)
    jobs["bad_scalar"] = (["derive", str(d / "model.yaml"), "--scalar", "int"], d)
    d = tmp_path_factory.mktemp("no_command")
    jobs["no_command"] = (["frobnicate"], d)
    d = tmp_path_factory.mktemp("out_is_a_file")
    (d / "model.yaml").write_text(PENDULUM)
    (d / "out").write_text(NOT_A_FOLDER)
    jobs["out_is_a_file"] = (["derive", str(d / "model.yaml")], d)
    literal = set(jobs) if os.environ.get("MODELGEN_TEST_SUBPROCESS") == "1" else LITERAL
    workers = max(2, os.cpu_count() or 2)
    # the forking runner beside one literal run at a time: the machine has few cores to share
    with ThreadPoolExecutor(max_workers=2) as pool:
        forked = pool.submit(
            _run_forked, {k: v for k, v in jobs.items() if k not in literal}, workers
        )
        direct = {k: pool.submit(_run_literally, *jobs[k]) for k in literal}
        out = {k: f.result() for k, f in direct.items()}
        out.update(forked.result())
    return out


def check_one_line_error(r: dict) -> re.Match:
    assert r["rc"] != "timeout", f"no answer within {TIMEOUT} s"
    assert "Traceback" not in r["stderr"] + r["stdout"], r["stderr"]
    assert r["rc"] == 2, f"exit status {r['rc']}, stderr: {r['stderr']!r}"
    lines = r["stderr"].splitlines()
    assert len(lines) == 1, f"expected one line on stderr, got {lines!r}"
    m = ERROR_LINE.match(lines[0])
    assert m, f"not 'error: FILE:LINE: KEY: message': {lines[0]!r}"
    assert not r["written"], f"files written despite the error: {r['written']}"
    assert not r["pwned"], "the injected code ran"
    return m


@pytest.mark.parametrize("base", sorted(BASES))
def test_bases_are_valid(tmp_path, base):
    """The unmutated models derive (in process), so each error is due to its one change."""
    path = tmp_path / f"{base}.yaml"
    path.write_text(BASES[base])
    b = build(path)
    assert b.design is not None
    assert main(["derive", str(path), "--out", str(tmp_path / "out")]) == 0


@pytest.mark.parametrize("base", ["cartpole_equations", "cartpole_energies"])
def test_gravity_optional_outside_bodies(tmp_path, base):
    """The energies and equations forms give the potential themselves: without ``gravity`` they
    load, analyse the same as with it, and derive their files."""
    without = BASES[base].replace("gravity: [0, -g]\n", "")
    assert "gravity" not in without
    texts = {
        "without": without,
        "with": without.replace("inputs: [f]\n", "inputs: [f]\ngravity: [0, -g]\n"),
    }
    paths = {label: tmp_path / f"{label}.yaml" for label in texts}
    for label, text in texts.items():
        paths[label].write_text(text)
    b, ref = build(paths["without"]), build(paths["with"])
    assert b.spec.gravity == () and len(ref.spec.gravity) == 2
    lin, want = b.analysis.linearization, ref.analysis.linearization
    np.testing.assert_array_equal(lin.A, want.A)
    np.testing.assert_array_equal(lin.B, want.B)
    np.testing.assert_array_equal(b.design.balance.K, ref.design.balance.K)
    assert main(["derive", str(paths["without"]), "--out", str(tmp_path / "out")]) == 0
    written = {p.name for p in (tmp_path / "out" / b.spec.name).iterdir()}
    assert {"analysis.json", "report.md"} <= written
    assert any(n.endswith(".c") for n in written), written


def test_enough_cases():
    assert len([c for c in CASES if not c.bug]) >= 20
    assert len({c.id for c in CASES}) == len(CASES)


@pytest.mark.parametrize(
    "case",
    [
        pytest.param(c, marks=pytest.mark.xfail(strict=True, reason=c.bug)) if c.bug else c
        for c in CASES
    ],
    ids=lambda c: c.id,
)
def test_bad_model(results, case):
    r = results[case.id]
    m = check_one_line_error(r)
    assert m["key"] == case.key, f"names key {m['key']!r}, not {case.key!r}: {m[0]}"
    assert int(m["line"]) == case.line(), f"names line {m['line']}, not {case.line()}: {m[0]}"
    assert m["file"].endswith("model.yaml"), m[0]
    assert case.says.lower() in m["msg"].lower(), f"message lacks {case.says!r}: {m[0]}"


def test_missing_file(results):
    m = check_one_line_error(results["missing_file"])
    assert m["file"].endswith("no_such_model.yaml") and m["key"] == "file"


def test_bad_scalar_argument(results):
    m = check_one_line_error(results["bad_scalar"])
    assert "--scalar" in m["msg"] and "int" in m["msg"]


def test_unknown_command(results):
    m = check_one_line_error(results["no_command"])
    assert "frobnicate" in m["msg"]


def test_out_is_a_file(results):
    check_one_line_error(results["out_is_a_file"])


# --------------------------------------------------------------------------- in process


@pytest.mark.parametrize("method", ["acker", "dlqr"])
def test_unpaired_complex_poles(tmp_path, method):
    """Poles [0.9+0.1j, 0.9, 0.8, 0.7] are refused at control.balance.poles, or placed."""
    from modelgen.errors import ModelError

    text = CARTPOLE.replace("method: dlqr", f"method: {method}").replace(
        "    R: 1\n", "    R: 1\n    poles: [[0.9, 0.1], 0.9, 0.8, 0.7]\n"
    )
    path = tmp_path / "model.yaml"
    path.write_text(text)
    try:
        d = build(path).design
    except ModelError as exc:
        assert exc.key.startswith("control.balance.poles")
        return
    gain = d.balance if method == "acker" else d.pole_placement
    got = np.sort_complex(gain.closed_loop_eigenvalues)
    np.testing.assert_allclose(got, np.sort_complex([0.9 + 0.1j, 0.9, 0.8, 0.7]), atol=1e-6)


@pytest.mark.parametrize("name", ["lambda", "None", "True"])
def test_python_keyword_names(tmp_path, name):
    """A C identifier that is no C keyword is a valid name, usable in expressions."""
    text = PENDULUM.replace("  b: 0.01", f"  {name}: 0.01").replace(
        "u - b*theta_dot", f"u - {name}*theta_dot"
    )
    path = tmp_path / "model.yaml"
    path.write_text(text)
    lin = build(path).analysis.linearizations["down"]
    assert lin.A[1, 1] == pytest.approx(-0.01 / (0.2 * 0.3**2))
