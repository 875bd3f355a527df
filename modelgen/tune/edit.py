"""Change numbers of a model file in its text, keeping everything else (comments, layout).

A candidate of ``modelgen tune`` is the user's file with some plain numbers replaced; it is
then read by the ordinary loader, so that what is scored is exactly what is written.
"""

from __future__ import annotations

from collections.abc import Mapping

import yaml


def number_spans(text: str) -> dict[str, tuple[int, int]]:
    """Dotted key -> (start, end) character offsets of every plain scalar in ``text``."""
    spans: dict[str, tuple[int, int]] = {}

    def walk(node: yaml.Node, path: str) -> None:
        if isinstance(node, yaml.MappingNode):
            for k, v in node.value:
                walk(v, f"{path}.{k.value}" if path else str(k.value))
        elif isinstance(node, yaml.SequenceNode):
            for i, v in enumerate(node.value):
                walk(v, f"{path}.{i}" if path else str(i))
        elif isinstance(node, yaml.ScalarNode) and node.style is None:
            spans[path] = (node.start_mark.index, node.end_mark.index)

    root = yaml.compose(text, Loader=yaml.SafeLoader)
    if root is not None:
        walk(root, "")
    return spans


def literal(value: float) -> str:
    """A YAML number that reads back as exactly ``value`` (4 significant digits when that is
    exact, else ``repr``)."""
    short = f"{value:.4g}"
    text = short if float(short) == value else repr(float(value))
    if "e" in text and "." not in text.split("e")[0]:
        mantissa, exp = text.split("e")
        text = f"{mantissa}.0e{exp}"  # YAML 1.1 reads 1e+05 as a string, 1.0e+05 as a number
    return text


def replace_numbers(text: str, values: Mapping[str, float], mark: bool = False) -> str:
    """``text`` with the number at each dotted key of ``values`` replaced.

    Parameters
    ----------
    text : str
        The model file.
    values : mapping
        Dotted key (as in the ``tune`` section) -> new value.
    mark : bool
        Append ``# tuned: KEY was OLD`` to each changed line.

    Raises
    ------
    KeyError
        For a key that is not a plain scalar of ``text``.
    """
    spans = number_spans(text)
    edits = sorted(((spans[k], k, v) for k, v in values.items()), reverse=True)
    notes: dict[int, list[str]] = {}
    for (start, end), key, value in edits:
        old = text[start:end]
        new = literal(value)
        if new == old:
            continue
        text = text[:start] + new + text[end:]
        notes.setdefault(text.count("\n", 0, start), []).append(f"{key} was {old}")
    if mark and notes:
        lines = text.split("\n")
        for i, what in notes.items():
            lines[i] += "  # tuned: " + "; ".join(sorted(what))
        text = "\n".join(lines)
    return text
