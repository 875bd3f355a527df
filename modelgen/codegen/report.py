"""Built model -> analysis.json (docs/analysis-json.md), report.md and the terminal summary."""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence

import numpy as np
import numpy.typing as npt
import sympy as sp
from sympy.printing.conventions import split_super_sub

from ..control.robust import RobustResult
from ..control.trajectory_law import TrajectoryLaw
from ..dynamics.analysis import Linearization
from ..model.spec import ModelSpec
from ..pipeline import Built


def _m(a: npt.ArrayLike) -> list:
    return [[float(v) for v in row] for row in np.atleast_2d(np.asarray(a, dtype=float))]


#: eigenvalue parts smaller than this fraction of the largest eigenvalue are LAPACK's rounding
EIG_ZERO = 1e-12
#: significant digits (of the largest eigenvalue) that decide the printed order
EIG_ORDER_DIGITS = 9


def _eig(v: npt.ArrayLike) -> list:
    """Eigenvalues as ``[re, im]`` pairs, ascending by real then imaginary part.

    A real or imaginary part below ``EIG_ZERO`` times the largest modulus is printed as 0 (a
    frictionless model's oscillatory modes are purely imaginary; LAPACK leaves 1e-16 there, of
    either sign, which would turn with every build of it). The order is decided on the parts
    rounded to ``EIG_ORDER_DIGITS`` digits of that scale, so that rounding does not reorder
    equal real parts.
    """
    v = np.asarray(v, dtype=complex).ravel()
    scale = float(np.max(np.abs(v))) if v.size else 0.0
    if scale == 0.0:
        return [[0.0, 0.0] for _ in v]
    re = np.where(np.abs(v.real) < EIG_ZERO * scale, 0.0, v.real)
    im = np.where(np.abs(v.imag) < EIG_ZERO * scale, 0.0, v.imag)
    quantum = scale * 10.0**-EIG_ORDER_DIGITS
    order = np.lexsort((np.round(im / quantum), np.round(re / quantum)))
    return [[float(re[i]) + 0.0, float(im[i]) + 0.0] for i in order]


def analysis_dict(b: Built) -> dict:
    """The analysis.json content, keys as docs/analysis-json.md documents (plus extensions)."""
    spec, dm, an, de = b.spec, b.derived, b.analysis, b.design
    lin = an.linearization
    out: dict = {
        "name": spec.name,
        "states": [str(s) for s in dm.states],
        "inputs": list(spec.inputs),
        "outputs": list(spec.output_labels),
        "parameters": dict(spec.parameters),
        "equilibria": {
            n: {str(s): float(v) for s, v in zip(dm.states, x, strict=True)}
            for n, x in an.equilibria.items()
        },
        "linearization": _lin(lin),
        "linearizations": {n: _lin(v) for n, v in an.linearizations.items()},
    }
    if an.discrete is not None:
        d = an.discrete
        out["discrete"] = {
            "dt": d.dt,
            "Ad": _m(d.Ad),
            "Bd": _m(d.Bd),
            "controllability_rank": d.controllability_rank,
            "observability_rank": d.observability_rank,
        }
    if de is not None:
        g = de.balance
        bal: dict[str, object] = {
            "method": g.method,
            "equilibrium": de.equilibrium,
            "K": _m(g.K),
            "Q": _m(g.Q) if g.Q is not None else None,
            "R": _m(g.R) if g.R is not None else None,
            "closed_loop_eigenvalues": _eig(g.closed_loop_eigenvalues),
        }
        if g.S is not None:
            bal["S"] = _m(g.S)
        if g.poles is not None:
            bal["poles"] = _eig(g.poles)
        if g.Ki is not None:  # method pid: K is the PD part, the eigenvalues the augmented loop's
            bal["pid"] = g.pid
            bal["Ki"] = _m(g.Ki)
            bal["integrated_states"] = [str(dm.states[i]) for i in g.integrated]
        if g.robust is not None:
            bal["robust"] = _robust(spec, g.robust)
        out["balance"] = bal
        if de.pole_placement is not None:
            p = de.pole_placement
            assert p.poles is not None  # pole placement is designed from its poles (design)
            out["pole_placement"] = {
                "method": p.method,
                "poles": _eig(p.poles),
                "K": _m(p.K),
                "closed_loop_eigenvalues": _eig(p.closed_loop_eigenvalues),
            }
    if b.laws is not None and b.laws.trajectory is not None:
        out["trajectory"] = _trajectory(b.laws.trajectory, b)
    out["transfer_functions"] = [
        {"input": t.input, "output": t.output, "num": t.num, "den": t.den}
        for t in an.transfer_functions
    ]
    return out


def _trajectory(law: TrajectoryLaw, b: Built) -> dict:
    """``trajectory``: the planned swing-up of law trajectory, its tables and bands."""
    names = [str(s) for s in b.derived.states]
    return {
        "duration": law.duration,
        "points": law.points,
        "ticks_per_point": law.per_point,
        "end_tick": law.end_tick,
        "settle_ticks": law.settle_ticks,
        "handover": law.handover,
        "replay_cost": law.replay_cost,
        "deviation": dict(zip(names, _finite(law.deviation), strict=True)),
        "rest": dict(zip(names, _finite(law.rest), strict=True)),
        "problem": law.plan.get("problem"),
    }


def _finite(values: Iterable[float]) -> list:
    """Numbers, with None for an infinite bound (JSON has no infinity)."""
    return [float(v) if math.isfinite(v) else None for v in values]


def _robust(spec: ModelSpec, res: RobustResult) -> dict:
    """``balance.robust``: the set asked for, its size, and the worst loop of the robust gain
    and of the method's own (nominal) gain over it."""
    req = spec.control.balance.robust if spec.control.balance is not None else None
    assert req is not None  # a robust gain is designed only when control.balance.robust asks
    return {
        "parameters": dict(req.parameters),
        "friction": dict(req.friction),
        "delay": req.delay,
        "plants": res.plants,
        "loops": res.loops,
        "worst": res.worst.as_dict(),
        "nominal": {"K": _m(res.K_nominal), **res.nominal_worst.as_dict()},
    }


def _lin(lin: Linearization) -> dict:
    return {
        "equilibrium": lin.equilibrium,
        "A": _m(lin.A),
        "B": _m(lin.B),
        "C": _m(lin.C),
        "D": _m(lin.D),
        "eigenvalues": _eig(lin.eigenvalues),
        "controllability_rank": lin.controllability_rank,
        "observability_rank": lin.observability_rank,
    }


def analysis_json(b: Built) -> str:
    return json.dumps(analysis_dict(b), indent=2) + "\n"


def _fmt_row(row: Iterable[float]) -> str:
    return "[" + ", ".join(f"{v: .5g}" for v in row) + "]"


def _poly(c: Sequence[float]) -> str:
    """Polynomial coefficients (highest power first) as text in s."""
    n = len(c) - 1
    out = ""
    for i, v in enumerate(c):
        if v == 0:
            continue
        p = n - i
        power = f" s^{p}" if p > 1 else (" s" if p == 1 else "")
        mag = power.strip() if abs(v) == 1 and p else f"{abs(v):.6g}" + power
        out += (("- " if v < 0 else "+ ") if out else ("-" if v < 0 else "")) + mag + " "
    return out.strip() or "0"


def summary(b: Built) -> str:
    """A short, readable terminal summary."""
    d = analysis_dict(b)
    lines = [
        f"model {d['name']}: {len(d['states'])} states [{', '.join(d['states'])}], "
        f"inputs [{', '.join(d['inputs'])}], outputs [{', '.join(d['outputs'])}]"
    ]
    for name, lin in d["linearizations"].items():
        eig = ", ".join(
            f"{re:.5g}" + (f"{im:+.5g}j" if im else "") for re, im in lin["eigenvalues"]
        )
        lines.append(
            f"  at {name}: eigenvalues {{{eig}}}; controllability rank "
            f"{lin['controllability_rank']}, "
            f"observability rank {lin['observability_rank']}"
        )
    if "discrete" in d:
        dd = d["discrete"]
        lines.append(
            f"  ZOH at dt = {dd['dt']:.6g} s: ranks {dd['controllability_rank']} "
            f"(controllability), {dd['observability_rank']} (observability)"
        )
    if "balance" in d:
        bal = d["balance"]
        lines.append(
            f"  balance ({bal['method']} at {bal['equilibrium']}): K = "
            + "; ".join(_fmt_row(r) for r in bal["K"])
        )
    if "robust" in d.get("balance", {}):
        rb = d["balance"]["robust"]
        w, n = rb["worst"], rb["nominal"]
        lines.append(
            f"  robust over {rb['loops']} loops ({rb['plants']} plants, delays 0..{rb['delay']:g} "
            f"s): worst |z| {w['abs_z']:.6g} (margin {w['margin']:.3g}, {w['plant']}, delay "
            f"{w['delay']:g} s); the {d['balance']['method']} gain's {n['abs_z']:.6g} "
            f"(margin {n['margin']:.3g})"
        )
    if "pole_placement" in d:
        pp = d["pole_placement"]
        lines.append(
            f"  pole placement ({pp['method']}): K = " + "; ".join(_fmt_row(r) for r in pp["K"])
        )
    if "trajectory" in d:
        tj = d["trajectory"]
        lines.append(
            f"  swing-up: a planned trajectory of {tj['duration']:.4g} s, {tj['points']} table "
            f"points {tj['ticks_per_point']} ticks apart, balance below cost {tj['handover']:.6g}"
            f"; replayed from rest it ends in balance at {tj['replay_cost']:.2g} of that cost"
        )
    for t in d["transfer_functions"]:
        lines.append(f"  {t['output']}/{t['input']}(s) = ({_poly(t['num'])}) / ({_poly(t['den'])})")
    return "\n".join(lines) + "\n"


#: subscripts of a name that are derivatives, drawn over it: ``theta1_dot`` -> \\dot{\\theta}_{1}
DERIVATIVE_MARKS = ("dot", "ddot")


def latex_name(name: str) -> str:
    """A model name in LaTeX: its head (a Greek letter by name) with its subscripts, a ``dot``
    or ``ddot`` among them drawn over the head (``theta1_dot`` -> ``\\dot{\\theta}_{1}``,
    ``x_dot`` -> ``\\dot{x}``, ``l_cart`` -> ``l_{cart}``)."""
    head, sup, sub = split_super_sub(name)
    marks = "".join(s for s in sub if s in DERIVATIVE_MARKS)
    rest = [s for s in sub if s not in DERIVATIVE_MARKS]
    if not marks:
        return sp.latex(sp.Symbol(name))
    plain = head + marks + "".join("_" + s for s in rest) + "".join("^" + s for s in sup)
    return sp.latex(sp.Symbol(plain))


def _latex(expr: sp.Expr | sp.Matrix) -> str:
    """``expr`` in LaTeX, every name by :func:`latex_name`."""
    names = {s: latex_name(str(s)) for s in expr.free_symbols}
    return sp.latex(expr, symbol_names=names)


def report_markdown(b: Built) -> str:
    """report.md: the derived equations in LaTeX and the analysis tables."""
    spec, dm = b.spec, b.derived
    d = analysis_dict(b)
    x, u = d["states"], d["inputs"]
    out = [
        "<!-- SPDX-License-Identifier: MIT -->",
        f"# {spec.name}",
        "",
        spec.description.strip(),
        "",
        f"Model file: `{b.path}`. State `x = [{', '.join(d['states'])}]`, "
        f"input `u = [{', '.join(d['inputs'])}]`.",
        "",
        "## Equations of motion",
        "",
        r"$$M(q)\,\ddot q + h(q, \dot q, z) = B(q)\,u$$",
        "",
        f"$$M = {_latex(dm.M)}$$",
        "",
        f"$$h = {_latex(dm.h)}$$",
        "",
        f"$$B = {_latex(dm.B)}$$",
        "",
        r"The forward dynamics solve $M \ddot q = B u - h$ numerically (in C by a fixed-size "
        "factorisation); no symbolic inverse of M is formed.",
        "",
    ]
    if dm.z:
        out += [f"$$\\dot z = {_latex(dm.zdot)}$$", ""]
    out += [
        f"Energy: $$E = T + V,\\quad T = {_latex(dm.kinetic)},\\quad V = {_latex(dm.potential)}$$",
        "",
        "## Parameters",
        "",
        "| name | value |",
        "|---|---|",
    ]
    out += [f"| {k} | {v!r} |" for k, v in spec.parameters.items()]
    for name, lin in d["linearizations"].items():
        out += [
            "",
            f"## Linearisation at `{name}`",
            "",
            "Each row is the derivative of the state it names; each column the state (A) or "
            "input (B) it is taken with respect to.",
            "",
            _md_matrix("A", lin["A"], x, x),
            "",
            _md_matrix("B", lin["B"], x, u),
            "",
            "Eigenvalues: "
            + ", ".join(
                f"{re:.6g}" + (f" {im:+.6g}j" if im else "") for re, im in lin["eigenvalues"]
            ),
            "",
            f"Controllability rank {lin['controllability_rank']}, observability rank "
            f"{lin['observability_rank']}.",
        ]
    if "discrete" in d:
        dd = d["discrete"]
        out += [
            "",
            f"## Zero-order hold at {dd['dt']:.6g} s",
            "",
            _md_matrix("Ad", dd["Ad"], x, x),
            "",
            _md_matrix("Bd", dd["Bd"], x, u),
            "",
            f"Controllability rank {dd['controllability_rank']}, observability rank "
            f"{dd['observability_rank']}.",
        ]
    if d["transfer_functions"]:
        out += [
            "",
            "## Transfer functions",
            "",
            f"At `{d['linearization']['equilibrium']}`, each minimal: numerator and denominator "
            "share no factor (a mode the input does not reach or the output does not see is "
            "left out).",
            "",
            "| output/input | numerator | denominator |",
            "|---|---|---|",
        ]
        out += [
            f"| {t['output']}/{t['input']} | {_poly(t['num'])} | {_poly(t['den'])} |"
            for t in d["transfer_functions"]
        ]
    for key, title in (("balance", "Balance gain"), ("pole_placement", "Pole placement")):
        if key in d:
            g = d[key]
            out += [
                "",
                f"## {title} ({g['method']})",
                "",
                _md_matrix("K", g["K"], u, x),
                "",
                "Closed-loop eigenvalues: "
                + ", ".join(
                    f"{re:.6g}" + (f" {im:+.6g}j" if im else "")
                    for re, im in g["closed_loop_eigenvalues"]
                ),
            ]
    return "\n".join(out) + "\n"


def _md_matrix(
    name: str,
    rows: Sequence[Sequence[float]],
    row_names: Sequence[str],
    column_names: Sequence[str],
) -> str:
    """Matrix ``name`` as a markdown table: its name in the corner, a column per entry of
    ``column_names`` and a row per entry of ``row_names`` (the names of what they stand for,
    no indices)."""
    if not rows or not rows[0]:
        return f"{name}: (empty)"
    head = f"| {name} | " + " | ".join(f"`{c}`" for c in column_names) + " |"
    rule = "|---|" + "---|" * len(column_names)
    body = [
        f"| `{r}` | " + " | ".join(f"{v + 0.0:.6g}" for v in row) + " |"
        for r, row in zip(row_names, rows, strict=True)
    ]
    return "\n".join([head, rule, *body])
