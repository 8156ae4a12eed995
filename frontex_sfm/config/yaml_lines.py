"""YAML reading that remembers line numbers, for error messages that name the line.

Mappings load as :class:`LineMap` (``.line`` of the mapping, ``.lines[key]`` of each key) and
sequences as :class:`LineSeq` (``.line``, ``.lines[i]``), all 1-based. Keys are kept as written
(YAML 1.1 would turn the point id ``010`` into 8; an id is a name, not a number), and a key that
appears twice in one mapping is an error (PyYAML would silently keep the last).

Bounded work: nesting deeper than :data:`~frontex_sfm.limits.MAX_YAML_DEPTH` and aliases
(``*name``) that would expand to more than :data:`~frontex_sfm.limits.MAX_YAML_ALIAS_NODES`
nodes (a "billion laughs" file) are refused with :class:`YAMLLimitError` before anything is
built, instead of a RecursionError or gigabytes of memory.
"""

from __future__ import annotations

import yaml

from ..limits import MAX_YAML_ALIAS_NODES, MAX_YAML_DEPTH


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


class YAMLLimitError(Exception):
    """A YAML text beyond a limit of :mod:`frontex_sfm.limits`; ``line`` is 1-based."""

    def __init__(self, problem: str, line: int | None):
        super().__init__(problem)
        self.problem, self.line = problem, line


class LineLoader(yaml.SafeLoader):
    """SafeLoader building LineMap / LineSeq, with the limits of the module docstring."""

    _depth = 0
    _first_alias = None

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent) and self._first_alias is None:
            self._first_alias = self.peek_event().start_mark
        self._depth += 1
        try:
            if self._depth > MAX_YAML_DEPTH:
                mark = self.peek_event().start_mark
                raise YAMLLimitError(f"lists and mappings nest deeper than {MAX_YAML_DEPTH} levels (the limit)",
                                     mark.line + 1)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def get_single_node(self):
        node = super().get_single_node()
        if node is not None and self._first_alias is not None:
            expanded = _expanded_size(node)
            if expanded is None:
                raise YAMLLimitError("an alias (*name) is used inside its own anchor (&name), which makes "
                                     "an endless structure", self._first_alias.line + 1)
            extra = expanded - _distinct_nodes(node)
            if extra > MAX_YAML_ALIAS_NODES:
                raise YAMLLimitError(f"its aliases (*name) would add {extra} nodes when expanded, more than "
                                     f"the limit of {MAX_YAML_ALIAS_NODES}", self._first_alias.line + 1)
        return node


def _children(node) -> list:
    if isinstance(node, yaml.SequenceNode):
        return node.value
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    return []


def _expanded_size(root) -> int | None:
    """Nodes of the tree with every alias expanded, counted without expanding (memoised on the
    node graph). An alias inside its own anchor (``&a [*a]``, which PyYAML composes into a
    cycle) is infinitely large: None."""
    size: dict[int, int] = {}
    open_: set[int] = set()
    stack = [(root, False)]
    while stack:
        node, done = stack.pop()
        if id(node) in size:
            continue
        kids = _children(node)
        if done or not kids:
            size[id(node)] = 1 + sum(size[id(k)] for k in kids)
            open_.discard(id(node))
            continue
        if any(id(k) in open_ or k is node for k in kids):
            return None
        open_.add(id(node))
        stack.append((node, True))
        stack.extend((k, False) for k in kids if id(k) not in size)
    return size[id(root)]


def _distinct_nodes(root) -> int:
    seen: set[int] = set()
    stack = [root]
    while stack:
        node = stack.pop()
        if id(node) not in seen:
            seen.add(id(node))
            stack.extend(_children(node))
    return len(seen)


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


def load_with_lines(text: str, source=None):
    """Parse YAML text into LineMap / LineSeq / scalars; raises yaml.YAMLError (with marks).

    A text beyond the limits (module docstring) raises :class:`YAMLLimitError`, or, with
    ``source`` (the file, for the message), :class:`~frontex_sfm.errors.InputFileError`.
    """
    try:
        return yaml.load(text, Loader=LineLoader)  # noqa: S506 - LineLoader is a SafeLoader
    except YAMLLimitError as exc:
        if source is None:
            raise
        from ..errors import InputFileError

        raise InputFileError(source, f"{exc.problem}; no real file needs that.",
                             "Write the values out, without deep nesting or aliases.", line=exc.line) from None


def error_line(exc: yaml.YAMLError) -> int | None:
    """1-based line of a YAML error, when it has one."""
    mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
    return mark.line + 1 if mark is not None else None
