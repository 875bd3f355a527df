"""Reading YAML safely, with the line of every key kept for error messages.

PyYAML's composer gives nodes with marks; we turn them into plain Python values ourselves so
that anchors/aliases (the "billion laughs" bomb), explicit tags (``!!python/object``, any other),
duplicate keys and oversized files are refused before anything is expanded. The model reader
and the RealAIGym importer read their files with :func:`read_yaml`.
"""

from __future__ import annotations

from typing import Any

import yaml

from ..errors import ModelError

MAX_FILE_BYTES = 1_000_000
MAX_NODES = 50_000
MAX_DEPTH = 30

_constructor = yaml.constructor.SafeConstructor()


def read_yaml(text: str, file: str) -> tuple[Any, dict[str, int]]:
    """Parse ``text`` into plain values and a map of dotted key path -> 1-based line.

    Raises
    ------
    ModelError
        On a syntax error, an anchor or alias, an explicit tag, a duplicate key, or a file
        beyond the bounds.
    """
    if len(text.encode("utf-8", "replace")) > MAX_FILE_BYTES:
        raise ModelError(file, 1, "file", f"larger than {MAX_FILE_BYTES} bytes")
    try:
        for event in yaml.parse(text, Loader=yaml.SafeLoader):
            line = event.start_mark.line + 1
            if isinstance(event, yaml.AliasEvent) or getattr(event, "anchor", None):
                raise ModelError(file, line, "yaml", "anchors and aliases are not allowed")
            if getattr(event, "tag", None) not in (None, "!"):
                raise ModelError(
                    file, line, "yaml", f"tag {_shown(event.tag)} is not allowed: plain data only"
                )
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = mark.line + 1 if mark else 1
        raise ModelError(file, line, "yaml", f"syntax error: {exc.problem or exc}") from None
    except yaml.YAMLError as exc:
        raise ModelError(file, 1, "yaml", f"syntax error: {exc}") from None
    if node is None:
        raise ModelError(file, 1, "file", "empty model file")
    lines: dict[str, int] = {}
    count = [0]
    value = _convert(node, "", lines, file, count, 0)
    return value, lines


def _shown(tag: str) -> str:
    """A tag as written: ``!!name`` for YAML's own."""
    return tag.replace("tag:yaml.org,2002:", "!!", 1)


def _convert(
    node: yaml.Node, path: str, lines: dict[str, int], file: str, count: list[int], depth: int
) -> Any:
    count[0] += 1
    line = node.start_mark.line + 1
    if count[0] > MAX_NODES:
        raise ModelError(file, line, path or "file", f"more than {MAX_NODES} YAML nodes")
    if depth > MAX_DEPTH:
        raise ModelError(file, line, path or "file", f"nested deeper than {MAX_DEPTH} levels")
    if path:
        lines.setdefault(path, line)
    if isinstance(node, yaml.MappingNode):
        out: dict[str, Any] = {}
        for key_node, value_node in node.value:
            if not isinstance(key_node, yaml.ScalarNode):
                raise ModelError(
                    file,
                    key_node.start_mark.line + 1,
                    path or "file",
                    "mapping keys must be plain names",
                )
            key = str(key_node.value)
            sub = f"{path}.{key}" if path else key
            if key in out:
                raise ModelError(file, key_node.start_mark.line + 1, sub, "duplicate key")
            lines[sub] = key_node.start_mark.line + 1
            out[key] = _convert(value_node, sub, lines, file, count, depth + 1)
        return out
    if isinstance(node, yaml.SequenceNode):
        return [
            _convert(item, f"{path}.{i}" if path else str(i), lines, file, count, depth + 1)
            for i, item in enumerate(node.value)
        ]
    try:
        return _constructor.construct_object(node)
    except yaml.YAMLError as exc:
        raise ModelError(file, line, path or "file", f"bad value: {exc}") from None
