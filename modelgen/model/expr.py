"""The safe reader of model expressions.

An expression from the model file is read with :func:`ast.parse` and turned into sympy by walking
a whitelist of node types; it is never evaluated as Python (no ``eval``, ``exec``, ``sympify`` or
``parse_expr``). Every declared name means the declared thing, also where sympy has a built-in of
the same name (``I``, ``E``, ``S``, ...); an undeclared ``pi`` is :data:`sympy.pi`. The cost of
reading is bounded (length, nesting depth, node count, exponent size, magnitude of numbers), and
every failure is a one-line :class:`~modelgen.errors.ModelError`.
"""

from __future__ import annotations

import ast
import keyword
import math
import re
import warnings
from collections.abc import Callable, Mapping

import sympy as sp
from sympy.logic.boolalg import BooleanAtom, BooleanFunction

from ..errors import ModelError
from . import sym
from .bounds import MAX_MAGNITUDE

MAX_LENGTH = 20_000
MAX_DEPTH = 100
MAX_NODES = 5_000
MAX_EXPONENT = 64
#: the most terms an expression may expand to (estimated from its tree before anything expands:
#: a sum adds its terms' counts, a product multiplies them, a power (a + b + ...)**n has the
#: multinomial count of terms): the derivation expands every mechanical expression
MAX_EXPANDED_TERMS = 5_000

# name -> (allowed argument counts (None: two or more), builder)
_FUNCTIONS: dict[str, tuple[tuple[int, ...] | None, Callable[..., sp.Basic]]] = {
    "sin": ((1,), sp.sin),
    "cos": ((1,), sp.cos),
    "tan": ((1,), sp.tan),
    "asin": ((1,), sp.asin),
    "acos": ((1,), sp.acos),
    "atan": ((1,), sp.atan),
    "atan2": ((2,), sp.atan2),
    "sinh": ((1,), sp.sinh),
    "cosh": ((1,), sp.cosh),
    "tanh": ((1,), sp.tanh),
    "exp": ((1,), sp.exp),
    "log": ((1,), sp.log),
    "sqrt": ((1,), sp.sqrt),
    "abs": ((1,), sp.Abs),
    "sign": ((1,), sp.sign),
    "min": (None, sp.Min),
    "max": (None, sp.Max),
    "wrap": ((1,), sym.wrap),
    "sat": ((3,), sym.sat),
    "step": ((1,), sym.step),
}

_BINARY = (ast.Add, ast.Sub, ast.Mult, ast.Div, ast.Pow)
_COMPARE = {ast.Lt: sp.Lt, ast.LtE: sp.Le, ast.Gt: sp.Gt, ast.GtE: sp.Ge}
_OPERATOR_TEXT = {
    ast.Mod: "%", ast.FloorDiv: "//", ast.MatMult: "@", ast.LShift: "<<", ast.RShift: ">>",
    ast.BitOr: "|", ast.BitXor: "^", ast.BitAnd: "&", ast.Invert: "~", ast.Eq: "==",
    ast.NotEq: "!=", ast.Is: "is", ast.IsNot: "is not", ast.In: "in", ast.NotIn: "not in",
}  # fmt: skip
_NODE_TEXT = {
    ast.Attribute: "attribute access", ast.Subscript: "indexing", ast.Lambda: "lambda",
    ast.List: "a list", ast.Tuple: "a tuple", ast.Set: "a set", ast.Dict: "a dict",
    ast.ListComp: "a comprehension", ast.SetComp: "a comprehension",
    ast.DictComp: "a comprehension", ast.GeneratorExp: "a comprehension",
    ast.IfExp: "'if ... else'", ast.NamedExpr: "':='", ast.JoinedStr: "an f-string",
    ast.Starred: "'*'", ast.Await: "'await'", ast.Yield: "'yield'", ast.YieldFrom: "'yield'",
    ast.Slice: "a slice",
}  # fmt: skip
_ARITHMETIC = "expected an arithmetic expression"
_CONDITION = "expected a condition such as abs(x) < 0.1"
_NOT_FINITE = (sp.nan, sp.zoo, sp.oo, -sp.oo)
_MARKERS = (ast.expr_context, ast.operator, ast.unaryop, ast.cmpop, ast.boolop)  # not counted


def _group(op: ast.operator) -> int:
    """Operators that chain flatly to the left: 1 for ``+ -``, 2 for ``* /``, else 0."""
    if isinstance(op, ast.Add | ast.Sub):
        return 1
    return 2 if isinstance(op, ast.Mult | ast.Div) else 0


def _is_chain_link(parent: ast.AST, child: ast.AST) -> bool:
    """``child`` is the left operand of ``parent`` in a flat chain like ``a + b - c``."""
    return (
        isinstance(parent, ast.BinOp)
        and isinstance(child, ast.BinOp)
        and child is parent.left
        and _group(parent.op) != 0
        and _group(parent.op) == _group(child.op)
    )


class _Reader:
    """Builds sympy from one parsed expression; raises :class:`ModelError` on what it refuses."""

    def __init__(
        self,
        text: str,
        names: Mapping[str, sp.Basic],
        condition: bool,
        fail: Callable[[str], ModelError],
    ) -> None:
        self.text = text
        self.encoded = text.encode("utf-8")
        self.names = names
        self.condition = condition
        self.fail = fail

    def source(self, node: ast.AST) -> str:
        """The text of ``node``, shortened for a message: sliced from the parsed text by the
        node's offsets (the text is one line, the offsets count UTF-8 bytes), reading at most
        160 bytes, so that a message costs the same whatever the expression's length."""
        start, end = getattr(node, "col_offset", None), getattr(node, "end_col_offset", None)
        if start is None or end is None or getattr(node, "end_lineno", 1) != 1:
            return type(node).__name__
        s = self.encoded[start : min(end, start + 160)].decode("utf-8", "ignore")
        return s if len(s) <= 40 and end - start <= 160 else s[:37] + "..."

    def refuse(self, node: ast.AST) -> ModelError:
        """The error for a node type outside the whitelist."""
        if isinstance(node, ast.Constant):
            v = node.value
            if isinstance(v, str | bytes):
                return self.fail("strings are not allowed")
            if isinstance(v, complex):
                return self.fail("complex numbers are not allowed")
            return self.fail(f"{v!r} is not allowed")
        for cls, what in _NODE_TEXT.items():
            if isinstance(node, cls):
                return self.fail(f"{what} is not allowed")
        return self.fail(f"'{self.source(node)}' is not allowed ({type(node).__name__})")

    def checked(self, value: sp.Basic, label: str) -> sp.Basic:
        """``value`` (written ``label``), refused if it is a non-finite or huge number."""
        if value in _NOT_FINITE:
            raise self.fail(f"'{label}' is not a finite number")
        if isinstance(value, sp.Number):
            try:
                f = float(value)
            except OverflowError:
                f = math.inf
            if not math.isfinite(f) or abs(f) > MAX_MAGNITUDE:
                raise self.fail(
                    f"'{label}' is not a finite number of magnitude at most {MAX_MAGNITUDE:g}"
                )
        return value

    def arithmetic(self, node: ast.AST) -> sp.Expr:
        """Read ``node`` as an arithmetic expression."""
        value = self.read(node)
        if not isinstance(value, sp.Expr):
            raise self.fail(f"{_ARITHMETIC}, not the condition '{self.source(node)}'")
        return value

    def boolean(self, node: ast.AST) -> sp.Basic:
        """Read ``node`` as a condition."""
        value = self.read(node)
        if not isinstance(value, sp.core.relational.Relational | BooleanFunction | BooleanAtom):
            raise self.fail(f"{_CONDITION}, not '{self.source(node)}'")
        return value

    def read(self, node: ast.AST) -> sp.Basic:
        """Read any whitelisted node."""
        if isinstance(node, ast.Constant):
            v = node.value
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise self.refuse(node)
            number = sp.Integer(v) if isinstance(v, int) else sp.Float(v)
            return self.checked(number, self.source(node))
        if isinstance(node, ast.Name):
            return self.name(node)
        if isinstance(node, ast.BinOp):
            return self.binop(node)
        if isinstance(node, ast.UnaryOp):
            if isinstance(node.op, ast.USub):
                return self.checked(-self.arithmetic(node.operand), self.source(node))
            if isinstance(node.op, ast.UAdd):
                return self.arithmetic(node.operand)
            if isinstance(node.op, ast.Not):
                if not self.condition:
                    raise self.fail(f"'not' is only allowed in conditions; {_ARITHMETIC}")
                return sp.Not(self.boolean(node.operand))
            raise self.fail(f"operator '{_OPERATOR_TEXT[type(node.op)]}' is not allowed")
        if isinstance(node, ast.Call):
            return self.call(node)
        if isinstance(node, ast.Compare):
            return self.compare(node)
        if isinstance(node, ast.BoolOp):
            word = "and" if isinstance(node.op, ast.And) else "or"
            if not self.condition:
                raise self.fail(f"'{word}' is only allowed in conditions; {_ARITHMETIC}")
            args = [self.boolean(v) for v in node.values]
            return sp.And(*args) if word == "and" else sp.Or(*args)
        raise self.refuse(node)

    def name(self, node: ast.Name) -> sp.Basic:
        if node.id in self.names:
            return self.names[node.id]
        if node.id == "pi":
            return sp.pi
        if node.id in _FUNCTIONS:
            raise self.fail(f"'{node.id}' is a function; call it as {node.id}(...)")
        raise self.fail(f"undeclared name '{node.id}'")

    def binop(self, node: ast.BinOp) -> sp.Expr:
        op = type(node.op)
        if op not in _BINARY:
            raise self.fail(f"operator '{_OPERATOR_TEXT[op]}' is not allowed")
        if op is ast.Pow:
            base = self.arithmetic(node.left)
            exponent = self.arithmetic(node.right)
            if exponent.is_number:
                size = abs(exponent) if exponent.is_Number else abs(complex(exponent.evalf(15)))
                if not size <= MAX_EXPONENT:
                    raise self.fail(
                        f"exponent '{self.source(node.right)}' is larger than "
                        f"{MAX_EXPONENT} in absolute value"
                    )
            return self.checked(sp.Pow(base, exponent), self.source(node))
        # a flat chain such as a + b - c or a*b/c: collect it iteratively, build it once
        links: list[tuple[type, ast.AST]] = [(op, node.right)]
        link = node
        while _is_chain_link(link, link.left):
            link = link.left  # type: ignore[assignment]
            links.append((type(link.op), link.right))
        terms = [self.arithmetic(link.left)]
        for op, right in reversed(links):
            value = self.arithmetic(right)
            if op is ast.Sub:
                value = -value
            elif op is ast.Div:
                if value.is_Number and value.is_zero:
                    raise self.fail(f"division by zero in '{self.source(node)}'")
                value = sp.Pow(value, -1)
            terms.append(self.checked(value, self.source(right)))
        result = sp.Add(*terms) if _group(node.op) == 1 else sp.Mul(*terms)
        return self.checked(result, self.source(node))

    def call(self, node: ast.Call) -> sp.Expr:
        if not isinstance(node.func, ast.Name):
            if isinstance(node.func, ast.Attribute):
                raise self.fail("attribute access is not allowed")
            raise self.fail(f"'{self.source(node.func)}' is not a function of the model language")
        fname = node.func.id
        if fname in self.names:
            raise self.fail(f"'{fname}' is a declared name, not a function")
        if fname not in _FUNCTIONS:
            raise self.fail(f"'{fname}' is not a function of the model language")
        if node.keywords:
            raise self.fail(f"keyword arguments are not allowed in {fname}(...)")
        if any(isinstance(a, ast.Starred) for a in node.args):
            raise self.fail(f"'*' arguments are not allowed in {fname}(...)")
        arity, build = _FUNCTIONS[fname]
        n = len(node.args)
        if arity is None and n < 2:
            raise self.fail(f"{fname}(...) takes at least 2 arguments, got {n}")
        if arity is not None and n not in arity:
            raise self.fail(
                f"{fname}(...) takes {arity[0]} argument{'s' * (arity[0] != 1)}, got {n}"
            )
        args = [self.arithmetic(a) for a in node.args]
        return self.checked(build(*args), self.source(node))

    def compare(self, node: ast.Compare) -> sp.Basic:
        if not self.condition:
            raise self.fail(f"{_ARITHMETIC}, not the comparison '{self.source(node)}'")
        for op in node.ops:
            if type(op) not in _COMPARE:
                raise self.fail(
                    f"operator '{_OPERATOR_TEXT[type(op)]}' is not allowed; use < <= > >="
                )
        sides = [self.arithmetic(node.left)] + [self.arithmetic(c) for c in node.comparators]
        parts = [
            _COMPARE[type(op)](a, b) for op, a, b in zip(node.ops, sides, sides[1:], strict=False)
        ]
        return parts[0] if len(parts) == 1 else sp.And(*parts)


#: the condition language's operators: never a declared name
OPERATOR_WORDS = frozenset({"and", "or", "not"})
#: a prefix no declared (ASCII) name can carry, still a Python identifier
_ALIAS = "\u0274kw_"


def _alias_keywords(text: str, names: Mapping[str, sp.Basic]) -> tuple[str, dict[str, sp.Basic]]:
    """Rename declared names that are Python keywords (``lambda``, ``None``, ``True``...).

    They are valid C identifiers, so the model language allows them, but :func:`ast.parse`
    would read them as Python syntax. Each whole-word use becomes ``_ALIAS + name``.
    """
    hits = [n for n in names if keyword.iskeyword(n) and n not in OPERATOR_WORDS]
    if not hits:
        return text, dict(names)
    pattern = re.compile(r"(?<![\w.])(" + "|".join(map(re.escape, hits)) + r")(?!\w)")
    aliased = dict(names)
    aliased.update({_ALIAS + n: names[n] for n in hits})
    return pattern.sub(lambda m: _ALIAS + m.group(1), text), aliased


def _parse(text: str, fail: Callable[[str], ModelError]) -> tuple[str, ast.Expression]:
    """Parse ``text`` (whitespace runs made single spaces) within the bounds on its size.

    Length and bracket depth are checked on the raw text before :func:`ast.parse` sees it, so
    that nothing pathological reaches the parser; then the node count and the tree depth.
    """
    if len(text) > MAX_LENGTH:
        raise fail(f"expression is longer than {MAX_LENGTH} characters")
    if "#" in text:  # Python would read the rest as a comment and drop it silently
        raise fail("'#' is not part of the expression language (no comments in expressions)")
    text = " ".join(text.split())
    depth = 0
    for ch in text:
        if ch in "([{":
            depth += 1
            if depth > MAX_DEPTH:
                raise fail(f"expression is nested deeper than {MAX_DEPTH} levels")
        elif ch in ")]}":
            depth = max(depth - 1, 0)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # e.g. SyntaxWarning for "1and"
            tree = ast.parse(text, mode="eval")
    except SyntaxError as exc:
        where = f" at column {exc.offset}" if exc.offset and exc.offset <= len(text) else ""
        short = text if len(text) <= 40 else text[:37] + "..."
        raise fail(f"syntax error: {exc.msg}{where} in '{short}'") from None
    except (RecursionError, MemoryError):
        raise fail("syntax error: expression is too long or too deeply nested") from None
    except (ValueError, OverflowError) as exc:
        raise fail(f"syntax error: {exc}") from None
    count = 0
    stack: list[tuple[ast.AST, int]] = [(tree, 0)]
    while stack:
        node, level = stack.pop()
        count += not isinstance(node, _MARKERS)
        if count > MAX_NODES:
            raise fail(f"expression has more than {MAX_NODES} parts")
        if level > MAX_DEPTH:
            raise fail(f"expression is nested deeper than {MAX_DEPTH} levels")
        for child in ast.iter_child_nodes(node):
            stack.append((child, level if _is_chain_link(node, child) else level + 1))
    return text, tree


def parse_expression(
    text: str | int | float,
    names: Mapping[str, sp.Basic],
    *,
    file: str,
    line: int,
    key: str,
    condition: bool = False,
) -> sp.Basic:
    """Read one expression of the model language.

    Parameters
    ----------
    text : str or int or float
        The YAML value: expression text, or a number YAML already read.
    names : Mapping[str, sympy.Basic]
        Every declared name and what it stands for; a declared name wins over sympy built-ins.
    file, line, key : str, int, str
        Where the value stands, for the error message.
    condition : bool, optional
        Read a condition (comparisons ``< <= > >=``, ``and``, ``or``, ``not``) instead of an
        arithmetic expression.

    Returns
    -------
    sympy.Basic
        A sympy expression, or a relational/boolean when ``condition`` is true.

    Raises
    ------
    ModelError
        For anything outside the model language, or too large to read.
    """

    def fail(message: str) -> ModelError:
        return ModelError(file, line, key, message.replace(_ALIAS, ""))

    if isinstance(text, bool) or not isinstance(text, str | int | float):
        raise fail(f"expected an expression, got {type(text).__name__} {text!r:.40}")
    if not isinstance(text, str):
        if condition:
            raise fail(f"{_CONDITION}, not the number {text!r}")
        number = sp.Integer(text) if isinstance(text, int) else sp.Float(text)
        return _Reader(str(text), names, condition, fail).checked(number, repr(text))
    text, names = _alias_keywords(text, names)
    flat, tree = _parse(text, fail)
    reader = _Reader(flat, names, condition, fail)
    try:
        result = reader.boolean(tree.body) if condition else reader.arithmetic(tree.body)
        if result.has(*_NOT_FINITE):
            raise fail("expression is not finite")
        if result.has(sp.I):
            raise fail("expression is not real-valued")
        if expanded_size(result) > MAX_EXPANDED_TERMS:
            raise fail(
                f"expression would expand to more than {MAX_EXPANDED_TERMS} terms (counted on "
                "its sums, products and integer powers before expanding)"
            )
        if isinstance(result, sp.Expr) and result.is_number and not result.is_Number:
            value = result.evalf(15)  # a constant: it must come out real and finite
            if value.has(sp.I):
                raise fail("expression is not real-valued")
            reader.checked(value, reader.source(tree.body))
    except ModelError:
        raise
    except (RecursionError, MemoryError):
        raise fail("expression is too complex to read") from None
    except Exception as exc:  # sympy refusing an operation, e.g. comparing non-real values
        raise fail(f"cannot read expression: {type(exc).__name__}: {exc}") from None
    return result


def expanded_size(expr: sp.Basic) -> int:
    """An upper bound on the terms ``sympy.expand`` writes for ``expr``, or on those of its
    largest part that expands (a function's argument, a denominator), from the tree alone:
    nothing is expanded. Saturates just above :data:`MAX_EXPANDED_TERMS`.

    Parameters
    ----------
    expr : sympy.Basic
        A read expression (or condition).

    Returns
    -------
    int
        The estimate.
    """
    cap = MAX_EXPANDED_TERMS + 1
    memo: dict[sp.Basic, tuple[int, int]] = {}

    def size(e: sp.Basic) -> tuple[int, int]:
        """(terms e contributes to the sum it stands in, the largest expansion inside it)."""
        if e in memo:
            return memo[e]
        parts = [size(a) for a in e.args]
        work = max((w for _, w in parts), default=1)
        if isinstance(e, sp.Add):
            terms = min(cap, sum(t for t, _ in parts))
        elif isinstance(e, sp.Mul):
            terms = 1
            for t, _ in parts:
                terms = min(cap, terms * t)
        elif isinstance(e, sp.Pow) and e.exp.is_Integer and abs(int(e.exp)) > 1:
            base, n = parts[0][0], abs(int(e.exp))
            expanded = min(cap, math.comb(base + n - 1, n)) if base > 1 else 1
            terms, work = (expanded if e.exp > 0 else 1), max(work, expanded)
        else:  # an atom, a function, a power with another exponent: one term
            terms = 1
        memo[e] = (terms, max(work, terms))
        return memo[e]

    return size(expr)[1]


def parse_number(
    value: object,
    *,
    file: str,
    line: int,
    key: str,
    names: Mapping[str, object] | None = None,
) -> float:
    """Read a number: a YAML int/float or a constant expression such as ``22*pi/180``.

    Parameters
    ----------
    value : object
        The YAML value.
    file, line, key : str, int, str
        Where the value stands, for the error message.
    names : Mapping, optional
        Names the expression may use, mapped to numbers (Python or sympy).

    Returns
    -------
    float
        The finite value.

    Raises
    ------
    ModelError
        For a bool, a non-finite number, or text that is not a constant expression.
    """

    def fail(message: str) -> ModelError:
        return ModelError(file, line, key, message)

    if isinstance(value, bool) or not isinstance(value, str | int | float):
        raise fail(f"expected a number, got {type(value).__name__} {value!r:.40}")
    if not isinstance(value, str):
        parse_expression(value, {}, file=file, line=line, key=key)  # refuses nan, inf, huge
        return float(value)
    symbols = {
        k: sp.Integer(v)
        if isinstance(v, int) and not isinstance(v, bool)
        else sp.Float(v)
        if isinstance(v, float)
        else v
        for k, v in (names or {}).items()
    }
    expr = parse_expression(value, symbols, file=file, line=line, key=key)
    if expr.free_symbols:
        free = ", ".join(sorted(str(s) for s in expr.free_symbols))
        raise fail(f"expected a number or a constant expression, but it depends on {free}")
    try:
        number = expr if isinstance(expr, sp.Rational | sp.Float) else expr.evalf(30)
        if number.has(sp.I):
            raise fail(f"'{value:.40}' is not a real number")
        if not isinstance(number, sp.Number):
            raise fail(f"'{value:.40}' does not evaluate to a number")
        result = float(number)
    except ModelError:
        raise
    except Exception as exc:
        raise fail(f"cannot evaluate '{value:.40}': {type(exc).__name__}") from None
    if not math.isfinite(result) or abs(result) > MAX_MAGNITUDE:
        raise fail(f"'{value:.40}' is not a finite number of magnitude at most {MAX_MAGNITUDE:g}")
    return result
