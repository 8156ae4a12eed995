"""Plain-words descriptions of what a field of an options model allows, for validation messages.

``texel_size`` (``Union[Literal["auto"], PositiveFloat]``) reads ``"auto" or a positive number``;
``gutter`` (``int``, ge=1, le=64) reads ``an integer from 1 to 64``. Built from the model's own
annotations, so the messages follow the models when a field changes.
"""

from __future__ import annotations

import json
import types
import typing
from pathlib import Path

import annotated_types as at
from pydantic import BaseModel
from pydantic.fields import FieldInfo


def _bounds(metadata) -> dict[str, float]:
    found: dict[str, float] = {}
    for m in metadata:
        for key in ("gt", "ge", "lt", "le"):
            if isinstance(m, getattr(at, key.capitalize())):
                found[key] = getattr(m, key)
    return found


def _number(kind: str, metadata) -> str:
    b = _bounds(metadata)
    noun = "an integer" if kind == "int" else "a number"
    if b.get("gt") == 0 and len(b) == 1:
        return "a positive integer" if kind == "int" else "a positive number"
    lo = b.get("ge", b.get("gt"))
    hi = b.get("le", b.get("lt"))
    if "ge" in b and "le" in b:
        return f"{noun} from {_num(lo)} to {_num(hi)}"
    parts = []
    if lo is not None:
        parts.append(f"{'>=' if 'ge' in b else '>'} {_num(lo)}")
    if hi is not None:
        parts.append(f"{'<=' if 'le' in b else '<'} {_num(hi)}")
    return noun + (" " + " and ".join(parts) if parts else "")


def _num(x) -> str:
    return str(int(x)) if float(x).is_integer() else str(x)


def describe(annotation, metadata=()) -> str:
    """What values ``annotation`` (with pydantic ``metadata`` constraints) accepts, in words."""
    origin = typing.get_origin(annotation)
    if origin is typing.Annotated:
        inner, *extra = typing.get_args(annotation)
        return describe(inner, list(metadata) + list(extra))
    if origin is typing.Literal:
        values = [json.dumps(v) for v in typing.get_args(annotation)]
        return values[0] if len(values) == 1 else "one of " + ", ".join(values)
    if origin in (typing.Union, types.UnionType):
        parts = [describe(a, metadata) for a in typing.get_args(annotation)]
        return " or ".join(parts)
    if origin is list:
        inner = typing.get_args(annotation)[0]
        text = describe(inner)
        return "a list of " + (text[len("one of "):] if text.startswith("one of ") else text)
    if annotation is type(None):
        return "null"
    if annotation is bool:
        return "true or false"
    if annotation is int:
        return _number("int", metadata)
    if annotation is float:
        return _number("float", metadata)
    if annotation is str:
        return "a text"
    if isinstance(annotation, type) and issubclass(annotation, Path):
        return "a path"
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return f"a mapping with the keys {', '.join(annotation.model_fields)}"
    return getattr(annotation, "__name__", str(annotation))


def describe_field(info: FieldInfo) -> str:
    """What a model field accepts, in words."""
    return describe(info.annotation, info.metadata)


def field_at(model: type[BaseModel], loc: tuple) -> tuple[list, FieldInfo | None, type[BaseModel], bool]:
    """Follow a pydantic error location through nested models.

    Returns (key path: the keys and list indexes the user wrote, the field reached or None, the
    model that holds the last key, whether the path ends on a list element). Parts of ``loc``
    that pydantic adds for union members (``"literal['auto']"``) are dropped.
    """
    path: list = []
    info: FieldInfo | None = None
    holder = model
    element = False
    current: typing.Any = model
    for part in loc:
        if isinstance(current, type) and issubclass(current, BaseModel):
            if not isinstance(part, str):
                break
            holder = current
            path.append(part)
            info = current.model_fields.get(part)
            if info is None:
                break
            current = _strip_optional(info.annotation)
            element = False
        elif typing.get_origin(current) is list and isinstance(part, int):
            path.append(part)
            current = typing.get_args(current)[0]
            element = True
        else:
            break
    return path, info, holder, element


def _strip_optional(annotation):
    if typing.get_origin(annotation) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(annotation) if a is not type(None)]
        if len(args) == 1:
            return args[0]
    return annotation


def format_path(prefix: str, path: list) -> str:
    """``jobs[2]`` + ["texture", "texel_size"] -> ``jobs[2].texture.texel_size``."""
    text = prefix
    for part in path:
        if isinstance(part, int):
            text += f"[{part}]"
        else:
            text += ("." if text else "") + str(part)
    return text


def format_value(value) -> str:
    """A value as the user typed it (YAML-ish), shortened."""
    try:
        text = json.dumps(value, default=str)
    except (TypeError, ValueError):
        text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."
