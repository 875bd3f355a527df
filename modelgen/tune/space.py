"""What ``modelgen tune`` searches: the model's ``tune`` section, or defaults chosen per law.

Defaults, for the numbers the file writes out (a number the file leaves to a default is not
searched, and a zero weight stays zero):

* balance weights ``Q`` (each diagonal entry) and ``R`` of an ``lqr``/``dlqr`` design: a log
  scale from a tenth to ten times the file's value;
* the swing-up gains (``kp``, ``kd`` of ``collocated_pfl_pd``; every entry of ``gains`` of an
  ``expression`` law): half to one and a half times the file's value;
* the estimator's ``process_noise`` and ``input_noise`` entries: a log scale from a tenth to ten
  times the file's value.
"""

from __future__ import annotations

from typing import Any

from ..model.spec import ModelSpec, TuneParam
from ..model.tune_section import number_at

#: log-scale span of the default ranges of weights and noises (value / SPAN .. value * SPAN)
SPAN = 10.0
#: linear span of the default ranges of gains (value * (1 -+ GAIN_SPAN))
GAIN_SPAN = 0.5


def search_space(spec: ModelSpec, data: Any) -> tuple[TuneParam, ...]:
    """The parameters to search: ``spec.tune`` when the file has a ``tune`` section, else the
    defaults of the module docstring, read from the parsed file ``data``."""
    if spec.tune:
        return spec.tune
    keys_log: list[str] = []
    keys_lin: list[str] = []
    ctl = spec.control
    if ctl.balance is not None and ctl.balance.method in ("lqr", "dlqr"):
        for name in ("Q", "R"):
            keys_log += _entries(data, f"control.balance.{name}")
    if ctl.swingup is not None:
        if ctl.swingup.law == "collocated_pfl_pd":
            keys_lin += ["control.swingup.kp", "control.swingup.kd"]
        keys_lin += [f"control.swingup.gains.{g}" for g in ctl.swingup.gains]
    for name in ("process_noise", "input_noise"):
        raw = (((data.get("control") or {}).get("estimator") or {}).get(name)) or {}
        keys_log += [f"control.estimator.{name}.{k}" for k in raw]
    out = []
    for key in keys_log:
        v = number_at(data, key)
        if v is not None and v > 0:
            out.append(TuneParam(key, v / SPAN, v * SPAN, True, v))
    for key in keys_lin:
        v = number_at(data, key)
        if v is not None and v != 0:
            a, b = sorted((v * (1 - GAIN_SPAN), v * (1 + GAIN_SPAN)))
            out.append(TuneParam(key, a, b, False, v))
    return tuple(out)


def _entries(data: Any, key: str) -> list[str]:
    """The dotted keys of the numbers of a weight written as a number, a list (its diagonal)
    or a matrix (its diagonal)."""
    node: Any = data
    for part in key.split("."):
        node = node.get(part) if isinstance(node, dict) else None
    if isinstance(node, int | float) and not isinstance(node, bool):
        return [key]
    if isinstance(node, list):
        if all(isinstance(r, list) for r in node):
            return [f"{key}.{i}.{i}" for i in range(len(node))]
        return [f"{key}.{i}" for i in range(len(node))]
    return []
