"""CLI flags generated from the options models, so a flag is always the model's field.

``--texel-size`` sets ``TextureOptions.texel_size``; defaults and help come from the model,
and values are validated by the model itself, giving the same messages as YAML files.
"""

from __future__ import annotations

import argparse
import typing

from pydantic import BaseModel, ValidationError

from ..errors import FrontexError


def _choices(annotation) -> list | None:
    if typing.get_origin(annotation) is typing.Literal:
        return list(typing.get_args(annotation))
    return None


def add_model_flags(parser: argparse.ArgumentParser, model: type[BaseModel], title: str,
                    skip: tuple[str, ...] = (), prefix: str = "") -> None:
    """Add one ``--field-name`` flag per field of ``model`` (default None = the model's default).

    When another model's flag of the same name is already on the parser (two stages with a
    field of the same name), this one is ``--PREFIX-field-name``.
    """
    group = parser.add_argument_group(title)
    taken = set(parser._option_string_actions)
    for name, info in model.model_fields.items():
        if name in skip:
            continue
        flag = "--" + name.replace("_", "-")
        if flag in taken and prefix:
            flag = f"--{prefix}-" + name.replace("_", "-")
        help_text = ((info.description or "") + f" (default: {info.get_default(call_default_factory=True)})")
        help_text = help_text.replace("%", "%%")  # argparse expands %-formats in help
        annotation = info.annotation
        if annotation is bool:
            group.add_argument(flag, dest=f"{model.__name__}.{name}", action=argparse.BooleanOptionalAction,
                               default=None, help=help_text)
        elif typing.get_origin(annotation) is list:
            inner = typing.get_args(annotation)[0]
            group.add_argument(flag, dest=f"{model.__name__}.{name}", nargs="+", choices=_choices(inner),
                               default=None, help=help_text)
        else:
            group.add_argument(flag, dest=f"{model.__name__}.{name}", choices=_choices(annotation),
                               default=None, help=help_text, metavar=name.upper() if not _choices(annotation) else None)


def model_from_flags(args: argparse.Namespace, model: type[BaseModel], base: BaseModel | None = None):
    """Build ``model`` from the flags the user gave (others keep ``base``'s or the defaults)."""
    prefix = f"{model.__name__}."
    given = {k[len(prefix):]: v for k, v in vars(args).items() if k.startswith(prefix) and v is not None}
    data = (base.model_dump() if base is not None else {}) | given
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        problems = "; ".join(
            f"--{'.'.join(str(p) for p in e['loc']).replace('_', '-')}: {e['msg']} (got {e.get('input')!r})"
            for e in exc.errors())
        raise FrontexError(f"invalid option value: {problems}") from None
