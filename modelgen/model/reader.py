"""What every section reader of the model file uses: located errors, expressions, numbers,
mappings, declarations, and the checks the schema (:mod:`modelgen.model.schema`) declares.

:class:`Reader` holds the raw mapping and the names declared so far; the model reader
(:mod:`modelgen.model.load`) and the section readers (:mod:`modelgen.model.control_section`,
:mod:`modelgen.model.physical_section`) read over it. Each check raises
:class:`~modelgen.errors.ModelError` located at the offending key.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping
from typing import Any

import sympy as sp

from ..errors import ModelError
from .expr import OPERATOR_WORDS, parse_expression, parse_number
from .names import C_KEYWORDS, reserved_problem
from .schema import Key, Section
from .spec import Source
from .sym import TIME, symbol

IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
MAX_NAMES = 500


def joined(key: str, name: str) -> str:
    """The dotted key of ``name`` under ``key`` (``name`` alone at the top level)."""
    return f"{key}.{name}" if key else name


class Reader:
    """The raw mapping of a model file, its source, and the names declared in it so far."""

    def __init__(self, data: Any, source: Source) -> None:
        self.src = source
        if not isinstance(data, dict):
            raise source.error("file", "the model file must be a mapping of keys")
        self.d: dict[str, Any] = data
        self.declared: dict[str, str] = {}  # name -> key where it was declared
        self.names: dict[str, sp.Basic] = {}
        self.values: dict[sp.Basic, sp.Float] = {}  # parameter symbol -> its value

    def err(self, key: str, msg: str) -> ModelError:
        """A :class:`ModelError` located at ``key``."""
        return self.src.error(key, msg)

    def expr(
        self,
        value: Any,
        key: str,
        names: Mapping[str, sp.Basic] | None = None,
        condition: bool = False,
    ) -> sp.Basic:
        """The expression ``value`` of ``key`` over ``names`` (default: the declared ones)."""
        if isinstance(value, bool) or not isinstance(value, (str, int, float)):
            raise self.err(key, "expected an expression")
        return parse_expression(
            value,
            self.names if names is None else names,
            file=self.src.file,
            line=self.src.line(key),
            key=key,
            condition=condition,
        )

    def number(self, value: Any, key: str, names: Mapping[str, sp.Basic] | None = None) -> float:
        """The finite number (or constant expression) ``value`` of ``key``."""
        if isinstance(value, bool) or not isinstance(value, (str, int, float)):
            raise self.err(key, "expected a number")
        v = parse_number(value, file=self.src.file, line=self.src.line(key), key=key, names=names)
        if not math.isfinite(v):
            raise self.err(key, f"not a finite number: {value!r}")
        return v

    def mapping(self, key: str, value: Any, allowed: Iterable[str] | None = None) -> dict[str, Any]:
        """``value`` as a mapping, every key of it one of ``allowed`` (when given)."""
        if not isinstance(value, dict):
            raise self.err(key, "expected a mapping")
        if allowed is not None:
            allowed = set(allowed)
            for k in value:
                if k not in allowed:
                    raise self.err(
                        joined(key, k),
                        f"unknown key '{k}' (expected one of: {', '.join(sorted(allowed))})",
                    )
        return value

    def seq(self, key: str, value: Any, length: int | None = None) -> list[Any]:
        """``value`` as a list (of ``length`` entries, when given)."""
        if not isinstance(value, list):
            raise self.err(key, "expected a list")
        if length is not None and len(value) != length:
            raise self.err(key, f"expected {length} entries, got {len(value)}")
        return value

    def parameter_names(self) -> dict[str, sp.Basic]:
        """The parameters declared so far, name -> symbol (the names a number may use)."""
        return {n: self.names[n] for n, k in self.declared.items() if k.startswith("param")}

    def declare(self, name: Any, key: str) -> str:
        """Declare ``name`` at ``key``: a C identifier, no reserved word, not yet declared."""
        if not isinstance(name, str) or not IDENT.match(name):
            raise self.err(key, f"{name!r} is not a C identifier")
        if name in C_KEYWORDS or name in OPERATOR_WORDS:
            raise self.err(key, f"'{name}' is a reserved word")
        if name in (TIME, "pi"):
            raise self.err(key, f"'{name}' is reserved (time and pi)")
        why = reserved_problem(name)
        if why is not None:
            raise self.err(key, why)
        if name in self.declared:
            raise self.err(key, f"'{name}' is already declared at {self.declared[name]}")
        if len(self.declared) >= MAX_NAMES:
            raise self.err(key, f"more than {MAX_NAMES} names")
        self.declared[name] = key
        self.names[name] = symbol(name)
        return name

    # -- the schema's checks -------------------------------------------------------------------
    def section(
        self, s: Section, value: Any, key: str | None = None, also: Iterable[str] = ()
    ) -> dict[str, Any]:
        """``value`` read as section ``s`` at ``key`` (default the section's path): a mapping
        of its keys (and ``also``; any for an open section) with every required key given."""
        where = s.path if key is None else key
        raw = self.mapping(where, value, None if s.open else (*s.names(), *also))
        required = [n for k in s.keys if k.required for n in k.names]
        for n in required:
            if n not in raw:
                also_needed = f" (needed here: {', '.join(required)})" if len(required) > 1 else ""
                raise self.err(joined(where, n), f"missing required key{also_needed}")
        return raw

    def value(
        self, k: Key, value: Any, key: str, context: Mapping[str, float] | None = None
    ) -> Any:
        """``value`` of the schema key ``k`` at ``key``, checked by its kind and range: a
        number, an integer, one of its choices or a text (else ``value`` unchanged)."""
        if k.kind == "integer":
            if isinstance(value, bool) or not isinstance(value, int):
                raise self.err(key, f"expected an integer {k.range_words(context)}".rstrip())
        elif k.kind == "number" or (not k.kind and k.range is not None):
            value = self.number(value, key)
        elif k.kind == "choice":
            problem = k.choice_problem(value)
            if problem is not None:
                raise self.err(key, problem)
        elif k.kind == "text" and not isinstance(value, str):
            raise self.err(key, "expected text")
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            problem = k.range_problem(value, context)
            if problem is not None:
                raise self.err(key, problem)
        return value

    def get(
        self,
        s: Section,
        raw: Mapping[str, Any],
        name: str,
        default: Any = None,
        key: str | None = None,
        context: Mapping[str, float] | None = None,
    ) -> Any:
        """Key ``name`` of the section ``s`` read from its mapping ``raw`` (at ``key``, default
        the section's path) by :meth:`value`; when it is not given, ``default`` or else the
        schema's default value of the key."""
        if name not in raw:
            return s.key(name).value if default is None else default
        where = joined(s.path if key is None else key, name)
        return self.value(s.key(name), raw[name], where, context)

    def plain(
        self,
        s: Section,
        raw: Mapping[str, Any],
        key: str | None = None,
        context: Mapping[str, float] | None = None,
    ) -> dict[str, Any]:
        """Every plain key of section ``s`` (a number, integer, choice or text) read from its
        mapping ``raw`` by :meth:`get`, by name: the fields of a dataclass named as the keys."""
        return {
            n: self.get(s, raw, n, key=key, context=context)
            for k in s.keys
            if k.kind
            for n in k.names
        }
