"""YAML reading that remembers line numbers, for error messages that name the line.

Mappings load as :class:`LineMap` (``.line`` of the mapping, ``.lines[key]`` of each key) and
sequences as :class:`LineSeq` (``.line``, ``.lines[i]``), all 1-based. Keys are kept as written
(YAML 1.1 would turn the point id ``010`` into 8; an id is a name, not a number), and a key that
appears twice in one mapping is an error (PyYAML would silently keep the last).
"""

from __future__ import annotations

import yaml


class LineMap(dict):
    """A YAML mapping that remembers its own line and the line of each key."""

    line: int = 0
    lines: dict


class LineSeq(list):
    """A YAML sequence that remembers its own line and the line of each item."""

    line: int = 0
    lines: list


class DuplicateKeyError(yaml.MarkedYAMLError):
    """A key appears twice in one mapping; ``problem_mark`` is the second one."""

    def __init__(self, key: str, first_line: int, mark):
        super().__init__(problem=f"key {key!r} appears twice (first on line {first_line})", problem_mark=mark)
        self.key, self.first_line, self.line = key, first_line, mark.line + 1


class LineLoader(yaml.SafeLoader):
    """SafeLoader building LineMap / LineSeq."""


def _construct_map(loader: LineLoader, node: yaml.MappingNode) -> LineMap:
    loader.flatten_mapping(node)
    out = LineMap()
    out.line, out.lines = node.start_mark.line + 1, {}
    for key_node, value_node in node.value:
        if not isinstance(key_node, yaml.ScalarNode):
            raise yaml.constructor.ConstructorError(None, None, "a key must be a plain name", key_node.start_mark)
        key = str(key_node.value)
        if key in out.lines:
            raise DuplicateKeyError(key, out.lines[key], key_node.start_mark)
        out.lines[key] = key_node.start_mark.line + 1
        out[key] = loader.construct_object(value_node, deep=True)
    return out


def _construct_seq(loader: LineLoader, node: yaml.SequenceNode) -> LineSeq:
    out = LineSeq(loader.construct_object(child, deep=True) for child in node.value)
    out.line, out.lines = node.start_mark.line + 1, [c.start_mark.line + 1 for c in node.value]
    return out


LineLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_map)
LineLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_SEQUENCE_TAG, _construct_seq)


def load_with_lines(text: str):
    """Parse YAML text into LineMap / LineSeq / scalars; raises yaml.YAMLError (with marks)."""
    return yaml.load(text, Loader=LineLoader)  # noqa: S506 - LineLoader is a SafeLoader


def error_line(exc: yaml.YAMLError) -> int | None:
    """1-based line of a YAML error, when it has one."""
    mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
    return mark.line + 1 if mark is not None else None
