"""The top-level ``travel`` and ``robustness`` sections of a model file: the mechanism's ranges.

``travel`` -> :attr:`~modelgen.model.spec.ModelSpec.travel` (coordinate -> (lo, hi));
``robustness`` -> :class:`~modelgen.model.spec.SweepRanges`. Read over the model's
:class:`~modelgen.model.load._Loader`, whose helpers (located errors, numbers, mappings) they use;
every check raises :class:`~modelgen.errors.ModelError` at the offending key.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from .spec import SweepRanges

#: the keys of the ``robustness`` section
ROBUSTNESS_KEYS = ("friction", "velocity_noise", "lag", "delay")


def read_travel(
    ld: Any, coords: tuple[str, ...], equilibria: Mapping[str, Mapping[str, float]]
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


def _range(ld: Any, key: str, v: Any) -> tuple[float, float]:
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


def read_robustness(ld: Any, coords: tuple[str, ...]) -> SweepRanges:
    """``robustness``: the sweep's ranges (:class:`~modelgen.model.spec.SweepRanges`).

    ``friction`` and ``velocity_noise`` map coordinates to a number >= 0 (``velocity_noise``
    may also be one number for every coordinate); ``lag`` and ``delay`` are seconds >= 0.
    """
    if "robustness" not in ld.d:
        return SweepRanges()
    raw = ld.mapping("robustness", ld.d["robustness"], ROBUSTNESS_KEYS)
    return SweepRanges(
        friction=_per_coordinate(ld, raw, "friction", coords, single=False),
        velocity_noise=_per_coordinate(ld, raw, "velocity_noise", coords, single=True),
        lag=_seconds(ld, raw, "lag"),
        delay=_seconds(ld, raw, "delay"),
    )


def _per_coordinate(
    ld: Any, raw: dict, name: str, coords: tuple[str, ...], single: bool
) -> dict[str, float]:
    """``robustness.<name>``: coordinate -> number >= 0 (or, ``single``, one number for all)."""
    key = f"robustness.{name}"
    if name not in raw:
        return {}
    v = raw[name]
    if single and not isinstance(v, dict):
        return dict.fromkeys(coords, _not_negative(ld, key, v))
    values = ld.mapping(key, v, coords)
    return {q: _not_negative(ld, f"{key}.{q}", x) for q, x in values.items()}


def _seconds(ld: Any, raw: dict, name: str) -> float | None:
    """``robustness.<name>``: seconds >= 0, or None when not given."""
    return _not_negative(ld, f"robustness.{name}", raw[name]) if name in raw else None


def _not_negative(ld: Any, key: str, v: Any) -> float:
    x = ld.number(v, key)
    if x < 0 or not math.isfinite(x):
        raise ld.err(key, f"must not be negative, got {x:g}")
    return x
