"""The top-level ``travel``, ``robustness`` and ``draw`` sections of a model file: the
mechanism's ranges and what to draw of it.

``travel`` -> :attr:`~modelgen.model.spec.ModelSpec.travel` (coordinate -> (lo, hi));
``robustness`` -> :class:`~modelgen.model.spec.SweepRanges`; ``draw`` ->
:attr:`~modelgen.model.spec.ModelSpec.draw` (point name -> its position, expressions). Read
over the model's :class:`~modelgen.model.reader.Reader`, whose helpers (located errors,
numbers, mappings, the schema's checks) they use; every check raises
:class:`~modelgen.errors.ModelError` at the offending key.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import sympy as sp

from .reader import Reader
from .schema import DRAW, ROBUSTNESS
from .spec import SweepRanges
from .sym import symbol


def read_draw(
    ld: Reader, coords: tuple[str, ...], gravity: tuple[sp.Expr, ...]
) -> dict[str, tuple[sp.Expr, ...]]:
    """``draw.points``: name -> the point's position, 2 or 3 expressions (as many as
    ``gravity`` has entries when it is given) of the coordinates and parameters; the points are
    drawn in the file's order, each joined to the one before."""
    if "draw" not in ld.d:
        return {}
    raw = ld.section(DRAW, ld.d["draw"])
    points = ld.mapping("draw.points", raw["points"])
    if not points:
        raise ld.err("draw.points", "must not be empty")
    allowed = {symbol(q) for q in coords} | {symbol(p) for p in ld.parameter_names()}
    dim = len(gravity) or None
    out: dict[str, tuple[sp.Expr, ...]] = {}
    for name, value in points.items():
        key = f"draw.points.{name}"
        items = ld.seq(key, value)
        if len(items) not in (2, 3) or (dim is not None and len(items) != dim):
            want = f"{dim}" if dim is not None else "2 (planar) or 3 (spatial)"
            raise ld.err(key, f"expected {want} expressions, got {len(items)}")
        dim = len(items)
        exprs = tuple(ld.expr(v, f"{key}.{i}") for i, v in enumerate(items))
        other = sorted(str(s) for e in exprs for s in e.free_symbols if s not in allowed)
        if other:
            raise ld.err(
                key, f"a point is of the coordinates and parameters only, not {', '.join(other)}"
            )
        out[str(name)] = exprs
    return out


def read_travel(
    ld: Reader, coords: tuple[str, ...], equilibria: Mapping[str, Mapping[str, float]]
) -> dict[str, tuple[float, float]]:
    """``travel``: coordinate -> ``[lo, hi]`` (lo < hi), or a number ``h > 0`` for ``[-h, h]``;
    every equilibrium's value of the coordinate must lie within it."""
    if "travel" not in ld.d:
        return {}
    raw = ld.mapping("travel", ld.d["travel"])
    out: dict[str, tuple[float, float]] = {}
    for q, v in raw.items():
        key = f"travel.{q}"
        if q not in coords:
            raise ld.err(key, f"{q!r} is not a coordinate")
        out[q] = _range(ld, key, v)
        lo, hi = out[q]
        for name, values in equilibria.items():
            at = values.get(q, 0.0)
            if not lo <= at <= hi:
                raise ld.err(
                    key,
                    f"equilibrium '{name}' has {q} = {at:.6g}, outside the travel "
                    f"[{lo:.6g}, {hi:.6g}]",
                )
    return out


def _range(ld: Reader, key: str, v: Any) -> tuple[float, float]:
    """A travel's ``[lo, hi]`` or ``h`` (``[-h, h]``)."""
    names = ld.parameter_names()
    if isinstance(v, list):
        lo, hi = (ld.number(x, f"{key}.{i}", names) for i, x in enumerate(ld.seq(key, v, 2)))
        if not lo < hi:
            raise ld.err(key, f"the travel's low end must be below its high end, got [{lo}, {hi}]")
        return lo, hi
    h = ld.number(v, key, names)
    if h <= 0:
        raise ld.err(key, f"a travel of [-h, h] needs h > 0, got {h:g}")
    return -h, h


def read_robustness(ld: Reader, coords: tuple[str, ...]) -> SweepRanges:
    """``robustness``: the sweep's ranges (:class:`~modelgen.model.spec.SweepRanges`).

    ``friction`` and ``velocity_noise`` map coordinates to a number >= 0 (``velocity_noise``
    may also be one number for every coordinate); ``lag`` and ``delay`` are seconds >= 0.
    """
    if "robustness" not in ld.d:
        return SweepRanges()
    raw = ld.section(ROBUSTNESS, ld.d["robustness"])
    return SweepRanges(
        friction=_per_coordinate(ld, raw, "friction", coords, single=False),
        velocity_noise=_per_coordinate(ld, raw, "velocity_noise", coords, single=True),
        lag=_seconds(ld, raw, "lag"),
        delay=_seconds(ld, raw, "delay"),
    )


def _per_coordinate(
    ld: Reader, raw: dict[str, Any], name: str, coords: tuple[str, ...], single: bool
) -> dict[str, float]:
    """``robustness.<name>``: coordinate -> number in the key's range (or, ``single``, one
    number for all)."""
    key = f"robustness.{name}"
    if name not in raw:
        return {}
    row, v = ROBUSTNESS.key(name), raw[name]
    if single and not isinstance(v, dict):
        return dict.fromkeys(coords, ld.value(row, v, key))
    values = ld.mapping(key, v, coords)
    return {q: ld.value(row, x, f"{key}.{q}") for q, x in values.items()}


def _seconds(ld: Reader, raw: dict[str, Any], name: str) -> float | None:
    """``robustness.<name>``: seconds in the key's range, or None when not given."""
    return ld.get(ROBUSTNESS, raw, name)
