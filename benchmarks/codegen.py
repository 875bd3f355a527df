"""modelgen's generated state derivative beside CasADi's, for the seed models.

Run: python3 benchmarks/codegen.py   (writes benchmarks/results/codegen.md and codegen.json)

For each seed model the same function x_dot = f(x, u) is generated twice:

* modelgen: ``<name>_dynamics`` of ``modelgen.codegen.render.generate`` (double);
* CasADi, the way a CasADi user writes it: the Lagrangian L = T - V typed in SX from the same
  bodies and parameter values (the equations form of pendubot_report: its M and h typed in),
  ``M = hessian(T, qd)``, ``h = jacobian(dL/dqd, q) qd - dL/dq - Q(x)`` by CasADi's AD,
  ``qdd = solve(M, B u - h)``, ``Function(...).generate`` to C; once with default options and
  once with ``cse=True``. The Furuta's is spatial (body angular velocities from R^T R_dot) and
  carries the motor current state.

Both are compiled with ``gcc -O2`` into one driver, checked against each other and against
``NumericModel.dynamics`` (relative 1e-10), and measured: operation counts (modelgen: the
CBlock ops of ``lower_model(...).forward`` plus the LDL^T solve, which runs as loops; CasADi:
``Function.n_instructions()``, its arithmetic instructions, and the same token counter as
modelgen's run over its C body), instructions per call under ``valgrind --tool=callgrind
--toggle-collect=<function>`` (N calls on varied states, divided by N) and the median wall
time per call (clock_gettime loop). Also measured: modelgen's ``<name>_jacobian`` (beside a
CasADi ``jacobian`` of the same x_dot) and ``<name>_controller_step``.

Target: modelgen <= 0.7 x CasADi's instructions per call, every seed model, double.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import re
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from modelgen.codegen.lower import lower_model  # noqa: E402
from modelgen.codegen.printing import count_ops  # noqa: E402
from modelgen.codegen.render import generate  # noqa: E402
from modelgen.control.laws import periodic_coordinates  # noqa: E402
from modelgen.pipeline import Built, build  # noqa: E402

SEEDS = ("pendubot", "pendubot_report", "cartpole", "furuta")
RESULTS = ROOT / "benchmarks" / "results"
TARGET = 0.7
N_STATES = 256     # distinct states the driver cycles through
N_CALLS = 2000     # calls per callgrind run
TIME_CALLS = 2000  # calls per timing repetition
TIME_REPS = 51     # repetitions; the median is reported
CFLAGS = ["-O2", "-std=c99"]


# -- the CasADi models, as a CasADi user writes them -----------------------------------------
def rot(axis: str, a):
    c, s = ca.cos(a), ca.sin(a)
    return {"x": ca.vertcat(ca.horzcat(1, 0, 0), ca.horzcat(0, c, -s), ca.horzcat(0, s, c)),
            "z": ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))}[axis]


def time_derivative(expr, q, qd):
    """d/dt expr(q) = d expr/dq qd, by forward AD."""
    return ca.jtimes(expr, q, qd)


def angular_velocity_body(R, q, qd):
    """omega in body axes: the vee of R^T R_dot."""
    Rdot = ca.reshape(time_derivative(ca.vec(R), q, qd), 3, 3)
    W = R.T @ Rdot
    return ca.vertcat(W[2, 1], W[0, 2], W[1, 0])


def euler_lagrange(T, V, q, qd, Q):
    """M and h of M qdd + h = Q with CasADi's AD: h = d(dL/dqd)/dq qd - dL/dq."""
    L = T - V
    M, _ = ca.hessian(T, qd)
    dLdqd = ca.gradient(L, qd)
    h = ca.jacobian(dLdqd, q) @ qd - ca.gradient(L, q)
    return M, h - Q


@dataclass
class CasadiModel:
    states: list[str]     # state names in the model's state order
    x: ca.SX
    u: ca.SX
    xdot: ca.SX


def casadi_pendubot(p: dict) -> CasadiModel:
    th1, th2, th1d, th2d, tau = (ca.SX.sym(n) for n in ("th1", "th2", "th1d", "th2d", "tau"))
    q, qd = ca.vertcat(th1, th2), ca.vertcat(th1d, th2d)
    p1 = ca.vertcat(p["l1"] * ca.cos(th1), p["l1"] * ca.sin(th1))
    p2 = ca.vertcat(p["L1"] * ca.cos(th1) + p["l2"] * ca.cos(th1 + th2),
                    p["L1"] * ca.sin(th1) + p["l2"] * ca.sin(th1 + th2))
    v1, v2 = time_derivative(p1, q, qd), time_derivative(p2, q, qd)
    T = (0.5 * p["m1"] * ca.dot(v1, v1) + 0.5 * p["I1"] * th1d ** 2
         + 0.5 * p["m2"] * ca.dot(v2, v2) + 0.5 * p["I2"] * (th1d + th2d) ** 2)
    V = p["g"] * (p["m1"] * p1[1] + p["m2"] * p2[1])
    Q = ca.vertcat(tau, 0)
    M, h = euler_lagrange(T, V, q, qd, Q)
    qdd = ca.solve(M, -h)
    return CasadiModel(["theta1", "theta2", "theta1_dot", "theta2_dot"],
                       ca.vertcat(q, qd), tau, ca.vertcat(qd, qdd))


def casadi_pendubot_report(p: dict) -> CasadiModel:
    """The equations form: the report's M and h typed in, as the model file gives them."""
    th1, th2, th1d, th2d, tau = (ca.SX.sym(n) for n in ("th1", "th2", "th1d", "th2d", "tau"))
    m1, m2, mp, L1, L2, l1, l2, I1, I2, g = (p[k] for k in
                                             ("m1", "m2", "mp", "L1", "L2", "l1", "l2", "I1",
                                              "I2", "g"))
    m11 = (I1 + I2 + m1 * l1 ** 2 + (m2 + mp) * L1 ** 2 + m2 * (l2 ** 2 + L2 ** 2)
           + 2 * L1 * (m2 * l2 + mp * L2) * ca.cos(th2))
    m12 = I2 + m2 * l2 ** 2 + mp * L2 ** 2 + L1 * (m2 * l2 + mp * L2) * ca.cos(th2)
    m22 = I2 + m2 * l2 ** 2 + mp * L2 ** 2
    M = ca.vertcat(ca.horzcat(m11, m12), ca.horzcat(m12, m22))
    h = ca.vertcat(
        -L1 * (m2 * l2 + mp * L2) * ca.sin(th2) * (2 * th1d * th2d + th2d ** 2)
        + (m1 * l1 + (m2 + mp) * L1) * g * ca.cos(th1) + (m2 * l2 + mp * L1) * g
        * ca.cos(th1 + th2),
        L1 * (m2 * l2 + mp * L2) * ca.sin(th2) * th1d ** 2 + (m2 * l2 + mp * L1) * g
        * ca.cos(th1 + th2))
    qdd = ca.solve(M, ca.vertcat(tau, 0) - h)
    return CasadiModel(["theta1", "theta2", "theta1_dot", "theta2_dot"],
                       ca.vertcat(th1, th2, th1d, th2d), tau, ca.vertcat(th1d, th2d, qdd))


def casadi_cartpole(p: dict) -> CasadiModel:
    x, th, xd, thd, f = (ca.SX.sym(n) for n in ("x", "th", "xd", "thd", "f"))
    q, qd = ca.vertcat(x, th), ca.vertcat(xd, thd)
    pc = ca.vertcat(x, 0)
    pp = ca.vertcat(x + p["l"] * ca.sin(th), p["l"] * ca.cos(th))
    vc, vp = time_derivative(pc, q, qd), time_derivative(pp, q, qd)
    T = (0.5 * p["M"] * ca.dot(vc, vc) + 0.5 * p["m"] * ca.dot(vp, vp)
         + 0.5 * p["I"] * thd ** 2)
    V = p["g"] * p["m"] * pp[1]
    Q = ca.vertcat(f - p["b"] * xd, 0)
    M, h = euler_lagrange(T, V, q, qd, Q)
    qdd = ca.solve(M, -h)
    return CasadiModel(["x", "x_dot", "theta", "theta_dot"], ca.vertcat(x, xd, th, thd), f,
                       ca.vertcat(xd, qdd[0], thd, qdd[1]))


def casadi_furuta(p: dict) -> CasadiModel:
    """Spatial: arm Rz(theta1), pendulum Rz(theta1) Rx(theta2), gravity -z; motor current."""
    th1, th2, th1d, th2d, i, V = (ca.SX.sym(n) for n in ("th1", "th2", "th1d", "th2d", "i",
                                                         "V"))
    q, qd = ca.vertcat(th1, th2), ca.vertcat(th1d, th2d)
    R1 = rot("z", th1)
    R2 = R1 @ rot("x", th2)
    c1 = R1 @ ca.vertcat(p["l1"], 0, 0)
    c2 = R1 @ ca.vertcat(p["L1"], 0, 0) + R2 @ ca.vertcat(0, 0, -p["l2"])
    J1 = ca.diag(ca.vertcat(0, p["j1"], p["j1"]))
    J2 = ca.diag(ca.vertcat(p["j2"], p["j2"], 0))
    v1, v2 = time_derivative(c1, q, qd), time_derivative(c2, q, qd)
    w1, w2 = angular_velocity_body(R1, q, qd), angular_velocity_body(R2, q, qd)
    T = (0.5 * p["m1"] * ca.dot(v1, v1) + 0.5 * ca.dot(w1, J1 @ w1)
         + 0.5 * p["m2"] * ca.dot(v2, v2) + 0.5 * ca.dot(w2, J2 @ w2))
    Vpot = p["g"] * (p["m1"] * c1[2] + p["m2"] * c2[2])
    Q = ca.vertcat(p["Km"] * i - p["b1"] * th1d, -p["b2"] * th2d)
    M, h = euler_lagrange(T, Vpot, q, qd, Q)
    qdd = ca.solve(M, -h)
    di = (V - p["Rm"] * i - p["Km"] * th1d) / p["Lm"]
    return CasadiModel(["theta1", "theta2", "theta1_dot", "theta2_dot", "i"],
                       ca.vertcat(q, qd, i), V, ca.vertcat(qd, qdd, di))


CASADI = {"pendubot": casadi_pendubot, "pendubot_report": casadi_pendubot_report,
          "cartpole": casadi_cartpole, "furuta": casadi_furuta}


# -- counting --------------------------------------------------------------------------------
def ldl_ops(n: int) -> int:
    """Arithmetic of modelgen's LDL^T factor + one solve for an n x n M (run as loops)."""
    factor = sum(3 * j + (n - 1 - j) * (3 * j + 1) for j in range(n))
    solve = n * (n - 1) + n + n * (n - 1)  # forward (mul, sub), diagonal (div), backward
    return factor + solve


_CA_NON_ARITH = {ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST, ca.OP_PARAMETER}


def casadi_arith(f: ca.Function) -> int:
    return sum(f.instruction_id(k) not in _CA_NON_ARITH for k in range(f.n_instructions()))


def casadi_c_ops(c_text: str, fname: str) -> int:
    """modelgen's token counter over the right-hand sides of the CasADi function body."""
    body = c_text.split(f"/* {fname}:", 1)[1].split("\n}\n", 1)[0]
    rhs = [m.group(1) for m in re.finditer(r"^\s*a\d+=(.*);\s*$", body, re.M)]
    return count_ops(rhs).total


# -- the driver ------------------------------------------------------------------------------
DRIVER = r"""
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include "@P@.h"
#include "ca_@P@.h"
#include "states.h"

static volatile double sink;
static @P@_controller ctl;
#define WORK 4096
static const casadi_real *ca_arg[64];
static casadi_real *ca_res[64];
static casadi_int ca_iw[WORK];
static casadi_real ca_w[WORK];
static double out[@NX@ * @NX@ + @NX@ * @NU@ + 8];

static const char *const NAMES[] = {"mg_dynamics", "mg_jacobian", "mg_controller_step",
                                     "ca_dynamics", "ca_dynamics_cse", "ca_jacobian"};

static int which_of(const char *what)
{
    int w;
    for (w = 0; w < 6; ++w) {
        if (strcmp(what, NAMES[w]) == 0) return w;
    }
    return -1;
}

static void call(int which, int k)
{
    const double *x = XS[k % NS], *u = US[k % NS];
    ca_arg[0] = x;
    ca_arg[1] = u;
    ca_res[0] = out;
    ca_res[1] = out + @NX@ * @NX@;
    switch (which) {
    case 0: @P@_dynamics(x, u, out); break;
    case 1: @P@_jacobian(x, u, out, out + @NX@ * @NX@); break;
    case 2: out[0] = (double)@P@_controller_step(&ctl, x, 0.0, out + 1); break;
    case 3: @P@_ca_dynamics(ca_arg, ca_res, ca_iw, ca_w, 0); break;
    case 4: @P@_ca_dynamics_cse(ca_arg, ca_res, ca_iw, ca_w, 0); break;
    default: @P@_ca_jacobian(ca_arg, ca_res, ca_iw, ca_w, 0); break;
    }
    sink += out[0];
}

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int cmp(const void *a, const void *b)
{
    double d = *(const double *)a - *(const double *)b;
    return (d > 0) - (d < 0);
}

int main(int argc, char **argv)
{
    int which = which_of(argc > 1 ? argv[1] : "mg_dynamics");
    const char *mode = argc > 2 ? argv[2] : "run";
    long n = argc > 3 ? atol(argv[3]) : 1000, reps = argc > 4 ? atol(argv[4]) : 1;
    long i, r;
    int j, m = which == 1 || which == 5 ? @NX@ * @NX@ + @NX@ * @NU@ : @NX@;
    @P@_controller_init(&ctl);
    if (which < 0 || @SZ_W@ > WORK || @SZ_IW@ > WORK) return 2;
    if (strcmp(mode, "check") == 0) {          /* print every output, one state a line */
        for (i = 0; i < NS; ++i) {
            call(which, (int)i);
            for (j = 0; j < m; ++j) printf("%.17g ", out[j]);
            printf("\n");
        }
    } else if (strcmp(mode, "time") == 0) {    /* median ns per call over reps */
        double *t = malloc(sizeof(double) * (size_t)reps);
        for (i = 0; i < n; ++i) call(which, (int)i);
        for (r = 0; r < reps; ++r) {
            double t0 = now();
            for (i = 0; i < n; ++i) call(which, (int)i);
            t[r] = (now() - t0) / (double)n * 1e9;
        }
        qsort(t, (size_t)reps, sizeof(double), cmp);
        printf("%.3f\n", t[reps / 2]);
        free(t);
    } else {                                   /* n calls, for callgrind */
        for (i = 0; i < n; ++i) call(which, (int)i);
    }
    return 0;
}
"""


def states_header(built: Built, rng) -> tuple[str, np.ndarray, np.ndarray]:
    """N_STATES varied states and inputs (angles +-pi, rates +-5, cart +-1, currents +-2)."""
    dm = built.derived
    per = periodic_coordinates(dm)
    half = [(math.pi if s in per else 1.0) if s in dm.q else 5.0 if s in dm.qd else 2.0
            for s in dm.states]
    xs = rng.uniform(-np.array(half), np.array(half), size=(N_STATES, dm.nx))
    lim = [built.spec.control.limits.get(n, (-1.0, 1.0))[1] for n in built.spec.inputs]
    us = rng.uniform(-np.array(lim), np.array(lim), size=(N_STATES, dm.nu))

    def table(name, a):
        rows = ",\n".join("  {" + ", ".join(repr(float(v)) for v in row) + "}" for row in a)
        return f"static const double {name}[NS][{a.shape[1]}] = {{\n{rows}\n}};\n"
    text = f"#define NS {N_STATES}\n" + table("XS", xs) + table("US", us)
    return text, xs, us


def run(cmd, cwd=None) -> str:
    proc = subprocess.run([str(c) for c in cmd], cwd=cwd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(map(str, cmd))} failed:\n{proc.stdout}{proc.stderr}")
    return proc.stdout


def callgrind_ir(exe: Path, func: str, what: str, work: Path) -> tuple[float, float]:
    """Instructions executed inside ``func`` per call: (all, in the program's own code), i.e.
    inclusive of libm (sin, cos) and without it."""
    out = work / f"callgrind.{what}.out"
    run(["valgrind", "--tool=callgrind", f"--toggle-collect={func}",
         f"--callgrind-out-file={out}", exe, what, "run", N_CALLS], cwd=work)
    text = out.read_text()
    m = re.search(r"^summary:\s*(\d+)", text, re.M) or re.search(r"^totals:\s*(\d+)", text, re.M)
    if m is None:
        raise RuntimeError(f"no summary in {out}")
    own = 0
    if shutil.which("callgrind_annotate"):
        table = run(["callgrind_annotate", "--inclusive=no", "--threshold=100", out])
        for line in table.splitlines():
            hit = re.match(r"^\s*([\d,]+)\s+\([\s\d.]+%\)\s+(.*)$", line)
            if hit and f"[{exe}]" in hit.group(2):
                own += int(hit.group(1).replace(",", ""))
    return int(m.group(1)) / N_CALLS, own / N_CALLS


def bench_model(name: str, work: Path) -> dict:
    built = build(ROOT / "models" / f"{name}.yaml")
    dm = built.derived
    d = work / name
    d.mkdir(parents=True)
    for fname, text in generate(built, "double").items():
        (d / fname).write_text(text)

    # CasADi
    cm = CASADI[name](dict(built.spec.parameters))
    assert cm.states == [str(s) for s in dm.states], (cm.states, dm.states)
    # outputs dense; the Jacobian transposed, so that CasADi's column-major storage is the
    # row-major A (NX x NX) and B (NX x NU) of modelgen's
    f_def = ca.Function(f"{name}_ca_dynamics", [cm.x, cm.u], [ca.densify(cm.xdot)])
    f_cse = ca.Function(f"{name}_ca_dynamics_cse", [cm.x, cm.u], [ca.densify(cm.xdot)],
                        {"cse": True})
    J = ca.Function(f"{name}_ca_jacobian", [cm.x, cm.u],
                    [ca.densify(ca.jacobian(cm.xdot, cm.x).T),
                     ca.densify(ca.jacobian(cm.xdot, cm.u).T)])
    cg = ca.CodeGenerator(f"ca_{name}.c", {"with_header": True})
    for f in (f_def, f_cse, J):
        cg.add(f)
    cg.generate(str(d) + "/")
    ca_text = (d / f"ca_{name}.c").read_text()
    sz_w = max(int(re.search(rf"#define {f.name()}_SZ_W (\d+)",
                             (d / f"ca_{name}.h").read_text()).group(1)) for f in (f_def, f_cse, J))
    sz_iw = max(int(re.search(rf"#define {f.name()}_SZ_IW (\d+)",
                              (d / f"ca_{name}.h").read_text()).group(1))
                for f in (f_def, f_cse, J))

    rng = np.random.default_rng(20240)
    text, xs, us = states_header(built, rng)
    (d / "states.h").write_text(text)
    driver = (DRIVER.replace("@P@", name).replace("@NX@", str(dm.nx))
              .replace("@NU@", str(dm.nu)).replace("@SZ_W@", str(sz_w))
              .replace("@SZ_IW@", str(sz_iw)))
    (d / "driver.c").write_text(driver)
    objs = []
    for src in sorted(d.glob("*.c")):
        obj = src.with_suffix(".o")
        std = [] if src.name.startswith("ca_") else ["-std=c99"]
        run(["gcc", "-O2", *std, "-D_POSIX_C_SOURCE=199309L", "-I", d, "-c", src, "-o", obj])
        objs.append(obj)
    exe = d / "driver"
    run(["gcc", "-O2", *objs, "-o", exe, "-lm"])

    # the same function? (C against C against the Python reference)
    def outputs(what):
        return np.array([[float(v) for v in line.split()]
                         for line in run([exe, what, "check"]).splitlines()])
    ref = np.array([built.numeric.dynamics(x, u) for x, u in zip(xs, us, strict=True)])
    ref_J = np.array([np.concatenate([a.reshape(-1), b.reshape(-1)])
                      for a, b in (built.numeric.jacobian(x, u)
                                   for x, u in zip(xs, us, strict=True))])
    agree = {}
    for what, want in (("mg_dynamics", ref), ("ca_dynamics", ref), ("ca_dynamics_cse", ref),
                       ("mg_jacobian", ref_J), ("ca_jacobian", ref_J)):
        got = outputs(what)
        agree[what] = float(np.max(np.abs(got - want) / (1 + np.abs(want))))
        if agree[what] > 1e-10:
            raise RuntimeError(f"{name}: {what} disagrees with NumericModel: {agree[what]:.3e}")

    funcs = {"mg_dynamics": f"{name}_dynamics", "ca_dynamics": f"{name}_ca_dynamics",
             "ca_dynamics_cse": f"{name}_ca_dynamics_cse", "mg_jacobian": f"{name}_jacobian",
             "ca_jacobian": f"{name}_ca_jacobian",
             "mg_controller_step": f"{name}_controller_step"}
    measured = {what: callgrind_ir(exe, fn, what, d) for what, fn in funcs.items()}
    ir = {what: v[0] for what, v in measured.items()}
    ir_own = {what: v[1] for what, v in measured.items()}
    ns = {what: float(run([exe, what, "time", TIME_CALLS, TIME_REPS]))
          for what in ("mg_dynamics", "ca_dynamics", "ca_dynamics_cse", "mg_jacobian",
                       "ca_jacobian")}

    fwd = lower_model(built, "double").forward.ops
    return {
        "model": name, "nx": dm.nx, "nq": dm.nq,
        "modelgen_ops": {"block": fwd.total, "add": fwd.add, "mul": fwd.mul, "div": fwd.div,
                         "call": fwd.call, "ldl": ldl_ops(dm.nq),
                         "total": fwd.total + ldl_ops(dm.nq)},
        "casadi_ops": {
            "n_instructions": f_def.n_instructions(), "arith": casadi_arith(f_def),
            "c_ops": casadi_c_ops(ca_text, f_def.name()),
            "cse_n_instructions": f_cse.n_instructions(), "cse_arith": casadi_arith(f_cse),
            "cse_c_ops": casadi_c_ops(ca_text, f_cse.name()),
        },
        "instructions_per_call": ir,
        "instructions_per_call_own_code": ir_own,
        "ns_per_call": ns,
        "max_rel_error_vs_numeric": agree,
        "ratio_ir": ir["mg_dynamics"] / ir["ca_dynamics"],
        "ratio_ir_cse": ir["mg_dynamics"] / ir["ca_dynamics_cse"],
        "ratio_ir_own": ir_own["mg_dynamics"] / max(ir_own["ca_dynamics"], 1.0),
    }


def markdown(rows: list[dict], meta: dict) -> str:
    out = [
        "# Generated state derivative: modelgen beside CasADi",
        "",
        f"`python3 benchmarks/codegen.py`; gcc -O2, double; {meta['machine']}; CasADi "
        f"{meta['casadi']}; {meta['gcc']}. CasADi: SX Lagrangian from the same bodies and "
        "parameters (pendubot_report: its M and h typed in), M and h by AD (`hessian`, "
        "`jacobian`), `solve`, `Function.generate`; 'cse' = the Function option `cse=True`. "
        "Every C function was checked against `NumericModel` (relative 1e-10) on the "
        "benchmark's states before measuring.",
        "",
        "## Operation counts of x_dot = f(x, u)",
        "",
        "| model | nx | modelgen ops (block + LDL) | CasADi n_instructions | CasADi arithmetic "
        "| CasADi C ops | CasADi cse n_instructions | cse arithmetic | cse C ops |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        mo, co = r["modelgen_ops"], r["casadi_ops"]
        out.append(
            f"| {r['model']} | {r['nx']} | {mo['total']} ({mo['block']} + {mo['ldl']}) "
            f"| {co['n_instructions']} | {co['arith']} | {co['c_ops']} "
            f"| {co['cse_n_instructions']} | {co['cse_arith']} | {co['cse_c_ops']} |")
    out += [
        "",
        "modelgen ops: binary +/-, *, / and calls in the printed forward block (M, B u - h, "
        "z_dot: `lower_model(...).forward.ops`) plus the LDL^T factor and solve of M, which "
        "run as loops. CasADi: `n_instructions()` (with its input, output and constant "
        "instructions), its arithmetic instructions alone, and modelgen's token counter over "
        "the right-hand sides of its C body.",
        "",
        "## Instructions per call of x_dot = f(x, u)",
        "",
        f"`valgrind --tool=callgrind --toggle-collect=<function>`, {N_CALLS} calls cycling "
        f"through {N_STATES} varied states, divided by the calls. 'all' includes libm "
        "(sin, cos: gcc merges each pair into one `sincos` call, ~120 instructions); 'own' "
        "is the generated code alone.",
        "",
        "| model | modelgen all | CasADi all | CasADi cse all | modelgen / CasADi "
        f"| modelgen / CasADi cse | target <= {TARGET} | modelgen own | CasADi own "
        "| own: modelgen / CasADi |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        ir, own = r["instructions_per_call"], r["instructions_per_call_own_code"]
        ok = "met" if r["ratio_ir"] <= TARGET else "**not met**"
        out.append(
            f"| {r['model']} | {ir['mg_dynamics']:.0f} | {ir['ca_dynamics']:.0f} "
            f"| {ir['ca_dynamics_cse']:.0f} | {r['ratio_ir']:.2f} | {r['ratio_ir_cse']:.2f} "
            f"| {ok} | {own['mg_dynamics']:.0f} | {own['ca_dynamics']:.0f} "
            f"| {r['ratio_ir_own']:.2f} |")
    out += [
        "",
        "## Wall time per call",
        "",
        f"Median over {TIME_REPS} loops of {TIME_CALLS} calls (clock_gettime); noisy on a "
        "shared machine, the instruction counts are the stable figure.",
        "",
        "| model | modelgen dynamics [ns] | CasADi [ns] | CasADi cse [ns] "
        "| modelgen jacobian [ns] | CasADi jacobian [ns] |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        ns = r["ns_per_call"]
        out.append(
            f"| {r['model']} | {ns['mg_dynamics']:.0f} | {ns['ca_dynamics']:.0f} "
            f"| {ns['ca_dynamics_cse']:.0f} | {ns['mg_jacobian']:.0f} "
            f"| {ns['ca_jacobian']:.0f} |")
    out += [
        "",
        "## Jacobian and controller step (instructions per call, all)",
        "",
        "| model | modelgen `_jacobian` | CasADi `jacobian(x_dot, x)`, `jacobian(x_dot, u)` "
        "| modelgen / CasADi | modelgen `_controller_step` |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        ir = r["instructions_per_call"]
        out.append(
            f"| {r['model']} | {ir['mg_jacobian']:.0f} | {ir['ca_jacobian']:.0f} "
            f"| {ir['mg_jacobian'] / ir['ca_jacobian']:.2f} | {ir['mg_controller_step']:.0f} |")
    out += [
        "",
        "`_controller_step` runs at t = 0 on the same varied states, so each call takes the "
        "mode the switcher picks there (balance, coast or swing-up).",
        "",
    ]
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("models", nargs="*", default=list(SEEDS))
    ap.add_argument("--keep", type=Path, help="build in this folder and keep it")
    ap.add_argument("--no-write", action="store_true", help="print only")
    args = ap.parse_args(argv)
    for tool in ("gcc", "valgrind"):
        if shutil.which(tool) is None:
            print(f"error: {tool} is not installed", file=sys.stderr)
            return 1
    gcc = run(["gcc", "--version"]).splitlines()[0]
    meta = {"casadi": ca.__version__, "gcc": gcc,
            "machine": f"{platform.machine()}, {platform.processor() or platform.system()}"}
    with tempfile.TemporaryDirectory() as tmp:
        work = args.keep or Path(tmp)
        if args.keep and work.exists():
            shutil.rmtree(work)
        work.mkdir(parents=True, exist_ok=True)
        rows = [bench_model(name, work) for name in args.models]
    md = markdown(rows, meta)
    print(md)
    if not args.no_write:
        RESULTS.mkdir(parents=True, exist_ok=True)
        (RESULTS / "codegen.md").write_text(md)
        (RESULTS / "codegen.json").write_text(
            json.dumps({"meta": meta, "target": TARGET, "results": rows}, indent=2) + "\n")
    missed = [f"{r['model']} ({r['ratio_ir']:.2f})" for r in rows if r["ratio_ir"] > TARGET]
    print(f"target modelgen <= {TARGET} x CasADi instructions per call: "
          + (f"not met for {', '.join(missed)}" if missed else "met for every model"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
