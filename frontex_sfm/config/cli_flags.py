"""CLI flags generated from the options models, so the CLI cannot drift from them.

``add_model_flags`` adds one flag per field; ``model_from_flags`` builds the model from the flags
given and validates it itself, giving the same plain messages as YAML files
(``--texel-size: expected "auto" or a positive number, got -1.``), never pydantic's own text.

A few fields have a flag name other than their field name, because the field name alone meant
different things in different commands (``outlier_threshold``: colour levels in texturing, a
multiple of the median residual in the check). Their old spellings still work, with a warning
(:func:`deprecation_warnings`).
"""

from __future__ import annotations

import argparse
import typing

from pydantic import BaseModel, ValidationError

from ..errors import FrontexError
from .describe import describe_field, format_value

#: (model, field) -> flag name (without "--") where it is not the field name.
FLAG_NAMES = {
    ("TextureOptions", "outlier_threshold"): "colour-outlier-threshold",
    ("CheckOptions", "outlier_threshold"): "outlier-ratio",
}
_FLAGS_KEY = "_frontex_flags"  # namespace default: dest -> flag, for messages
_DEPRECATED_KEY = "_frontex_deprecated"  # namespace: [(old flag, new flag)] the user typed


def _choices(annotation) -> list | None:
    if typing.get_origin(annotation) is typing.Literal:
        return list(typing.get_args(annotation))
    return None


class DeprecatedFlag(argparse.Action):
    """An old flag spelling: stores into the new flag's dest and notes the use (warned about
    once logging is set up, see :func:`deprecation_warnings`)."""

    def __init__(self, option_strings, dest, new_flag: str = "", **kwargs):
        self.new_flag = new_flag
        super().__init__(option_strings, dest, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None):
        setattr(namespace, self.dest, values)
        used = list(getattr(namespace, _DEPRECATED_KEY, None) or [])
        used.append((option_string, self.new_flag))
        setattr(namespace, _DEPRECATED_KEY, used)


def add_deprecated_flag(parser: argparse.ArgumentParser, old: str, new: str, dest: str, **kwargs) -> None:
    """Accept ``old`` (hidden from --help) as a spelling of ``new``, with a warning."""
    parser.add_argument(old, dest=dest, action=DeprecatedFlag, new_flag=new, default=argparse.SUPPRESS,
                        help=argparse.SUPPRESS, **kwargs)


def deprecation_warnings(args: argparse.Namespace) -> list[str]:
    """One warning per old flag spelling the user gave."""
    return [f"{old} is deprecated; use {new} (the same option, with a name of its own)."
            for old, new in getattr(args, _DEPRECATED_KEY, None) or []]


def flag_names(parser: argparse.ArgumentParser) -> dict[str, str]:
    """dest -> flag of the model flags on ``parser`` (for messages)."""
    names = parser.get_default(_FLAGS_KEY)
    if names is None:
        names = {}
        parser.set_defaults(**{_FLAGS_KEY: names})
    return names


def add_model_flags(parser: argparse.ArgumentParser, model: type[BaseModel], title: str,
                    skip: tuple[str, ...] = (), prefix: str = "") -> None:
    """Add one ``--field-name`` flag per field of ``model`` (default None = the model's default).

    When another model's flag of the same name is already on the parser (two stages with a
    field of the same name), this one is ``--PREFIX-field-name``. Fields of :data:`FLAG_NAMES`
    get their own name; their field-name spelling stays accepted (deprecated).
    """
    group = parser.add_argument_group(title)
    names = flag_names(parser)
    for name, info in model.model_fields.items():
        if name in skip:
            continue
        dest = f"{model.__name__}.{name}"
        plain = "--" + name.replace("_", "-")
        own = FLAG_NAMES.get((model.__name__, name))
        taken = set(parser._option_string_actions)
        clash = plain in taken and bool(prefix)
        if clash:
            plain = f"--{prefix}-" + name.replace("_", "-")
        flag = plain
        if own is not None:
            flag = f"--{prefix}-{own}" if clash or (f"--{own}" in taken and prefix) else f"--{own}"
        names[dest] = flag
        help_text = ((info.description or "") + f" (default: {info.get_default(call_default_factory=True)})")
        help_text = help_text.replace("%", "%%")  # argparse expands %-formats in help
        annotation = info.annotation
        if annotation is bool:
            group.add_argument(flag, dest=dest, action=argparse.BooleanOptionalAction,
                               default=None, help=help_text)
        elif typing.get_origin(annotation) is list:
            inner = typing.get_args(annotation)[0]
            group.add_argument(flag, dest=dest, nargs="+", choices=_choices(inner),
                               default=None, help=help_text)
        else:
            metavar = (own or name).upper().replace("-", "_") if not _choices(annotation) else None
            group.add_argument(flag, dest=dest, choices=_choices(annotation),
                               default=None, help=help_text, metavar=metavar)
            if own is not None:
                add_deprecated_flag(parser, plain, flag, dest, metavar=metavar)


def model_from_flags(args: argparse.Namespace, model: type[BaseModel], base: BaseModel | None = None):
    """Build ``model`` from the flags the user gave (others keep ``base``'s or the defaults).

    Raises:
        FrontexError: one line per bad flag, naming the flag, what it allows and what was given.
    """
    prefix = f"{model.__name__}."
    given = {k[len(prefix):]: v for k, v in vars(args).items() if k.startswith(prefix) and v is not None}
    data = (base.model_dump() if base is not None else {}) | given
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise FrontexError(flag_problems(exc, model, given, getattr(args, _FLAGS_KEY, None) or {})) from None


def flag_problems(exc: ValidationError, model: type[BaseModel], given: dict, flags: dict[str, str]) -> str:
    """The plain message for a failed validation of flags: per field, the flag, what it allows
    (from the model's annotation) and the value given."""
    problems: dict[str, str] = {}
    for err in exc.errors():
        name = str(err["loc"][0]) if err["loc"] else ""
        if name in problems:
            continue  # a union field gives one error per member: one line is enough
        info = model.model_fields.get(name)
        flag = flags.get(f"{model.__name__}.{name}", "--" + name.replace("_", "-"))
        if info is None:
            problems[name] = f"{flag}: {err['msg']}"
            continue
        value = given.get(name, err.get("input"))
        shown = " ".join(value) if isinstance(value, list) and all(isinstance(v, str) for v in value) else (
            value if isinstance(value, str) else format_value(value))
        problems[name] = f"{flag}: expected {describe_field(info)}, got {shown}"
    return "invalid option value: " + "; ".join(problems.values()) + ". See --help for every option."
