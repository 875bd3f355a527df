"""The ``tune`` section of a model file -> :class:`~modelgen.model.spec.TuneParam` entries.

``tune`` maps the dotted key of a number written in this file to its search range::

    tune:
      control.balance.Q.1: {low: 1, high: 100, scale: log}
      control.balance.R: {low: 1.0e+3, high: 1.0e+5, scale: log}
      control.swingup.kp: {low: 40, high: 120}

A key names a plain number of the file (a list entry by its index): ``modelgen tune`` writes
each candidate by replacing that number in the file's text, so every candidate is read and
validated exactly as a file the user wrote would be.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from .schema import MAX_TUNED, TUNE_ENTRY, default_text
from .spec import Source, TuneParam

#: the scales of a tuned number
SCALES = TUNE_ENTRY.key("scale").choices
#: the keys of a tuned number's entry, and those it needs
ENTRY_KEYS = TUNE_ENTRY.names()
NEEDED = tuple(n for k in TUNE_ENTRY.keys if k.required for n in k.names)


def number_at(data: Any, key: str) -> float | None:
    """The plain number at dotted ``key`` of the parsed file, or None when there is none."""
    node = data
    for part in key.split("."):
        if isinstance(node, Mapping) and part in node:
            node = node[part]
        elif isinstance(node, list) and part.isdigit() and int(part) < len(node):
            node = node[int(part)]
        else:
            return None
    if isinstance(node, bool) or not isinstance(node, int | float):
        return None
    return float(node)


def read_tune(data: Mapping[str, Any], source: Source) -> tuple[TuneParam, ...]:
    """Validate the ``tune`` section of the parsed file ``data`` (empty when absent).

    Raises
    ------
    ModelError
        For a key that is not a plain number of this file, an empty range, or a scale other
        than linear and log.
    """
    raw = data.get("tune")
    if raw is None:
        return ()
    if not isinstance(raw, Mapping) or not raw:
        raise source.error("tune", "expected a mapping of KEY: {low, high, scale}")
    if len(raw) > MAX_TUNED:
        raise source.error("tune", f"more than {MAX_TUNED} parameters")
    out = []
    for key, spec in raw.items():
        where = f"tune.{key}"
        if str(key).startswith("tune"):
            raise source.error(where, "the tune section cannot tune itself")
        value = number_at(data, str(key))
        if value is None:
            raise source.error(where, f"{key} is not a plain number of this file")
        if not isinstance(spec, Mapping) or not set(NEEDED) <= set(spec):
            raise source.error(
                where, f"expected {{low: NUMBER, high: NUMBER, scale: {'|'.join(SCALES)}}}"
            )
        unknown = sorted(set(spec) - set(ENTRY_KEYS))
        if unknown:
            raise source.error(f"{where}.{unknown[0]}", f"unknown key ({', '.join(ENTRY_KEYS)})")
        low, high = (_number(spec[k], f"{where}.{k}", source) for k in ("low", "high"))
        scale = spec.get("scale", default_text(TUNE_ENTRY, "scale"))
        if scale not in SCALES:
            raise source.error(f"{where}.scale", f"{scale!r}: expected {' or '.join(SCALES)}")
        if not low < high:
            raise source.error(where, f"low {low:g} must be below high {high:g}")
        if scale == "log" and low <= 0:
            raise source.error(f"{where}.low", "a log scale needs low > 0")
        out.append(TuneParam(str(key), low, high, scale == "log", value))
    return tuple(out)


def _number(v: Any, key: str, source: Source) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise source.error(key, f"{v!r} is not a finite number")
    return float(v)
